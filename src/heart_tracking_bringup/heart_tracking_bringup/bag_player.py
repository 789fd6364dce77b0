"""``bag_player`` node: ``ros2 bag play`` as a node of the graph (``cardiac bag play`` is its CLI twin).

Publishes every message of a bag (its recorded bytes, each topic with the graph's QoS) at the
pace of its log times, scaled by ``rate``, and with ``clock_rate`` > 0 the bag's time on /clock
that many times a second, as ``ros2 bag play BAG --rate R --clock HZ`` does. Replaces
heart_source in a wall-clock graph fed by a heart bag: robot_sim then runs with
``use_sim_time: true`` and stamps its states on the bag's time, so the heart samples, which keep
their recorded stamps, line up with them (``graph.GraphSettings(heart_source=False)``). Unlike
``ros2 bag play`` it can wait for subscribers first (``min_poi_subscribers``,
``min_clock_subscribers``: nothing is lost at start-up, so a recording of it can be checked
count for count). After the last message it stays up, idle, as heart_source does; it writes its
counts to ``stats_file`` at shutdown.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys
import time

from rclpy.node import Node
from rclpy.task import Future
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock

from tracking_common_pkg import topics
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare_dataclass
from tracking_common_pkg.stats import NodeStats

from .topic_tools import message_class

NODE_NAME = 'bag_player'


@dataclass(frozen=True)
class BagPlayerParams:
    """Parameters of the ``bag_player`` node."""

    bag_path: str = parameter(
        '', 'Bag directory to play (rosbag2); relative: the working directory, else a bundled bag.'
    )
    rate: float = parameter(1.0, 'Playback speed factor', low=0.01, high=100.0)
    clock_rate: float = parameter(
        0.0, "Publish the bag's time on /clock this often (0: no /clock)", units='Hz', low=0.0, high=10000.0
    )
    min_poi_subscribers: int = parameter(
        0, 'Publish nothing until /heart/poi has this many matched subscriptions.', low=0, high=1000
    )
    min_clock_subscribers: int = parameter(
        0, 'Publish nothing until /clock has this many matched subscriptions.', low=0, high=1000
    )
    topics: str = parameter('', 'Only these topics, comma-separated (empty: every topic of the bag).')
    loop: bool = parameter(False, 'Play again and again (until stopped).')
    exit_when_done: bool = parameter(
        False, 'Exit 0 after the last message (as ros2 bag play); false: stay up, idle, as heart_source.'
    )
    start_delay: float = parameter(
        0.0,
        'Wait this long after start-up (and the gates) before playing (discovery)',
        units='s',
        low=0.0,
        high=60.0,
    )
    stats_file: str = parameter('', 'If set, JSON counters are written there at shutdown.')

    def __post_init__(self) -> None:
        check_parameters(self)


class BagPlayer(Node):
    """See module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        params = declare_dataclass(self, BagPlayerParams)
        self._params = params
        from heart_motion_pkg.replay import resolve_bag_path

        path = Path(resolve_bag_path(params.bag_path)) if params.bag_path else None
        if path is None or not (path / 'metadata.yaml').is_file():
            raise ValueError(f"parameter 'bag_path': {params.bag_path!r}: no such bag directory")
        only = {t.strip() for t in params.topics.split(',') if t.strip()}
        try:
            with Reader(path) as reader:
                known = {c.topic for c in reader.connections}
                conns = {c.id: c for c in reader.connections if not only or c.topic in only}
                wanted = list(conns.values())
                self._messages = [
                    (log_ns, conn.id, bytes(raw)) for conn, log_ns, raw in reader.messages(connections=wanted)
                ]
        except Exception as exc:  # rosbags raises several types for damaged bags (truncated, garbled)
            raise ValueError(
                f"parameter 'bag_path': {path}: cannot read the bag ({type(exc).__name__}: {exc})"
            ) from None
        unknown = sorted(only - known)
        if unknown:
            raise ValueError(f"parameter 'topics': {unknown} are not in {path} (topics: {sorted(known)})")
        self._bag_pubs = {
            cid: self.create_publisher(
                message_class(c.msgtype), c.topic, topics.TOPIC_QOS.get(c.topic, topics.STREAM_QOS)
            )
            for cid, c in conns.items()
        }
        self._topic = {cid: c.topic for cid, c in conns.items()}
        self._poi_pub = next(
            (p for cid, p in self._bag_pubs.items() if conns[cid].topic == topics.HEART_POI), None
        )
        self._clock_pub = (
            self.create_publisher(Clock, topics.CLOCK, topics.STREAM_QOS) if params.clock_rate else None
        )
        self.stats = NodeStats(NODE_NAME)
        self.stats.published.update(dict.fromkeys(self._topic.values(), 0))
        if self._clock_pub is not None:
            self.stats.published[topics.CLOCK] = 0
        self.finished = Future()
        self.exit_code = 0
        self._done_at: float | None = None
        self._next = 0
        self._start_wall: float | None = None
        self._gate_time: float | None = None
        self._start_log = self._messages[0][0] if self._messages else 0
        self._next_clock_ns = self._start_log
        self._clock_period_ns = int(round(1e9 / params.clock_rate)) if params.clock_rate else 0
        self.create_timer(0.001, self._on_timer)
        self.get_logger().info(
            f'{path.name}: {len(self._messages)} messages on {sorted(self._topic.values())} at {params.rate:g}x'
            + (f', /clock at {params.clock_rate:g} Hz' if params.clock_rate else '')
            + f'; waiting for {params.min_poi_subscribers} /heart/poi and {params.min_clock_subscribers} '
            '/clock subscriber(s) (min_poi_subscribers, min_clock_subscribers)'
        )

    def _ready(self) -> bool:
        p = self._params
        poi = self._poi_pub.get_subscription_count() if self._poi_pub is not None else 0
        clock = self._clock_pub.get_subscription_count() if self._clock_pub is not None else 0
        return poi >= p.min_poi_subscribers and clock >= p.min_clock_subscribers

    def _on_timer(self) -> None:
        if self._done_at is not None:
            if time.monotonic() - self._done_at > 0.5 and not self.finished.done():  # in-flight: delivered
                self.finished.set_result(0)
            return
        if self._start_wall is None:
            if not self._ready():
                return
            if self._gate_time is None:
                self._gate_time = time.monotonic()
            if time.monotonic() - self._gate_time < self._params.start_delay:
                return
            self._start_wall = time.monotonic()
            self.get_logger().info('subscribers matched; playing')
        bag_now = self._start_log + int((time.monotonic() - self._start_wall) * self._params.rate * 1e9)
        if self._clock_pub is not None and self._next < len(self._messages):
            while self._next_clock_ns <= bag_now:
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(self._next_clock_ns, 1_000_000_000)
                self._clock_pub.publish(msg)
                self.stats.published[topics.CLOCK] += 1
                self._next_clock_ns += self._clock_period_ns
        while self._next < len(self._messages) and self._messages[self._next][0] <= bag_now:
            _, cid, raw = self._messages[self._next]
            self._bag_pubs[cid].publish(raw)
            self.stats.published[self._topic[cid]] += 1
            self._next += 1
            if self._next == len(self._messages):
                self._end_of_pass()
                return

    def _end_of_pass(self) -> None:
        print(f'[{self.get_name()}] {len(self._messages)} messages published', file=sys.stderr, flush=True)
        if self._params.loop:
            self._next, self._start_wall = 0, time.monotonic()
            self._next_clock_ns = self._start_log
        elif self._params.exit_when_done:
            self._done_at = time.monotonic()

    def destroy_node(self) -> None:
        self.stats.write(self._params.stats_file)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(BagPlayer, args)


if __name__ == '__main__':
    raise SystemExit(main())
