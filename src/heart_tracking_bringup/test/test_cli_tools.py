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
