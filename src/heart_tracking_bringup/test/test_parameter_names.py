"""declared_parameters (and which are DOUBLE) equals what each real node declares; overrides of
undeclared names stop the run; whole numbers for DOUBLE parameters are passed as floats."""

import importlib
from pathlib import Path

import pytest
import rclpy
from rclpy.parameter import Parameter

from heart_tracking_bringup.experiment import ExperimentError, load_preset
from heart_tracking_bringup.parameter_names import (
    as_declared_numbers,
    check_parameters,
    declared_parameters,
    double_parameters,
)

ROOT = Path(__file__).resolve().parents[3]
NODES = {
    'heart_source': ('heart_motion_pkg.heart_source', 'HeartSource'),
    'frequency_estimator': ('heart_motion_pkg.frequency_estimator', 'FrequencyEstimatorNode'),
    'robot_sim': ('robot_sim_pkg.robot_sim', 'RobotSim'),
    'bag_recorder': ('heart_tracking_bringup.bag_recorder', 'BagRecorder'),
    'output_regulator': ('regulator_pkg.output_regulator', 'OutputRegulatorNode'),
    'mpc_controller': ('mpc_pkg.mpc_controller', 'MpcController'),
    'computed_torque_pd': ('tracking_controller_pkg.computed_torque_pd', 'ComputedTorquePdNode'),
}


@pytest.mark.parametrize('node', sorted(NODES))
def test_declared_parameters_are_the_names_the_real_node_declares(node, tmp_path):
    module, name = NODES[node]
    cls = getattr(importlib.import_module(module), name)
    args = ['--ros-args']
    if node == 'heart_source':
        args += ['-p', f'bag_path:={ROOT / "bags" / "short_heart"}']
    if node == 'bag_recorder':
        args += ['-p', f'bag_path:={tmp_path / "bag"}']
    context = rclpy.Context()
    rclpy.init(context=context, args=args)
    try:
        instance = cls(context=context)
        try:
            assert set(instance._parameters) == set(declared_parameters(node))
            doubles = {
                name
                for name, p in instance._parameters.items()
                if p.type_ in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY)
            }
            assert doubles == double_parameters(node)
        finally:
            instance.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_unknown_parameter_names_the_closest_declared_names():
    with pytest.raises(ExperimentError) as err:
        check_parameters('output_regulator', ['observer_decay_rate'], '--set')
    text = str(err.value)
    assert "declares no parameter 'observer_decay_rate'" in text
    assert 'default.observer_decay_rate' in text and 'paper.observer_decay_rate' in text
    with pytest.raises(ExperimentError, match=r"'lockstp'.*did you mean lockstep"):
        check_parameters('heart_source', ['lockstp'], 'preset x.yaml')
    check_parameters('output_regulator', ['default.observer_decay_rate', 'phantom.l1', 'mode'], '--set')


def test_every_preset_and_config_file_names_declared_parameters():
    from heart_tracking_bringup.runner import GraphRunner

    presets = sorted(p.stem for p in (ROOT / 'config' / 'experiments').glob('*.yaml') if p.stem != 'suite')
    assert 'benchmark' in presets and 'short' in presets
    for preset in presets:
        exp = load_preset(preset)
        for controller in exp.controllers:
            from dataclasses import replace

            GraphRunner(replace(exp, controller=controller), ROOT / 'unused').check_parameters(1.0)


def test_the_offline_loop_refuses_an_undeclared_override_too():
    """`cardiac suite --set ...` runs the offline loop: the same check as the graph (exit 2)."""
    from dataclasses import replace

    from heart_tracking_bringup.offline import run_offline

    exp = replace(load_preset('short'), duration=0.5).with_overrides(
        ['output_regulator.observer_decay_rate=3.0']
    )
    with pytest.raises(ExperimentError, match="declares no parameter 'observer_decay_rate'; did you mean"):
        run_offline(exp)


def test_every_suite_case_and_fault_names_declared_parameters():
    from heart_tracking_bringup.experiment import resolve_path
    from heart_tracking_bringup.fault_campaign import CampaignSettings, _experiment, selected
    from heart_tracking_bringup.runner import GraphRunner
    from heart_tracking_bringup.suite import load_suite

    suite = load_suite('suite')
    for case in suite.cases:
        GraphRunner(suite.experiment(case, 3.0), ROOT / 'unused').check_parameters(3.0)
    settings = CampaignSettings()
    pairs = selected(None, None, settings)
    for fault, controller in pairs:
        exp = _experiment(fault, controller, resolve_path(settings.bag, 'bag'), settings)
        runner = GraphRunner(exp, ROOT / 'unused', launches=fault.launches, extra_nodes=fault.extra_nodes)
        runner.check_parameters(4.0)
    assert len(suite.cases) >= 20 and len(pairs) >= 50


def test_whole_numbers_for_double_parameters_become_floats_and_nothing_else_changes():
    given = {
        'default.observer_decay_rate': 3,  # DOUBLE: `--set ...=3` reads an int
        'w_c_range': [6, 20],  # DOUBLE_ARRAY
        'default.n_cardiac': 4,  # INTEGER stays
        'mode': 'paper',
        'default.observer_decay_rate_bad': True,  # not declared: left for check_parameters
    }
    got = as_declared_numbers('output_regulator', given)
    assert got == given  # equal numbers ...
    assert type(got['default.observer_decay_rate']) is float
    assert [type(v) for v in got['w_c_range']] == [float, float]
    assert type(got['default.n_cardiac']) is int and got['mode'] == 'paper'
    assert as_declared_numbers('output_regulator', {'default.observer_decay_rate': True}) == {
        'default.observer_decay_rate': True  # a bool is not a number here: the node refuses it
    }
    assert as_declared_numbers('fault_relay', {'delay': 3}) == {'delay': 3}  # not a graph node
