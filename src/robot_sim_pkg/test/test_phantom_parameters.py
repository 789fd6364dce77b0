"""phantom.* ROS parameters and config/phantom.yaml, config/robot_sim.yaml (in-process rclpy, no DDS peers)."""

from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter
import yaml

from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.phantom_parameters import declare_phantom_parameters, load_phantom_params

CONFIG = Path(__file__).resolve().parents[3] / 'config'


@pytest.fixture
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _node(context, overrides=()):
    return rclpy.create_node('phantom_parameters_test', context=context, parameter_overrides=list(overrides))


def test_config_file_is_the_default_parameter_set():
    assert load_phantom_params(CONFIG / 'phantom.yaml') == PhantomParams()
    text = (CONFIG / 'phantom.yaml').read_text()
    assert '/**:' in text  # every node that is given the file reads the same robot


def test_load_accepts_documents_sections_and_field_mappings():
    document = yaml.safe_load((CONFIG / 'phantom.yaml').read_text())
    section = document['/**']['ros__parameters']['phantom']
    assert (
        load_phantom_params(document)
        == load_phantom_params({'phantom': section})
        == load_phantom_params(section)
    )
    assert load_phantom_params({'l1': 0.3}).l1 == 0.3


def test_load_rejects_bad_sets_naming_the_parameter(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(
        '/**:\n  ros__parameters:\n    phantom:\n      inertia: [1.0e-4, 0.0, 0.0, 0.1, 1.0e-3, 1.0e-3]\n'
    )
    with pytest.raises(ValueError, match=r"bad\.yaml: parameter 'phantom\.inertia' is invalid: .*indefinite"):
        load_phantom_params(path)
    with pytest.raises(ValueError, match='unknown parameter'):
        load_phantom_params({'l3': 0.1})
    with pytest.raises(ValueError, match='cannot read'):
        load_phantom_params(tmp_path / 'missing.yaml')


def test_declare_phantom_parameters_defaults_and_overrides(context):
    node = _node(context)
    assert declare_phantom_parameters(node) == PhantomParams()
    for name in ('phantom.l1', 'phantom.inertia', 'phantom.gravity_form', 'phantom.torque_peak'):
        assert node.describe_parameter(name).description
    node.destroy_node()
    node = _node(
        context,
        [
            Parameter('phantom.l1', value=0.3),
            Parameter('phantom.gravity_form', value='paper_table'),
            Parameter('phantom.inertia', value=[30e-4, 10e-4, -4e-4, 4e-4, 25e-4, 9e-4]),
        ],
    )
    params = declare_phantom_parameters(node)
    assert params.l1 == 0.3 and params.gravity_form == 'paper_table' and params.inertia[0] == 30e-4
    node.destroy_node()
    node = _node(context, [Parameter('model.l2', value=0.2)])
    assert declare_phantom_parameters(node, prefix='model.').l2 == 0.2
    node.destroy_node()


def test_declare_phantom_parameters_rejects_indefinite_inertia(context):
    node = _node(context, [Parameter('phantom.inertia', value=[1e-4, 0.0, 0.0, 0.1, 1e-3, 1e-3])])
    with pytest.raises(ValueError, match=r"phantom_parameters_test: parameter 'phantom\.inertia' is invalid"):
        declare_phantom_parameters(node)
    node.destroy_node()


def _commented_parameters(text: str) -> dict:
    """The ``#   name: value`` lines of the YAML's header (parameters the runner sets per run)."""
    lines = [line[1:].strip() for line in text.splitlines() if line.startswith('#   ')]
    return yaml.safe_load('\n'.join(line.split('  #')[0] for line in lines))


def test_robot_sim_yaml_matches_the_node_defaults(context):
    """config/robot_sim.yaml documents the defaults (set entries and the commented per-run ones)."""
    from robot_sim_pkg.robot_sim import RobotSim

    text = (CONFIG / 'robot_sim.yaml').read_text()
    document = yaml.safe_load(text)
    values = dict(document['robot_sim']['ros__parameters'])
    for name, value in values.pop('safety').items():  # the nested safety.* block
        values[f'safety.{name}'] = value
    per_run = _commented_parameters(text)
    assert set(per_run) == {
        'lockstep',
        'control_rate',
        'duration',
        'min_joint_state_subscribers',
        'min_clock_subscribers',
        'min_tip_subscribers',
        'min_diagnostics_subscribers',
        'min_command_publishers',
        'stats_file',
    }
    assert not set(per_run) & set(values)
    values.update(per_run)
    node = RobotSim(context=context)
    try:
        for name, value in values.items():
            declared = node.get_parameter(name).value
            declared = list(declared) if isinstance(value, list) else declared
            assert declared == value, name
            assert type(declared) is type(value), name
    finally:
        node.destroy_node()


@pytest.mark.parametrize('own_file_first', [True, False], ids=['own_file_first', 'phantom_file_first'])
def test_per_run_overrides_win_in_either_file_order(own_file_first):
    """-p values for the per-run parameters reach robot_sim whichever file comes first.

    rcl applies entries by node key in order of first appearance; with config/phantom.yaml (key
    /**) first, a key set in config/robot_sim.yaml (key robot_sim) beats a -p (key /**). The per-run
    parameters are therefore not set in robot_sim.yaml; robot keys overridden with -p need the
    node's own file first (checked for ``stall_timeout`` in that order only).
    """
    from robot_sim_pkg.robot_sim import RobotSim

    files = [CONFIG / 'robot_sim.yaml', CONFIG / 'phantom.yaml']
    if not own_file_first:
        files.reverse()
    args = ['--ros-args']
    for path in files:
        args += ['--params-file', str(path)]
    args += ['-p', 'duration:=3.0', '-p', 'min_clock_subscribers:=2', '-p', 'phantom.l1:=0.3']
    args += ['-p', 'stall_timeout:=2.5']
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=args)
    try:
        node = RobotSim(context=ctx)
        assert node.params.duration == 3.0 and node.total_steps == 3000
        assert node.params.min_clock_subscribers == 2
        assert node.phantom.l1 == 0.3
        assert node.params.stall_timeout == (2.5 if own_file_first else 10.0)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
