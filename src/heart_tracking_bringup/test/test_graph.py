"""The graph description shared by `cardiac run` and the launch files; installed data; precedence.

The launch files cannot run here (no `launch` / `launch_ros` for this Python), so this checks what
can be checked without them: each file compiles, declares every argument it reads (with a
description, and choices where they exist), registers an OnProcessExit handler on every node that
shuts down (and fails the launch) as ``graph.exit_outcome`` says, and its defaults resolve to
existing installed paths from a directory outside the checkout.
"""

import ast
import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
import rclpy

from heart_tracking_bringup import graph
from heart_tracking_bringup.experiment import CONTROLLERS, ExperimentError, load_preset
from heart_tracking_bringup.runner import GraphRunner
from heart_tracking_bringup.runner_hooks import ProgressReport

ROOT = Path(__file__).resolve().parents[3]
LAUNCH = ROOT / 'src' / 'heart_tracking_bringup' / 'launch'
INSTALL = ROOT / 'install'


def _launch_tree(name):
    text = (LAUNCH / name).read_text()
    compile(text, name, 'exec')
    return ast.parse(text)


def _calls(tree, func):
    return [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and getattr(n.func, 'id', getattr(n.func, 'attr', None)) == func
    ]


@pytest.mark.parametrize('name', ['tracking.launch.py', 'compare_controllers.launch.py'])
def test_launch_file_declares_every_argument_it_reads_with_a_description(name):
    tree = _launch_tree(name)
    declares = _calls(tree, 'DeclareLaunchArgument')
    literal = {c.args[0].value for c in declares if isinstance(c.args[0], ast.Constant)}
    for call in declares:
        keywords = {k.arg for k in call.keywords}
        assert {'default_value', 'description'} <= keywords, ast.unparse(call)
    # Arguments read by name: literal ones are declared literally, the others come from the same
    # LAUNCH_ARGUMENTS (or PASSED) sequence the declarations iterate over.
    for call in _calls(tree, 'LaunchConfiguration'):
        arg = call.args[0]
        if isinstance(arg, ast.Constant):
            assert arg.value in literal, f'{name} reads undeclared {arg.value!r}'
        else:
            assert ast.unparse(arg) == 'a.name', ast.unparse(call)
    comps = [n for n in ast.walk(tree) if isinstance(n, (ast.GeneratorExp, ast.ListComp, ast.DictComp))]
    launch_comps = [
        c
        for c in comps
        if 'LaunchConfiguration(' in ast.unparse(c) or 'DeclareLaunchArgument(' in ast.unparse(c)
    ]
    assert len(launch_comps) == 2  # the declarations and the reads
    assert all(
        ast.unparse(c.generators[0].iter) in ('graph.LAUNCH_ARGUMENTS', 'PASSED') for c in launch_comps
    )
    for a in graph.LAUNCH_ARGUMENTS:
        assert a.description and a.default is not None
    choices = {a.name: a.choices for a in graph.LAUNCH_ARGUMENTS}
    assert choices['controller'] == CONTROLLERS
    assert all(choices[b] == ('true', 'false') for b in ('lockstep', 'record'))


def test_tracking_launch_wires_exit_handlers_on_every_node():
    tree = _launch_tree('tracking.launch.py')
    source = ast.unparse(tree)
    handlers = _calls(tree, 'OnProcessExit')
    assert len(handlers) == 1 and 'target_action=node' in ast.unparse(handlers[0])
    # One handler per node of graph.graph_nodes, created in the same loop as the Node action.
    loop = next(
        n for n in ast.walk(tree) if isinstance(n, ast.For) and 'graph.graph_nodes' in ast.unparse(n.iter)
    )
    body = ast.unparse(loop)
    assert 'Node(' in body and 'RegisterEventHandler(OnProcessExit' in body
    assert (
        'graph.exit_outcome' in source
        and 'Shutdown(reason=reason)' in source
        and 'raise GraphFailedError' in source
    )


def test_exit_outcome_shuts_down_on_every_exit_and_fails_on_errors():
    assert graph.exit_outcome('robot_sim', 0, False) == ('robot_sim finished', False)
    assert graph.exit_outcome('heart_source', 2, False) == ('heart_source failed with exit code 2', True)
    assert graph.exit_outcome('robot_sim', 3, False)[1]
    assert graph.exit_outcome('bag_recorder', 0, False) == (
        'bag_recorder exited (code 0) during the run',
        True,
    )
    assert graph.exit_outcome('bag_recorder', 0, True) == ('bag_recorder finished', False)
    assert graph.exit_outcome('mpc_controller', -9, True)[1]  # killed at shutdown is a failure too


