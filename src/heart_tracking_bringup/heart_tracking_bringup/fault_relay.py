"""``fault_relay`` node: forward one topic to another with a scripted fault (``core.relay_faults``).

Put it between a publisher and its subscribers by remapping the publisher's topic
(``--ros-args -r /effort_controller/commands:=/effort_controller/commands_raw``) and starting the
relay with ``input_topic`` = the remapped name, ``output_topic`` = the real one; the runner does
both through ``runner_hooks.NodeLaunch`` (``fault_campaign``). Messages are forwarded in order,
serialized as received unless the fault changes them (``nan_values``, ``stamp_jump``: decoded, changed,
re-serialized). Nothing is forwarded until the output has ``min_output_subscribers`` matched
subscriptions (received messages wait in order), so a lockstep graph loses nothing at start-up.
Stats: ``published``/``received`` per topic, counters ``faulty``, ``held_max``.
"""

from __future__ import annotations

from collections import deque
import math
import time

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import (
    parse_command,
    parse_joint_state,
    parse_point_stamped,
    stamp_from_label,
)
from tracking_common_pkg.conversions import ns_to_time
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare_dataclass
from tracking_common_pkg.stats import NodeStats

from .core.relay_faults import RelayFaultParams, RelaySchedule

NODE_NAME = 'fault_relay'


class FaultRelay(Node):
    """See module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = declare_dataclass(self, RelayFaultParams)
        p = self.params
        self._type = PointStamped if p.message_type == 'point' else Float64MultiArray
        self._schedule = RelaySchedule(p)
        self._queue: deque[tuple[float, bytes]] = deque()
        self._gate_open = p.min_output_subscribers == 0
        self.stats = NodeStats(self.get_name())
        self.stats.received[p.input_topic] = 0
        self.stats.published[p.output_topic] = 0
        self.stats.counters.update({'faulty': 0, 'held_max': 0})
        qos = topics.TOPIC_QOS.get(p.output_topic, topics.STREAM_QOS)
        self._pub = self.create_publisher(self._type, p.output_topic, qos)
        self.create_subscription(self._type, p.input_topic, self._on_message, qos, raw=True)
        if p.origin_topic:
            self.create_subscription(
                JointState,
                p.origin_topic,
                lambda raw: self._schedule.origin(parse_joint_state(raw)[0]),
                topics.STREAM_QOS,
                raw=True,
            )
        self.create_timer(0.001, self._flush)
        origin = p.origin_topic or 'the first message'
        self.get_logger().info(
            f'{p.input_topic} -> {p.output_topic}: {p.kind} from {p.start_s:g} s after {origin}'
        )

    def _stamp_ns(self, raw: bytes) -> int:
        if self.params.message_type == 'point':
            return parse_point_stamped(raw)[0]
        stamp = parse_command(raw)[1]
        return time.monotonic_ns() if stamp is None else stamp

    def _changed(self, raw: bytes) -> bytes:
        msg = deserialize_message(raw, self._type)
        p = self.params
        if p.kind == 'nan_values':
            if p.message_type == 'point':
                msg.point.x = msg.point.y = msg.point.z = math.nan
            else:
                msg.data = [math.nan] * len(msg.data)
        elif p.message_type == 'point':
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            msg.header.stamp = ns_to_time(stamp + round(p.stamp_jump_s * 1e9))
        elif msg.layout.dim and stamp_from_label(msg.layout.dim[0].label) is not None:
            stamp = stamp_from_label(msg.layout.dim[0].label) + round(p.stamp_jump_s * 1e9)
            msg.layout.dim[0].label = f'effort@{stamp}'
        return serialize_message(msg)

    def _on_message(self, raw: bytes) -> None:
        self.stats.received[self.params.input_topic] += 1
        faulty = self._schedule.faulty(self._stamp_ns(raw))
        if faulty:
            self.stats.counters['faulty'] += 1
            if self.params.kind in ('nan_values', 'stamp_jump'):
                raw = self._changed(raw)
        self._queue.append((self._schedule.release_s(time.monotonic(), faulty), raw))
        self.stats.counters['held_max'] = max(self.stats.counters['held_max'], len(self._queue))
        self._flush()

    def _flush(self) -> None:
        if not self._gate_open:
            if self._pub.get_subscription_count() < self.params.min_output_subscribers:
                return
            self._gate_open = True
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            self._pub.publish(self._queue.popleft()[1])
            self.stats.published[self.params.output_topic] += 1

    def destroy_node(self) -> None:
        self.stats.write(self.params.stats_file)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(FaultRelay, args, config_errors=(ValueError,))


if __name__ == '__main__':
    raise SystemExit(main())
