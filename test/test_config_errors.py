"""A parameter a node refuses ends the run with exit 2 (not 3 "node failed"), from the runner and
from `cardiac run`: the message names the node and the parameter, and no step was simulated.
The runner tells a configuration error from a crash by the node's exit code: 2 (``run_node``). Every node's own exit code 2 and message are
tested in its package (tracking_common_pkg.testing.assert_config_error); here a sample of nodes
through the runner, and the CLI once."""

from dataclasses import replace
from pathlib import Path
import subprocess
import sys

import pytest

from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.runner import EXIT_BAD_INPUT, GraphRunner
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros


def _alive(pid: int) -> bool:
    try:
        return Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'
    except OSError:
        return False


def _steps_recorded(out: Path) -> int:
    try:
        return int(read_stats(out / 'stats' / 'bag_recorder.json')['received'].get('/joint_states', 0))
    except (OSError, ValueError):
        return 0


@pytest.mark.parametrize(
    ('controller', 'override', 'node', 'message'),
    [
        ('output_regulator', 'heart_source.rest_position=[0.0, 0.0]', 'heart_source', "'rest_position'"),
        ('output_regulator', 'robot_sim.initial_position=[1.0]', 'robot_sim', "parameter 'initial_position'"),
        ('mpc_controller', 'mpc_controller.mode=fast', 'mpc_controller', "parameter 'mode'"),
        ('output_regulator', 'bag_recorder.log_time=bogus', 'bag_recorder', "parameter 'log_time'"),
    ],
    ids=['heart_source', 'robot_sim', 'mpc_controller', 'bag_recorder'],
)
def test_runner_reports_a_refused_parameter_as_exit_2(ros_env, tmp_path, controller, override, node, message):
    exp = replace(load_preset('short'), controller=controller, duration=1.0).with_overrides([override])
    out = tmp_path / 'run'
    result = GraphRunner(exp, out).run()
    assert result.exit_code == EXIT_BAD_INPUT, result.message
    assert result.message.startswith(f'{node} refused its configuration (exit code 2)'), result.message
    assert f'[{node}] invalid configuration: ' in result.message and message in result.message
    assert 'Traceback' not in result.message
    assert result.node_exit_codes[node] == 2
    assert _steps_recorded(out) == 0  # nothing was simulated
    assert not any(_alive(pid) for pid in result.pids.values())


def test_cardiac_run_exits_2_on_a_refused_parameter(ros_env, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            '-m',
            'heart_tracking_bringup.cardiac',
            'run',
            '--preset',
            'short',
            '--set',
            'output_regulator.default.observer_decay_rate=-1.0',
            '--out',
            str(tmp_path / 'run'),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=ros_env,
    )
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
    assert 'output_regulator refused its configuration (exit code 2)' in proc.stderr
    assert "parameter 'default.observer_decay_rate'" in proc.stderr


def test_runner_refuses_a_duration_longer_than_the_bag(tmp_path):
    """9 s on the 8 s short_heart: exit 2 before any process starts, the bag and both durations
    named (past the bag the supervisor's heart-data timeout would end the run as a safety event)."""
    exp = replace(load_preset('short'), duration=9.0)
    result = GraphRunner(exp, tmp_path / 'run').run()
    assert result.exit_code == EXIT_BAD_INPUT
    assert result.message.startswith('duration 9 s is longer than the heart bag short_heart (8 s)'), (
        result.message
    )
    assert not result.pids and not (tmp_path / 'run' / 'stats').exists()


def test_runner_refuses_a_duration_longer_than_the_heart_scenario(tmp_path):
    """A scenario case (heart_source synthesizes config/scenarios/tachycardia.yaml, 10 s) run for
    12 s as the graph: exit 2 before any process starts, naming the scenario and both durations."""
    scenario = Path(__file__).resolve().parents[1] / 'config' / 'scenarios' / 'tachycardia.yaml'
    exp = replace(load_preset('short'), duration=12.0).with_overrides(
        [f'heart_source.scenario_path={scenario}']
    )
    result = GraphRunner(exp, tmp_path / 'run').run()
    assert result.exit_code == EXIT_BAD_INPUT
    assert result.message.startswith('duration 12 s is longer than the heart scenario tachycardia (10 s)'), (
        result.message
    )
    assert not result.pids and not (tmp_path / 'run' / 'stats').exists()


def test_whole_numbers_given_to_double_parameters_run(ros_env, tmp_path):
    """`--set output_regulator.default.observer_decay_rate=3` (YAML: an integer) and an integer
    array for a DOUBLE_ARRAY parameter: the graph runs, as the offline loop always did. ROS refuses
    an INTEGER for a DOUBLE parameter; before the runner passed whole numbers as floats this run
    stopped with exit 2 ('expecting type DOUBLE'), so a sweep's `--graph` twin of an offline case
    with the help's `--grid ...=2,3,4` failed."""
    exp = replace(load_preset('short'), duration=1.0).with_overrides(
        ['output_regulator.default.observer_decay_rate=3', 'robot_sim.initial_velocity=[0, 0, 0]']
    )
    out = tmp_path / 'run'
    result = GraphRunner(exp, out).run()
    assert result.exit_code == 0, result.message
    assert _steps_recorded(out) == 1000
