"""``heart_source`` node: replay a heart bag or synthesize a scenario onto /heart/poi.

Lockstep (``lockstep: true``, docs/architecture.md "Time"): on each /clock tick t_k publish every
sample with stamp <= t_k not yet published plus the first sample with stamp > t_k (the
watermark); after the last sample publish /heart/end_of_data (stamp = last sample's stamp).
Stamps are the data's own times shifted so the first sample is at t = 0.

Wall clock (``lockstep: false``): publish at the recorded pace, stamped t0 + (data time) with t0
the wall time when publishing starts.

Nothing is published until /heart/poi has ``min_poi_subscribers`` matched subscriptions (and
each truth topic ``min_truth_subscribers``, when the data carries the truth: with /heart/poi behind
a relay, the recorder of the truth is not among the poi subscribers); clock
ticks received before that are processed, in order, afterwards. Truth (/heart/poi_truth,
/heart/frequencies_truth) is published with each sample when the data carries it.
A bad bag, scenario or parameter is fatal: a message naming it and exit status 2 (``run_node``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import time

from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from tracking_common_pkg import topics
from tracking_common_pkg.conversions import ns_to_time, point_msg, time_to_ns, vector_msg
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.node_main import SubscriberQuota, run_node
from tracking_common_pkg.parameters import declare_dataclass
from tracking_common_pkg.stats import NodeStats

from .replay import HeartSourceError, source_stream

NODE_NAME = 'heart_source'


@dataclass(frozen=True)
class HeartSourceParams:
    """Parameters of the ``heart_source`` node (config/heart_source.yaml)."""

    bag_path: str = parameter(
        '',
        'Heart bag directory to replay (rosbag2, MCAP); exclusive with scenario_path. Relative: the '
        "working directory's, else the bundled bag of that name; '' (and no scenario_path): the "
        'bundled benchmark_heart (share/heart_motion_pkg/bags).',
    )
    scenario_path: str = parameter(
        '', 'Scenario YAML to synthesize (config/scenarios/*.yaml); exclusive with bag_path.'
    )
    rest_position: tuple[float, float, float] = parameter(
        (0.0, 0.0, 0.0),
        "POI rest position in the robot base frame 'base_link', added to the motion",
        units='m',
    )
    lockstep: bool = parameter(
        True, 'true: driven by /clock (deterministic); false: wall clock at the recorded pace.'
    )
    min_poi_subscribers: int = parameter(
        1, 'Publish nothing until /heart/poi has this many matched subscriptions.', low=0, high=1000
    )
    min_truth_subscribers: int = parameter(
        0,
        'Also wait for this many subscriptions on each truth topic (when the data has the truth).',
        low=0,
        high=1000,
    )
    min_end_subscribers: int = parameter(
        0,
        'When stopped, first wait (5 s at most) until /heart/end_of_data has had this many '
        'subscriptions matched (over time): the latched marker reaches a late one only while this node lives.',
        low=0,
        high=1000,
    )
    gate_poll_period: float = parameter(
        0.01, 'Period of the subscriber-count check while waiting', units='s', low=0.001, high=1.0
    )
    stats_file: str = parameter('', 'If set, JSON counters are written there at shutdown.')

    def __post_init__(self) -> None:
        check_parameters(self)


class HeartSource(Node):
    """See module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        params = declare_dataclass(self, HeartSourceParams)
        self._lockstep = params.lockstep
        self._min_subscribers = params.min_poi_subscribers
        self._min_truth_subscribers = params.min_truth_subscribers
        self._stats_file = params.stats_file
        bag_path = params.bag_path
        stream = source_stream(bag_path, params.scenario_path, params.rest_position)
        self._source_name = stream.name
        self._stamps = stream.stamps_ns
        self._positions = stream.positions
        self._truth = stream.truth_positions
        self._frequencies = stream.truth_frequencies
        self._next = 0
        self._last_published_ns: int | None = None
        self._wall_t0_ns: int | None = None
        self._end_published = False
        self.stats = NodeStats(NODE_NAME)
        self.stats.published.update(
            {
                topics.HEART_POI: 0,
                topics.HEART_POI_TRUTH: 0,
                topics.HEART_FREQUENCIES_TRUTH: 0,
                topics.HEART_END_OF_DATA: 0,
            }
        )
        self.stats.received.update({topics.CLOCK: 0})
        self.stats.counters.update(
            {
                'dropped_non_finite_samples': int(stream.dropped_non_finite),
                'non_monotonic_clock': 0,
                'ticks_before_gate': 0,
            }
        )
        if stream.dropped_non_finite:
            self.get_logger().warning(f'{bag_path}: dropped {stream.dropped_non_finite} non-finite samples')

        self._poi_pub = self.create_publisher(PointStamped, topics.HEART_POI, topics.STREAM_QOS)
        self._truth_pub = (
            self.create_publisher(PointStamped, topics.HEART_POI_TRUTH, topics.STREAM_QOS)
            if self._truth is not None
            else None
        )
        self._freq_pub = (
            self.create_publisher(Vector3Stamped, topics.HEART_FREQUENCIES_TRUTH, topics.STREAM_QOS)
            if self._frequencies is not None
            else None
        )
        quota = SubscriberQuota(params.min_end_subscribers)
        self._eod_pub = self.create_publisher(
            Header, topics.HEART_END_OF_DATA, topics.MARKER_QOS, event_callbacks=quota.event_callbacks()
        )
        self.shutdown_subscribers = [quota.attach(self._eod_pub)]  # node_main.wait_for_acknowledgements
        self._gate_open = False
        self._pending_ticks: deque[int] = deque()
        self._last_tick_ns: int | None = None
        if self._lockstep:
            self.create_subscription(Clock, topics.CLOCK, self._on_clock, topics.STREAM_QOS)
        # Every timer exists before spinning starts (the EventsExecutor serves only those): the
        # wall-clock publisher is created stopped and started when the gate opens.
        self._wall_timer = (
            None
            if self._lockstep
            else self.create_timer(self._wall_period_s(), self._on_wall_timer, autostart=False)
        )
        self._gate_timer = self.create_timer(params.gate_poll_period, self._check_gate)
        waits = (
            'lockstep: publishes on each /clock tick (robot_sim); run alone, pass -p lockstep:=false '
            'for wall clock at the recorded pace'
            if self._lockstep
            else 'wall clock at the recorded pace'
        )
        self.get_logger().info(
            f'{self._source_name}: {len(self._stamps)} samples, {self._stamps[-1] * 1e-9:.3f} s, {waits}; '
            f'waiting for {self._min_subscribers} /heart/poi subscriber(s) (min_poi_subscribers)'
        )

    # -- gating -------------------------------------------------------------------------------
    def _check_gate(self) -> None:
        if self._poi_pub.get_subscription_count() < self._min_subscribers:
            return
        for truth in (self._truth_pub, self._freq_pub):  # /heart/poi_truth, /heart/frequencies_truth
            if truth is not None and truth.get_subscription_count() < self._min_truth_subscribers:
                return
        self._gate_timer.cancel()
        self._gate_open = True
        self.get_logger().info('subscribers matched; publishing')
        if self._lockstep:
            while self._pending_ticks:
                self._advance_to(self._pending_ticks.popleft())
        else:
            self._wall_t0_ns = time.time_ns()
            self._wall_timer.reset()

    def _wall_period_s(self) -> float:
        """Wall-clock publishing period [s]: at most 2 ms, at most half the sample spacing."""
        if len(self._stamps) < 2:
            return 0.002
        return min(0.002, 0.5 * float(np.median(np.diff(self._stamps))) * 1e-9)

    # -- lockstep -----------------------------------------------------------------------------
    def _on_clock(self, msg: Clock) -> None:
        self.stats.received[topics.CLOCK] += 1
        t_ns = time_to_ns(msg.clock)
        if self._last_tick_ns is not None and t_ns <= self._last_tick_ns:
            self.stats.counters['non_monotonic_clock'] += 1
            return
        self._last_tick_ns = t_ns
        if not self._gate_open:
            self.stats.counters['ticks_before_gate'] += 1
            self._pending_ticks.append(t_ns)
            return
        self._advance_to(t_ns)

    def _advance_to(self, t_ns: int) -> None:
        """Publish every sample <= t_ns plus the watermark (the first one > t_ns)."""
        n = len(self._stamps)
        while self._next < n and (self._last_published_ns is None or self._last_published_ns <= t_ns):
            self._publish_sample(self._next, int(self._stamps[self._next]))
        self._maybe_end()

    # -- wall clock ---------------------------------------------------------------------------
    def _on_wall_timer(self) -> None:
        elapsed = time.time_ns() - self._wall_t0_ns
        n = len(self._stamps)
        while self._next < n and self._stamps[self._next] <= elapsed:
            self._publish_sample(self._next, self._wall_t0_ns + int(self._stamps[self._next]))
        self._maybe_end()
        if self._end_published:
            self._wall_timer.cancel()

    # -- publishing ---------------------------------------------------------------------------
    def _publish_sample(self, j: int, stamp_ns: int) -> None:
        self._poi_pub.publish(point_msg(stamp_ns, self._positions[j]))
        self.stats.published[topics.HEART_POI] += 1
        if self._truth_pub is not None:
            self._truth_pub.publish(point_msg(stamp_ns, self._truth[j]))
            self.stats.published[topics.HEART_POI_TRUTH] += 1
        if self._freq_pub is not None:
            self._freq_pub.publish(
                vector_msg(stamp_ns, (self._frequencies[j, 0], self._frequencies[j, 1], 0.0))
            )
            self.stats.published[topics.HEART_FREQUENCIES_TRUTH] += 1
        self._last_published_ns = stamp_ns
        self._next = j + 1

    def _maybe_end(self) -> None:
        if self._end_published or self._next < len(self._stamps):
            return
        header = Header()
        header.stamp = ns_to_time(self._last_published_ns)
        header.frame_id = self._source_name
        self._eod_pub.publish(header)
        self.stats.published[topics.HEART_END_OF_DATA] += 1
        self._end_published = True
        self.get_logger().info(f'end of data: {self._next} samples, last stamp {self._last_published_ns} ns')

    def destroy_node(self) -> None:
        self.stats.write(self._stats_file)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(HeartSource, args, config_errors=(HeartSourceError, ValueError))


if __name__ == '__main__':
    raise SystemExit(main())
