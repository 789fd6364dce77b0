"""bag_recorder: write every topic of the run, as received, to a rosbag2 bag with MCAP storage.

Subscriptions are raw (serialized): the CDR bytes DDS delivers are written unchanged, with the
Jazzy message definitions from the rosbags typestore, so ``ros2 bag``, Foxglove and ``rosbags``
read the bag. Each QoS is the topic's own (``tracking_common_pkg.topics.TOPIC_QOS``): reliable
and keep-all for the lockstep streams, transient local for the latched estimates and the
end-of-data marker.

Log time (``log_time`` parameter):
* ``stamp`` (default): the message's own stamp -- header.stamp, Clock.clock, or the command's
  'effort@<ns>' label -- which in lockstep is sim time, so two runs give identical bags. A
  message without a readable stamp falls back to the receive time (counted).
* ``receive``: the recorder's receive time (system clock) for every message.

On SIGINT/SIGTERM the bag is closed (metadata.yaml written) and ``stats_file`` gets the received
counts; while running, ``stats_file`` is rewritten every ``stats_period`` seconds so a runner can
wait until the recorder has everything the publishers sent.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header

from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import stamp_from_cdr
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare_dataclass
from tracking_common_pkg.stats import write_stats_file

MESSAGE_CLASSES = {
    'rosgraph_msgs/msg/Clock': Clock,
    'geometry_msgs/msg/PointStamped': PointStamped,
    'geometry_msgs/msg/Vector3Stamped': Vector3Stamped,
    'std_msgs/msg/Header': Header,
    'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
    'sensor_msgs/msg/JointState': JointState,
    'std_msgs/msg/Float64MultiArray': Float64MultiArray,
}
LOG_TIMES = ('stamp', 'receive')


def rosbags_qos(profile: QoSProfile) -> Qos:
    """The rosbags spelling of an rclpy QoS profile (for the bag's offered_qos_profiles)."""
    zero = QosTime(sec=0, nsec=0)
    history = QosHistory.KEEP_ALL if profile.history == HistoryPolicy.KEEP_ALL else QosHistory.KEEP_LAST
    reliability = (
        QosReliability.RELIABLE
        if profile.reliability == ReliabilityPolicy.RELIABLE
        else QosReliability.BEST_EFFORT
    )
    durability = (
        QosDurability.TRANSIENT_LOCAL
        if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        else QosDurability.VOLATILE
    )
    return Qos(
        history=history,
        depth=int(profile.depth),
        reliability=reliability,
        durability=durability,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


@dataclass(frozen=True)
class BagRecorderParameters:
    """bag_recorder's ROS parameters (read once at start-up)."""

    bag_path: str = parameter('', 'output bag directory (must not exist yet)')
    topics: tuple[str, ...] = parameter(
        tuple(topics.TOPIC_TYPES),
        'topics to record (each must be a topic of the graph, tracking_common_pkg.topics)',
    )
    log_time: str = parameter(
        'stamp', "'stamp' (message stamp, reproducible) or 'receive' (receive time)", choices=LOG_TIMES
    )
    stats_file: str = parameter(
        '', 'JSON counters written at shutdown and every stats_period s while running'
    )
    stats_period: float = parameter(
        0.5,
        'time between progress rewrites of stats_file (0: only at shutdown)',
        units='s',
        low=0.0,
        high=60.0,
    )

    def __post_init__(self) -> None:
        check_parameters(self)
        if not self.bag_path:
            raise ValueError('BagRecorderParameters.bag_path is required (output bag directory)')
        unknown = [t for t in self.topics if t not in topics.TOPIC_TYPES]
        if unknown:
            raise ValueError(
                f'BagRecorderParameters.topics: {unknown} are not topics of the graph '
                f'(known: {sorted(topics.TOPIC_TYPES)})'
            )


class BagRecorder(Node):
    """Records ``topics`` (default: every topic of the graph) to ``bag_path``."""

    def __init__(self, **kwargs) -> None:
        super().__init__('bag_recorder', **kwargs)
        params = declare_dataclass(self, BagRecorderParameters)
        bag_path = params.bag_path
        topic_names = list(params.topics)
        self._log_time = params.log_time
        self._stats_file = params.stats_file
        if Path(bag_path).exists():
            raise ValueError(
                f"parameter 'bag_path': {bag_path} exists already; the recorder never overwrites"
            )

        typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(bag_path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._received = dict.fromkeys(topic_names, 0)
        self._unstamped = dict.fromkeys(topic_names, 0)
        self._last_written_counts: dict[str, int] | None = None
        self._raw_subscriptions = []
        for name in topic_names:
            msgtype = topics.TOPIC_TYPES[name]
            qos = topics.TOPIC_QOS[name]
            connection = self._writer.add_connection(
                name, msgtype, typestore=typestore, offered_qos_profiles=[rosbags_qos(qos)]
            )
            self._raw_subscriptions.append(
                self.create_subscription(
                    MESSAGE_CLASSES[msgtype],
                    name,
                    self._make_callback(name, msgtype, connection),
                    qos,
                    raw=True,
                )
            )
        if self._stats_file and params.stats_period > 0.0:
            self.create_timer(params.stats_period, self._write_progress)
        self.get_logger().info(
            f'recording {len(topic_names)} topics to {bag_path} (log time: {self._log_time})'
        )

    def _make_callback(self, name: str, msgtype: str, connection):
        def callback(data: bytes) -> None:
            stamp = stamp_from_cdr(msgtype, data) if self._log_time == 'stamp' else None
            if stamp is None:
                if self._log_time == 'stamp':
                    self._unstamped[name] += 1
                stamp = self.get_clock().now().nanoseconds
            self._writer.write(connection, stamp, data)
            self._received[name] += 1

        return callback

    def stats(self) -> dict:
        return {
            'node': self.get_name(),
            'published': {},
            'received': dict(self._received),
            'counters': {f'unstamped{t.replace("/", "_")}': n for t, n in self._unstamped.items() if n},
        }

    def _write_progress(self) -> None:
        if self._received != self._last_written_counts:
            write_stats_file(self._stats_file, self.stats())
            self._last_written_counts = dict(self._received)

    def close(self) -> None:
        """Close the bag (writes the MCAP index and metadata.yaml) and the final stats."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            if self._stats_file:
                stats = self.stats()
                stats['closed'] = True
                write_stats_file(self._stats_file, stats)
            # The context may already be shut down (SIGINT): report on stderr, not through rosout.
            print(f'[bag_recorder] bag closed: {sum(self._received.values())} messages', file=sys.stderr)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(BagRecorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
