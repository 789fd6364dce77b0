"""Bad inputs end cleanly: a clear message naming what was wrong, a meaningful exit code, and no
process of the run left behind (checked by PID)."""

import json
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.runner import EXIT_BAD_INPUT, EXIT_NODE_FAILED, GraphRunner
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
SHORT = WORKSPACE / 'bags' / 'short_heart'


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie is dead too (reaped by its parent later); ProcessGroup.stop waits, so none expected.
    try:
        return Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'
    except OSError:
        return False


def _experiment(bag: Path, **changes):
    from dataclasses import replace

    return replace(load_preset('short'), bag=bag, **changes)


def test_missing_bag_is_reported_before_any_node_starts(ros_env, tmp_path):
    result = GraphRunner(_experiment(tmp_path / 'no_such_bag'), tmp_path / 'run').run()
    assert result.exit_code == EXIT_BAD_INPUT
    assert 'no_such_bag' in result.message and 'does not exist' in result.message
    assert result.pids == {}


def test_cli_missing_bag_exit_code_and_message(ros_env, tmp_path):
    cardiac = [sys.executable, '-m', 'heart_tracking_bringup.cardiac']
    proc = subprocess.run(
        [*cardiac, 'run', '--bag', str(tmp_path / 'nothing'), '--out', str(tmp_path / 'r')],
        capture_output=True,
        text=True,
        timeout=120,
        env=ros_env,
    )
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
    assert 'nothing' in proc.stderr and 'does not exist' in proc.stderr
    proc = subprocess.run(
        [*cardiac, 'run', '--set', 'output_regulator', '--out', str(tmp_path / 's')],
        capture_output=True,
        text=True,
        timeout=120,
        env=ros_env,
    )
    assert proc.returncode == EXIT_BAD_INPUT and 'NODE.PARAMETER=VALUE' in proc.stderr


