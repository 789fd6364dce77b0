"""System tests of the runner's recording contract: nothing lost, a loss is exit 4, in both modes.

* a run whose recorder is started without one topic (``--set bag_recorder.topics=[...]``) loses
  that topic: the runner's own count check fails it with exit 4 naming the topic, and the bag
  read back indeed holds every other topic complete and none of that one;
* a wall-clock run records every message: robot_sim and heart_source wait for their matched
  subscriptions (the recorder's among them) before the first publish, as in lockstep, so the bag
  read back holds, per topic, exactly what the publishers counted (before the gate, 194-540 of
  the first /joint_states and /robot/tip were lost);
* ``cardiac run`` refuses an output directory that is not empty: exit 2, a message naming it,
  nothing started or written.
"""

from collections import Counter
from dataclasses import replace
import os
from pathlib import Path
import subprocess
import sys

import pytest
from rosbags.rosbag2 import Reader

from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.runner import (
    EXIT_BAD_INPUT,
    EXIT_LOST_MESSAGES,
    EXIT_OK,
    EXIT_SAFETY,
    GraphRunner,
)
from tracking_common_pkg import topics
from tracking_common_pkg.ros_env import lease_domain_id
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

CARDIAC = [sys.executable, '-m', 'heart_tracking_bringup.cardiac']


def publisher_counts(run_dir: Path) -> dict[str, int]:
    """Messages per topic the publishers counted (every stats file but the recorder's)."""
    total: Counter = Counter()
    for path in sorted((run_dir / 'stats').glob('*.json')):
        if path.name != 'bag_recorder.json':
            total.update(read_stats(path)['published'])
    return {topic: n for topic, n in total.items() if n}


def last_log_times(bag: Path) -> dict[str, int]:
    """The log (receive) time of the last message per topic in the bag [ns]."""
    last: dict[str, int] = {}
    with Reader(bag) as reader:
        for conn, timestamp, _ in reader.messages():
            last[conn.topic] = max(timestamp, last.get(conn.topic, 0))
    return last


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic read back from the bag (every message, not the metadata's summary)."""
    counts: Counter = Counter()
    with Reader(bag) as reader:
        for conn, _, _ in reader.messages():
            counts[conn.topic] += 1
    return dict(counts)


def run(out: Path, exp, drain_timeout: float = 15.0):
    lease = lease_domain_id()
    try:
        return GraphRunner(exp, out, domain_id=lease.domain_id, drain_timeout=drain_timeout).run()
    finally:
        lease.release()


def test_a_topic_the_recorder_loses_fails_the_run_with_exit_4(tmp_path):
    lost = topics.HEART_POI_TRUTH
    kept = [t for t in topics.TOPIC_TYPES if t != lost]
    exp = replace(load_preset('short'), duration=1.0).with_overrides(
        [f'bag_recorder.topics=[{", ".join(repr(t) for t in kept)}]']
    )
    # drain_timeout: how long the runner waits for the recorder to catch up before it compares.
    result = run(tmp_path / 'run', exp, drain_timeout=2.0)
    assert result.exit_code == EXIT_LOST_MESSAGES, result.message
    published = publisher_counts(result.out_dir)
    assert f'{lost} published {published[lost]} recorded 0' in result.message
    assert result.message.count(' published ') == 1, 'only the lost topic is named'
    recorded = bag_counts(result.bag)
    assert lost not in recorded and published[lost] > 200
    assert recorded == {t: n for t, n in published.items() if t != lost}


def test_a_wall_clock_run_records_every_message(tmp_path):
    """`cardiac run --preset wall_clock --bag bags/short_heart --duration 3`: heart_source is still
    streaming when the runner stops it, and loses nothing in flight (``node_main.run_node`` waits
    for the subscribers' acknowledgement after SIGINT before the writers go)."""
    exp = replace(load_preset('wall_clock'), bag=load_preset('short').bag, duration=3.0)
    result = run(tmp_path / 'run', exp)
    # What this test proves is the recording: no loss (exit 4). On a loaded 2-core machine a
    # wall-clock command can arrive more than safety.command_timeout late, and the supervisor then
    # rightly takes the safe state (exit 6); the run is still recorded in full.
    assert result.exit_code in (EXIT_OK, EXIT_SAFETY), result.message
    published = publisher_counts(result.out_dir)
    assert bag_counts(result.bag) == published
    assert published[topics.JOINT_STATES] == published[topics.ROBOT_TIP] == 3000
    assert topics.CLOCK not in published, 'no /clock in wall-clock mode'
    # heart_source streams from when its own subscribers match -- before or after robot_sim's first
    # step, by up to seconds: the start-up order varies in wall clock (a loaded CI machine once
    # matched them 2.3 s after it) -- until the runner stops it after robot_sim's last step
    assert published[topics.HEART_POI] == published[topics.HEART_POI_TRUTH] > 0
    last = last_log_times(result.bag)
    assert last[topics.HEART_POI] >= last[topics.JOINT_STATES] - 50_000_000, 'streaming at the stop'


def test_cardiac_run_refuses_a_non_empty_output_directory(tmp_path):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'keep.txt').write_text('earlier results')
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    proc = subprocess.run(
        [*CARDIAC, 'run', '--preset', 'short', '--out', str(out)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert proc.returncode == EXIT_BAD_INPUT == 2, proc.stderr
    assert f'output directory {out} exists and is not empty' in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ['keep.txt'], 'nothing started, nothing written'
    assert (out / 'keep.txt').read_text() == 'earlier results'