_OUTSIDE = r"""
import json, sys
from heart_tracking_bringup import graph
s = graph.launch_settings(json.loads(sys.argv[1]))
nodes = graph.graph_nodes(s)
print(json.dumps({'bag': s.bag, 'bag_out': s.bag_out, 'duration': s.duration,
                  'nodes': [n.name for n in nodes],
                  'files': [str(f) for n in nodes for f in n.params_files],
                  'params': {n.name: n.parameters for n in nodes}}))
"""


def _outside(tmp_path, values):
    proc = subprocess.run(
        [sys.executable, '-c', _OUTSIDE, json.dumps(values)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_launch_defaults_resolve_to_installed_paths_from_outside_the_checkout(tmp_path):
    out = _outside(tmp_path, {})
    share = INSTALL / 'heart_motion_pkg' / 'share' / 'heart_motion_pkg' / 'bags' / 'benchmark_heart'
    assert Path(out['bag']) == share and (share / 'metadata.yaml').is_file()
    assert 29.9 < out['duration'] < 30.1  # 'auto': the benchmark bag's 30 s
    bag_out = Path(out['bag_out'])
    assert bag_out.parent == tmp_path and bag_out.name.startswith('tracking_') and not bag_out.exists()
    assert out['nodes'] == [
        'bag_recorder',
        'frequency_estimator',
        'output_regulator',
        'heart_source',
        'robot_sim',
    ]
    assert out['files'] and all(Path(f).is_file() for f in out['files'])
    assert all(f.startswith(str(INSTALL)) for f in out['files'])
    assert out['params']['heart_source']['bag_path'] == str(share)
    # A bundled bag by name, wall clock; a given output directory is kept (relative: the cwd's).
    out = _outside(tmp_path, {'bag': 'bags/short_heart', 'lockstep': 'false', 'bag_out': 'mine'})
    assert out['bag'].endswith('share/heart_motion_pkg/bags/short_heart')
    assert out['bag_out'] == str(tmp_path / 'mine')
    assert out['params']['robot_sim']['lockstep'] is False and 7.9 < out['duration'] < 8.1


def test_launch_settings_reject_bad_arguments():
    with pytest.raises(ExperimentError, match="'controller' must be one of"):
        graph.launch_settings({'controller': 'pid'})
    with pytest.raises(ExperimentError, match='no such heart bag'):
        graph.launch_settings({'bag': 'bags/no_such_bag'})
    with pytest.raises(ExperimentError, match='unknown launch argument'):
        graph.launch_settings({'duraton': '3'})
    with pytest.raises(ExperimentError, match="'lockstep' must be one of true, false"):
        graph.launch_settings({'lockstep': 'yes'})


def test_progress_report_rate_is_simulated_time_over_wall_time_since_the_first_step():
    """Exact: 1000 Hz steps, wall times given. No line at the first step (it read 2.7e8x when it
    came there), then one per 2 s period with the cumulative rate."""
    report = ProgressReport('output_regulator', 8.0, 1000.0, 2.0)
    assert report.update(10.0, 0) is None and report.first_step_s is None  # nodes starting
    assert report.update(13.0, 1) is None and report.first_step_s == 13.0  # first step: no line
    assert report.update(14.9, 1900) is None  # within the first period
    assert report.update(15.0, 4000) == '  output_regulator:    4.0 / 8.0 s simulated, 2.00x real time'
    assert report.update(16.9, 6000) is None
    assert report.update(17.0, 6000) == '  output_regulator:    6.0 / 8.0 s simulated, 1.50x real time'


def test_timestamped_dir_is_fresh(tmp_path):
    from datetime import datetime

    now = datetime(2026, 1, 2, 3, 4, 5)
    first = graph.timestamped_dir('tracking', tmp_path, now)
    assert first == tmp_path / 'tracking_20260102-030405'
    first.mkdir()
    assert graph.timestamped_dir('tracking', tmp_path, now) == tmp_path / 'tracking_20260102-030405_2'


def test_runner_and_launch_derive_from_one_description(tmp_path):
    exp = load_preset('short')
    runner = GraphRunner(exp, tmp_path / 'run')
    settings = runner.graph_settings(8.0)
    assert [n.name for n in graph.graph_nodes(settings)] == runner.nodes()
    for node in graph.graph_nodes(settings):
        given = runner.node_parameters(node.name, 8.0)
        assert {k: given[k] for k in node.parameters} == node.parameters
        assert [str(p) for p in runner.node_params_files(node.name)] == [str(p) for p in node.params_files]


def _precedence(tmp_path, args):
    (tmp_path / 'p.yaml').write_text('heart_source:\n  ros__parameters:\n    lockstep: true\n')
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=['--ros-args', *args])
    try:
        node = rclpy.create_node('heart_source', context=ctx)
        value = node.declare_parameter('lockstep', True).value
        node.destroy_node()
        return value
    finally:
        rclpy.try_shutdown(context=ctx)


def test_parameter_precedence_is_command_line_order(tmp_path):
    """docs/architecture.md "Parameter precedence": the later of a node's own section and -p wins."""
    f = str(tmp_path / 'p.yaml')
    assert _precedence(tmp_path, ['--params-file', f, '-p', 'lockstep:=false']) is False
    assert _precedence(tmp_path, ['-p', 'lockstep:=false', '--params-file', f]) is True


def _cardiac(tmp_path, *args):
    exe = INSTALL / 'heart_tracking_bringup' / 'lib' / 'heart_tracking_bringup' / 'cardiac'
    env = {k: v for k, v in os.environ.items() if k != 'CARDIAC_CONFIG_DIR'}
    return subprocess.run(
        [str(exe), *args], cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env
    )


def test_cardiac_outside_the_checkout_uses_the_installed_share(tmp_path):
    proc = _cardiac(tmp_path, 'bag', 'info', 'bags/short_heart')
    assert proc.returncode == 0, proc.stderr
    assert '/heart/poi' in proc.stdout
    proc = _cardiac(tmp_path, 'params', 'output_regulator')
    assert proc.returncode == 0 and 'default.observer_decay_rate' in proc.stdout.split()


@pytest.mark.parametrize(
    ('override', 'names'),
    [
        (
            'output_regulator.observer_decay_rate=3.0',
            ('default.observer_decay_rate', 'paper.observer_decay_rate'),
        ),
        ('heart_source.lockstp=false', ('lockstep',)),
    ],
)
def test_cardiac_run_refuses_an_undeclared_parameter_before_starting(tmp_path, override, names):
    proc = _cardiac(tmp_path, 'run', '--preset', 'short', '--set', override, '--out', 'out')
    assert proc.returncode == 2, proc.stderr
    wrong = override.split('=')[0].split('.', 1)[1]
    assert f"declares no parameter '{wrong}'" in proc.stderr
    assert all(n in proc.stderr for n in names)
    assert not (tmp_path / 'out' / 'logs').exists()  # nothing started


def test_the_help_and_readme_set_example_is_a_declared_parameter():
    from heart_tracking_bringup.cardiac import __doc__ as help_text

    example = 'output_regulator.default.observer_decay_rate=3.0'
    assert example in help_text
    assert 'output_regulator.observer_decay_rate' not in (ROOT / 'README.md').read_text() + help_text
    exp = load_preset('short').with_overrides([example])
    assert exp.parameters['output_regulator'] == {'default.observer_decay_rate': 3.0}
    GraphRunner(exp, Path('unused')).check_parameters(8.0)


def test_readme_launch_lines_use_declared_arguments_and_resolve(tmp_path, monkeypatch):
    import re

    monkeypatch.chdir(tmp_path)
    text = (ROOT / 'README.md').read_text() + (
        ROOT / 'src' / 'heart_tracking_bringup' / 'README.md'
    ).read_text()
    lines = re.findall(r'ros2 launch heart_tracking_bringup (\S+\.launch\.py)([^`|\n]*)', text)
    assert {name for name, _ in lines} == {'tracking.launch.py', 'compare_controllers.launch.py'}
    for name, rest in lines:
        values = dict(re.findall(r'\[?(\w+):=([\w./]+)', rest))
        values = {k: v for k, v in values.items() if not v.isupper()}  # placeholders (C, DIR, ...)
        values.pop('out', None)  # compare_controllers' own argument
        if name == 'compare_controllers.launch.py':
            assert 'bag_out' not in values
        settings = graph.launch_settings(values)
        assert Path(settings.bag, 'metadata.yaml').is_file()