def test_wrong_topic_type_in_heart_bag(ros_env, tmp_path):
    """A heart bag whose /heart/poi is a Vector3Stamped is refused, naming topic and types."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / 'wrong_type'
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection('/heart/poi', 'geometry_msgs/msg/Vector3Stamped', typestore=typestore)
    t = typestore.types
    for k in range(10):
        msg = t['geometry_msgs/msg/Vector3Stamped'](
            header=t['std_msgs/msg/Header'](
                stamp=t['builtin_interfaces/msg/Time'](sec=0, nanosec=k * 1000), frame_id='base_link'
            ),
            vector=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=float(k)),
        )
        writer.write(conn, k * 1000, typestore.serialize_cdr(msg, msg.__msgtype__))
    writer.close()
    result = GraphRunner(_experiment(bag), tmp_path / 'run').run()
    assert result.exit_code == EXIT_BAD_INPUT
    assert (
        '/heart/poi' in result.message
        and 'Vector3Stamped' in result.message
        and 'PointStamped' in result.message
    )
    assert result.pids == {}


def test_node_failing_at_start_is_named_with_its_log(ros_env, tmp_path):
    exp = _experiment(SHORT, duration=2.0).with_overrides(['output_regulator.mode=bogus'])
    result = GraphRunner(exp, tmp_path / 'run').run()
    # The node's exit code 2 (run_node: invalid configuration) is a bad input, not a node failure.
    assert result.exit_code == EXIT_BAD_INPUT, result.message
    assert result.message.startswith('output_regulator refused its configuration (exit code 2)')
    assert "parameter 'mode' must be one of ('default', 'paper'), got 'bogus'" in result.message
    assert result.pids and not any(_alive(pid) for pid in result.pids.values())


def test_node_crashing_mid_run_stops_everything(ros_env, tmp_path):
    """SIGKILL the controller once the graph is stepping: the runner names it and stops every node."""
    out = tmp_path / 'run'
    runner = GraphRunner(_experiment(SHORT), out)
    killed = {}

    def kill_controller_when_stepping():
        deadline = time.monotonic() + 120.0
        stats = out / 'stats' / 'bag_recorder.json'
        while time.monotonic() < deadline:
            try:
                if read_stats(stats)['received'].get('/joint_states', 0) >= 500:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        for proc in runner.group.processes if runner.group else ():
            if proc.name == 'output_regulator':
                os.kill(proc.pid, 9)
                killed['pid'] = proc.pid

    thread = threading.Thread(target=kill_controller_when_stepping, daemon=True)
    thread.start()
    result = runner.run()
    thread.join(5.0)
    assert 'pid' in killed, 'the graph never started stepping'
    assert result.exit_code == EXIT_NODE_FAILED, result.message
    assert result.message.startswith('output_regulator failed (exit code -9)')
    assert set(result.pids) == {
        'bag_recorder',
        'frequency_estimator',
        'output_regulator',
        'heart_source',
        'robot_sim',
    }
    assert not any(_alive(pid) for pid in result.pids.values()), 'orphan process left'
    # The recorder was stopped with SIGINT: its bag is closed and readable.
    from heart_tracking_bringup.run_bag import read_run_bag

    record = read_run_bag(out / 'bag')
    assert 0 < record.joint_t.size < 8000
    assert np.all(np.diff(record.joint_t) > 0)


def test_ctrl_c_stops_every_node_of_a_run_started_with_sigint_ignored(ros_env, tmp_path):
    """SIGINT to `cardiac run` mid-run: exit 130, every node it started is gone. The run starts
    with SIGINT ignored, as every background job of a non-interactive shell does (`pytest &`,
    and all it starts): Python then installs no KeyboardInterrupt handler, and the run ignored
    Ctrl-C, ran to its end and exited 0 until `cardiac` installed its own."""
    import signal

    out = tmp_path / 'run'
    cardiac = [
        sys.executable,
        '-m',
        'heart_tracking_bringup.cardiac',
        'run',
        '--preset',
        'short',
        '--out',
        str(out),
    ]
    proc = subprocess.Popen(
        cardiac,
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    try:
        deadline = time.monotonic() + 120.0
        stats = out / 'stats' / 'bag_recorder.json'
        while time.monotonic() < deadline:
            try:
                if read_stats(stats)['received'].get('/joint_states', 0) >= 300:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        else:
            raise AssertionError('the graph never started stepping')
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert 'interrupted' in stderr
    pids = json.loads((out / 'run.json').read_text())['result']['pids']
    assert len(pids) == 5
    assert not any(_alive(pid) for pid in pids.values()), 'orphan process left after Ctrl-C'


def test_a_run_bag_the_safety_judge_cannot_read_fails_the_run_with_the_reason(ros_env, tmp_path, monkeypatch):
    """The runner judges the recorder's own bag after the run (``safety_outcome``): a bag it cannot
    read is the recorder's failure, exit 3 with the reason, and run.json says so (not a bad-input
    exit 2 after run.json said 0). The reader's error is injected; the graph runs for real."""
    from heart_tracking_bringup import runner as runner_module
    from heart_tracking_bringup.run_bag import RunBagError

    def unreadable(result, *args, **kwargs):
        raise RunBagError(f'{result.bag}: cannot read bag (ReaderError: injected)')

    monkeypatch.setattr(runner_module, 'apply_safety_outcome', unreadable)
    result = GraphRunner(_experiment(SHORT, duration=0.5), tmp_path / 'run').run()
    assert result.exit_code == EXIT_NODE_FAILED
    assert result.message.startswith('the recorded bag cannot be judged: ') and 'injected' in result.message
    saved = json.loads((tmp_path / 'run' / 'run.json').read_text())['result']
    assert saved['exit_code'] == EXIT_NODE_FAILED and saved['message'] == result.message
    assert not any(_alive(pid) for pid in result.pids.values())


def test_a_runner_with_actions_and_progress_says_each_action_once_and_keeps_its_progress(ros_env, tmp_path):
    """runner_hooks: a runner given both ``actions`` and a ``progress`` callback says each action
    once and every period's progress line (the action loop once rebound the progress line's name:
    the action was said twice and that period's progress line lost). SIGCONT to a running
    heart_source leaves the run as it is; a 0.1 s period makes every loop pass report."""
    import signal

    from heart_tracking_bringup.runner_hooks import ProcessAction

    said: list[str] = []
    result = GraphRunner(
        _experiment(SHORT, duration=3.0),
        tmp_path / 'run',
        progress=said.append,
        progress_period=0.1,
        actions=(ProcessAction(1.0, 'heart_source', signal.SIGCONT),),
    ).run()
    assert result.exit_code == 0, result.message
    assert [a['node'] for a in result.actions] == ['heart_source']
    fault = [i for i, line in enumerate(said) if 'fault: SIGCONT to heart_source' in line]
    assert len(fault) == 1, said
    progress = [i for i, line in enumerate(said) if 'x real time' in line]
    assert any(i < fault[0] for i in progress) and any(i > fault[0] for i in progress), said
    # one progress line per loop pass (0.1 s sleep + the pass) from the first step to the end
    assert len(progress) >= 0.5 * result.wall_time_s / 0.1, (len(progress), result.wall_time_s)
