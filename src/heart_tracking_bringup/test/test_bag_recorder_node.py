"""bag_recorder as a real process over DDS: counts, stamps as log times, clean close on SIGINT."""

import json
import time

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tracking_common_pkg.testing import assert_config_error

pytestmark = pytest.mark.ros

N = 400


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


def test_recorder_writes_every_message_at_its_stamp(ros_processes, tmp_path):
    import rclpy

    from tracking_common_pkg import conversions, topics

    bag = tmp_path / 'bag'
    stats = tmp_path / 'stats.json'
    proc = ros_processes.start_node(
        'heart_tracking_bringup', 'bag_recorder', params={'bag_path': str(bag), 'stats_file': str(stats)}
    )
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('recorder_test_publisher', context=context)
        poi = node.create_publisher(conversions.PointStamped, topics.HEART_POI, topics.STREAM_QOS)
        cmd = node.create_publisher(conversions.Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
        est = node.create_publisher(conversions.DiagnosticArray, topics.HEART_FREQUENCIES, topics.LATCHED_QOS)
        _wait_for(
            lambda: (
                poi.get_subscription_count() and cmd.get_subscription_count() and est.get_subscription_count()
            ),
            30.0,
            'the recorder to match',
        )
        for k in range(N):
            stamp = k * 1_000_000
            poi.publish(conversions.point_msg(stamp, [k * 1e-3, 0.0, 1.0]))
            cmd.publish(conversions.command_to_msg([0.1, 0.2, float(k)], stamp))
        from tracking_common_pkg.core.types import FrequencyEstimate

        est.publish(
            conversions.estimate_to_msg(
                FrequencyEstimate(1_000_000_000, 2.1, 12.6, 1e-4, 'ok', 'fitted', 'fitted')
            )
        )
        for pub in (poi, cmd, est):
            assert pub.wait_for_all_acked(rclpy.duration.Duration(seconds=10.0))
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    _wait_for(
        lambda: stats.exists() and json.loads(stats.read_text())['received'][topics.HEART_POI] == N,
        30.0,
        'the progress stats',
    )
    assert ros_processes.stop(proc) == 0, proc.log_tail()
    final = json.loads(stats.read_text())
    assert final['closed'] is True
    assert final['received'][topics.HEART_POI] == N
    assert final['received'][topics.EFFORT_COMMANDS] == N
    assert final['received'][topics.HEART_FREQUENCIES] == 1
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        assert reader.message_count == 2 * N + 1
        seen = {}
        for conn, log_time, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            seen.setdefault(conn.topic, []).append((log_time, msg))
    for log_time, msg in seen[topics.HEART_POI]:
        assert log_time == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    for k, (log_time, msg) in enumerate(seen[topics.EFFORT_COMMANDS]):
        assert log_time == k * 1_000_000 and msg.data[2] == float(k)
    assert seen[topics.HEART_FREQUENCIES][0][0] == 1_000_000_000


def test_recorder_refuses_an_existing_bag(ros_processes, tmp_path):
    (tmp_path / 'bag').mkdir()
    proc = ros_processes.start_node(
        'heart_tracking_bringup', 'bag_recorder', params={'bag_path': str(tmp_path / 'bag')}
    )
    assert_config_error(proc, 'bag_recorder', "parameter 'bag_path'", 'exists already')


def test_recorder_parameters_come_from_its_dataclass(ros_processes, tmp_path):
    from heart_tracking_bringup.bag_recorder import BagRecorderParameters

    with pytest.raises(ValueError, match='bag_path is required'):
        BagRecorderParameters()
    with pytest.raises(ValueError, match=r"topics: \['/nope'\] are not topics of the graph"):
        BagRecorderParameters(bag_path='b', topics=('/nope',))
    proc = ros_processes.start_node(
        'heart_tracking_bringup', 'bag_recorder', params={'bag_path': str(tmp_path / 'bag'), 'log_time': 'x'}
    )
    assert_config_error(proc, 'bag_recorder', "node bag_recorder: parameter 'log_time' is invalid")
    assert not (tmp_path / 'bag').exists()
