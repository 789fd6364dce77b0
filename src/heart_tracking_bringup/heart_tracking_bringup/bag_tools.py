"""``cardiac bag info | play``: what ``ros2 bag info`` and ``ros2 bag play`` would do here.

``play`` republishes every topic of the bag (serialized bytes, as recorded) at the recorded pace
of its log times, scaled by ``rate``, with each topic's QoS from the graph contract (or reliable
keep-all for other topics). Needs ROS_DOMAIN_ID of the graph you want to feed.
"""

from __future__ import annotations

from pathlib import Path
import sys
import time

from rosbags.rosbag2 import Reader


def bag_info(path: Path) -> str:
    if not path.exists():
        raise FileNotFoundError(f'bag {path} does not exist')
    with Reader(path) as reader:
        lines = [
            f'bag:       {path}',
            f'messages:  {reader.message_count}',
            f'duration:  {reader.duration * 1e-9:.3f} s',
            f'start:     {reader.start_time * 1e-9:.9f} s',
            f'end:       {reader.end_time * 1e-9:.9f} s',
            'topics:',
        ]
        width = max((len(c.topic) for c in reader.connections), default=0)
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            lines.append(f'  {conn.topic.ljust(width)}  {conn.msgcount:8d}  {conn.msgtype}')
    return '\n'.join(lines)


def play(path: Path, rate: float = 1.0, topics: list[str] | None = None, loop: bool = False) -> int:
    if not path.exists():
        print(f'cardiac bag play: bag {path} does not exist', file=sys.stderr)
        return 2
    if not rate > 0.0:
        print(f'cardiac bag play: --rate must be positive, got {rate}', file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from tracking_common_pkg import topics as graph_topics

    from .topic_tools import message_class

    rclpy.init()
    node = rclpy.create_node('cardiac_bag_play')
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            publishers = {}
            for conn in conns:
                qos = graph_topics.TOPIC_QOS.get(conn.topic, graph_topics.STREAM_QOS)
                publishers[conn.id] = node.create_publisher(message_class(conn.msgtype), conn.topic, qos)
            time.sleep(1.0)  # discovery
            while True:
                start_wall = time.monotonic()
                start_log = None
                count = 0
                for conn, log_time, raw in reader.messages(connections=conns):
                    if start_log is None:
                        start_log = log_time
                    due = start_wall + (log_time - start_log) * 1e-9 / rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    publishers[conn.id].publish(bytes(raw))
                    count += 1
                print(f'cardiac bag play: {count} messages published', file=sys.stderr)
                if not loop:
                    break
            for pub in publishers.values():
                pub.wait_for_all_acked(rclpy.duration.Duration(seconds=2.0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
