"""cardiac bag info / bag play / topic echo against real processes over DDS."""

from pathlib import Path
import subprocess
import sys

import pytest

WORKSPACE = Path(__file__).resolve().parents[3]
SHORT = WORKSPACE / 'bags' / 'short_heart'
CARDIAC = [sys.executable, '-m', 'heart_tracking_bringup.cardiac']


def test_bag_info_lists_topics_and_counts():
    out = subprocess.run([*CARDIAC, 'bag', 'info', str(SHORT)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert (
        '/heart/poi' in out.stdout and '2057' in out.stdout and 'geometry_msgs/msg/PointStamped' in out.stdout
    )


@pytest.mark.ros
def test_bag_play_of_a_damaged_bag_exits_2_naming_it(ros_env, tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes((SHORT / 'metadata.yaml').read_bytes())
    (bag / 'short_heart.mcap').write_bytes((SHORT / 'short_heart.mcap').read_bytes()[:5000])
    play = subprocess.run(
        [*CARDIAC, 'bag', 'play', str(bag)], env=ros_env, capture_output=True, text=True, timeout=60
    )
    assert play.returncode == 2, play.stderr
    assert f"parameter 'bag_path': {bag}: cannot read the bag (ReaderError" in play.stderr
    assert 'Traceback' not in play.stderr


@pytest.mark.ros
def test_bag_play_feeds_topic_echo(ros_env):
    echo = subprocess.Popen(
        [*CARDIAC, 'topic', 'echo', '/heart/poi', '--count', '3'],
        env=ros_env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        play = subprocess.run(
            [*CARDIAC, 'bag', 'play', str(SHORT), '--rate', '4.0', '--topics', '/heart/poi'],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert play.returncode == 0, play.stderr
        assert '2057 messages published' in play.stderr
        stdout, stderr = echo.communicate(timeout=60)
    finally:
        if echo.poll() is None:
            echo.kill()
            echo.wait()
    assert echo.returncode == 0, stderr
    assert stdout.count('---') == 3 and "frame_id: 'base_link'" in stdout


def _read_until(proc, marker: bytes, timeout: float = 60.0) -> bytes:
    """What ``proc`` wrote to its stdout pipe until ``marker`` (while it still runs)."""
    import os
    import select
    import time

    data = b''
    deadline = time.monotonic() + timeout
    while marker not in data:
        assert time.monotonic() < deadline, f'no {marker!r} within {timeout} s: {data[-500:]!r}'
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            chunk = os.read(proc.stdout.fileno(), 65536)
            assert chunk, f'{proc.args} closed its stdout: {proc.stderr.read()!r}'
            data += chunk
    return data


def _stop(proc, sig) -> tuple[int, str]:
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    return proc.returncode, err.decode()


@pytest.mark.ros
def test_echo_and_hz_flush_stop_once_and_exit_quietly_on_signals(ros_env):
    """As ros2 topic echo / hz and ros2 bag play: a message reaches a pipe while echo runs (flushed
    one at a time), --once, --no-arr, --clock, and Ctrl-C / SIGTERM end each tool with exit 0 and
    no traceback."""
    import signal

    def start(*args):
        return subprocess.Popen(
            [*CARDIAC, *args], env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )

    play = start('bag', 'play', 'bags/short_heart', '--loop', '--clock', '100', '--topics', '/heart/poi')
    procs = [play]
    try:
        once = subprocess.run(
            [*CARDIAC, 'topic', 'echo', '/heart/poi', '--once', '--no-arr'],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert once.returncode == 0, once.stderr
        assert once.stdout.count('---') == 1 and "frame_id: 'base_link'" in once.stdout
        clock = subprocess.run(
            [*CARDIAC, 'topic', 'echo', '/clock', '--once'],
            env=ros_env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert clock.returncode == 0 and 'clock:' in clock.stdout and 'nanosec:' in clock.stdout, clock.stderr
        for sig in (signal.SIGINT, signal.SIGTERM):
            echo = start('topic', 'echo', '/heart/poi')
            procs.append(echo)
            first = _read_until(echo, b'---\n')  # flushed while it still runs
            assert b'point:' in first and echo.poll() is None
            code, err = _stop(echo, sig)
            assert code == 0 and 'Traceback' not in err, err
        hz = start('topic', 'hz', '/heart/poi')
        procs.append(hz)
        line = _read_until(hz, b'messages\n').decode().strip().splitlines()[-1]
        # the player paces the bag's 257 Hz samples on the wall clock (measured 257.0-257.2 Hz)
        rate = float(line.split(': ', 1)[1].split(' Hz over ')[0])
        assert 230.0 < rate < 285.0, line
        code, err = _stop(hz, signal.SIGTERM)
        assert code == 0 and 'Traceback' not in err and 'RCLError' not in err, err
        code, err = _stop(play, signal.SIGTERM)
        assert code == 0 and 'Traceback' not in err, err
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_echo_text_truncates_long_arrays_and_no_arr_prints_their_type():
    from sensor_msgs.msg import JointState

    from heart_tracking_bringup.topic_tools import message_to_text

    msg = JointState(name=['j1'], position=[1.0, 2.0, 3.0], velocity=[float(i) for i in range(200)])
    text = message_to_text(msg, truncate_length=4)
    assert "velocity: [0.0, 1.0, 2.0, 3.0, '...']" in text and 'position: [1.0, 2.0, 3.0]' in text
    text = message_to_text(msg, no_arr=True)
    assert "velocity: '<sequence type: double, length: 200>'" in text
    assert "name: '<sequence type: string, length: 1>'" in text
