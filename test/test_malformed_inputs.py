"""Malformed messages on every input of every node, over DDS: truncated CDR bytes published raw,
wrong array lengths, non-finite values and undecodable estimates. Each node survives, counts what
it can see (raw subscriptions parse the bytes themselves; on typed subscriptions rmw drops bytes
it cannot deserialise before rclpy sees them), and afterwards still does its job exactly.

The controller inputs are the base class's (TrackingControllerNode), common to output_regulator,
mpc_controller and computed_torque_pd; computed_torque_pd is the cheapest to run. robot_sim's
wrong-length and non-finite commands are tested in robot_sim_pkg (here: truncated bytes)."""

import json
import math
from pathlib import Path
import time

import numpy as np
import pytest

from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import estimate_to_msg, ns_to_time, point_msg
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_controller_pkg.controller_harness import (
    run_core_in_lockstep,
    run_node_in_lockstep,
    scripted_heart,
)
from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
RATE = 250.0
ESTIMATE = FrequencyEstimate(1_000_000_000, 2.146, 12.591, 1e-5, 'ok', 'fitted', 'fitted')


class Probe:
    """Publishers on the given topics (typed, so raw bytes can be sent too) and a few subscribers."""

    def __init__(self, pubs, subs=()):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('malformed_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pub = {t: self.node.create_publisher(cls, t, topics.TOPIC_QOS[t]) for t, cls in pubs}
        self.got: dict[str, list] = {t: [] for t, _ in subs}
        for t, cls in subs:
            self.node.create_subscription(cls, t, self.got[t].append, topics.TOPIC_QOS[t])

    def spin_until(self, condition, timeout, what, procs):
        deadline = time.monotonic() + timeout
        while not condition():
            for p in procs:
                assert p.poll() is None, f'{p.name} exited {p.poll()}\n{p.log_tail()}'
            assert time.monotonic() < deadline, f'timed out waiting for {what}\n' + '\n'.join(
                p.log_tail() for p in procs
            )
            self.executor.spin_once(timeout_sec=0.05)

    def matched(self, counts):
        return all(self.pub[t].get_subscription_count() >= n for t, n in counts.items())

    def matched_node(self, topic, node_name):
        """``node_name`` subscribes to ``topic`` and every subscription the graph shows on it is
        matched to our publisher (a count alone can be met by another node's subscription)."""
        infos = self.node.get_subscriptions_info_by_topic(topic)
        names = {info.node_name for info in infos}
        return node_name in names and self.pub[topic].get_subscription_count() >= len(infos)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def _truncated(msg) -> list[bytes]:
    from rclpy.serialization import serialize_message

    raw = serialize_message(msg)
    return [raw[: len(raw) // 2], raw[:6], b'\x00\x01\x00\x00']


def test_controller_inputs_malformed_then_the_loop_is_the_cores(ros_processes, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    stats = tmp_path / 'stats.json'
    proc = ros_processes.start_node(
        'tracking_controller_pkg',
        'computed_torque_pd',
        params={'control_rate': RATE, 'min_command_subscribers': 1, 'stats_file': str(stats)},
        params_files=[WORKSPACE / 'config' / 'phantom.yaml'],
    )
    inputs = [
        (topics.HEART_POI, PointStamped),
        (topics.JOINT_STATES, JointState),
        (topics.HEART_FREQUENCIES, DiagnosticArray),
        (topics.HEART_END_OF_DATA, Header),
    ]
    probe = Probe(inputs)
    try:
        probe.spin_until(lambda: probe.matched(dict.fromkeys(probe.pub, 1)), 30.0, 'the controller', [proc])
        good_joint = JointState(name=list(topics.JOINT_NAMES), position=[0.0] * 3, velocity=[0.0] * 3)
        good = {
            topics.HEART_POI: point_msg(0, (0.0, 0.0, 0.0)),
            topics.JOINT_STATES: good_joint,
            topics.HEART_FREQUENCIES: estimate_to_msg(ESTIMATE),
            topics.HEART_END_OF_DATA: Header(frame_id='x' * 16),
        }
        for topic, _ in inputs:
            for raw in _truncated(good[topic]):
                probe.pub[topic].publish(raw)
        # Wrong lengths, non-finite joint state (stamp 0: must not consume step 0), an estimate
        # without its values.
        short = JointState(name=['joint1', 'joint2'], position=[0.0, 0.0], velocity=[0.0, 0.0])
        probe.pub[topics.JOINT_STATES].publish(short)
        probe.pub[topics.JOINT_STATES].publish(
            JointState(name=list(topics.JOINT_NAMES), position=[0.0, math.nan, 0.0], velocity=[0.0] * 3)
        )
        empty = estimate_to_msg(ESTIMATE)
        empty.status[0].values = []
        probe.pub[topics.HEART_FREQUENCIES].publish(empty)
        probe.spin(1.0)
    finally:
        probe.close()
    # Then the real loop: the commands are the core's own, bit for bit (nothing malformed got in).
    stamps, positions = scripted_heart(1.2)
    n_steps = int(round(1.0 * RATE))
    run = run_node_in_lockstep(proc, stamps, positions, [ESTIMATE], RATE, n_steps)
    assert ros_processes.stop(proc) == 0
    core = ComputedTorquePd(ComputedTorquePdParams(control_rate=RATE), PhantomParams())
    np.testing.assert_array_equal(
        run.commands, run_core_in_lockstep(core, stamps, positions, [ESTIMATE], RATE, n_steps)
    )
    counters = json.loads(stats.read_text())['counters']
    assert counters['malformed_poi'] == 3  # raw subscription: every truncated message counted
    assert counters['malformed_joint_states'] == 3 + 1  # 3 truncated + the 2-joint message
    assert counters['malformed_estimates'] == 1
    assert counters['warned_joint'] == 1  # the NaN joint state, rejected
    log = proc.log_path.read_text()
    assert '/joint_states needs 3 positions and 3 velocities, got 2 and 2' in log
    assert '/heart/poi message could not be deserialised' in log


def test_heart_nodes_and_robot_sim_survive_truncated_bytes_and_go_on(ros_processes, tmp_path):
    """heart_source (/clock), frequency_estimator (/heart/poi, /heart/end_of_data) and robot_sim
    (/effort_controller/commands) get truncated CDR on every input, then valid input: heart_source
    answers the next tick, the estimator publishes the boundary estimate, robot_sim counts each
    malformed command and keeps waiting for a valid one."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray, Header

    hs = ros_processes.start_node(
        'heart_motion_pkg',
        'heart_source',
        params={'bag_path': str(WORKSPACE / 'bags' / 'short_heart'), 'min_poi_subscribers': 1},
    )
    fe = ros_processes.start_node('heart_motion_pkg', 'frequency_estimator')
    rs_stats = tmp_path / 'robot_sim.json'
    rs = ros_processes.start_node(
        'robot_sim_pkg',
        'robot_sim',
        # Two command publishers wanted, one exists (the probe): robot_sim never steps, so its /clock
        # does not mix with the probe's, but it receives and parses every command; it waits as long
        # as the test does (its 60 s start-up stall once ended it while the test still waited).
        params={
            'duration': 0.5,
            'min_command_publishers': 2,
            'startup_timeout': 0.0,
            'stats_file': str(rs_stats),
        },
    )
    procs = [hs, fe, rs]
    probe = Probe(
        [
            (topics.CLOCK, Clock),
            (topics.HEART_POI, PointStamped),
            (topics.HEART_END_OF_DATA, Header),
            (topics.EFFORT_COMMANDS, Float64MultiArray),
        ],
        subs=[(topics.HEART_FREQUENCIES, DiagnosticArray)],
    )
    # heart_source's samples arrive on a subscription of the probe's own (not its publisher).
    samples: list = []
    probe.node.create_subscription(PointStamped, topics.HEART_POI, samples.append, topics.STREAM_QOS)
    try:
        wanted = {
            topics.CLOCK: 1,
            topics.HEART_POI: 1,
            topics.HEART_END_OF_DATA: 1,
            topics.EFFORT_COMMANDS: 1,
        }
        probe.spin_until(lambda: probe.matched(wanted), 30.0, 'every node', procs)
        # /heart/poi has three subscribers (the estimator, robot_sim's supervisor, the probe's own):
        # a count of one was met before the estimator's matched, and its samples were lost once.
        for topic in (topics.HEART_POI, topics.HEART_END_OF_DATA):
            probe.spin_until(
                lambda topic=topic: probe.matched_node(topic, 'frequency_estimator'),
                30.0,
                f'the estimator on {topic}',
                procs,
            )
        good = {
            topics.CLOCK: Clock(clock=ns_to_time(0)),
            topics.HEART_POI: point_msg(0, (0.0, 0.0, 0.0)),
            topics.HEART_END_OF_DATA: Header(frame_id='x' * 16),
            topics.EFFORT_COMMANDS: Float64MultiArray(data=[0.0, 0.0, 0.0]),
        }
        for topic, msg in good.items():
            for raw in _truncated(msg):
                probe.pub[topic].publish(raw)
        probe.spin(1.0)
        # Valid input after the garbage.
        probe.pub[topics.CLOCK].publish(Clock(clock=ns_to_time(0)))
        probe.spin_until(lambda: len(samples) >= 2, 30.0, 'the samples of tick 0', procs)
        stamps, positions = scripted_heart(1.5)
        for s, p in zip(stamps, positions, strict=True):
            probe.pub[topics.HEART_POI].publish(point_msg(int(s), p))
        probe.pub[topics.HEART_END_OF_DATA].publish(Header(stamp=ns_to_time(int(stamps[-1])), frame_id='t'))
        got = probe.got[topics.HEART_FREQUENCIES]
        probe.spin_until(lambda: len(got) >= 1, 60.0, 'the estimate at t_b = 1 s', procs)
        assert got[0].header.stamp.sec == 1 and got[0].header.stamp.nanosec == 0
    finally:
        probe.close()
    for p in procs:
        assert p.poll() is None, p.log_tail()
    codes = ros_processes.stop_all()
    assert codes['heart_source'] == 0 and codes['frequency_estimator'] == 0, codes
    counters = json.loads(rs_stats.read_text())['counters']
    assert counters['rejected_malformed'] == 3
    assert 'cannot deserialize' in rs.log_path.read_text()
