"""``cardiac topic list | echo | hz``: look at the live graph (what ``ros2 topic`` would do here).

Run them with the graph's ROS_DOMAIN_ID (``cardiac run`` prints it in <out>/run.json;
``ROS_DOMAIN_ID=<id> cardiac topic list``). Each tool is a small node of its own; it adds one
subscriber to the topic it watches, so in lockstep do not attach it to a graph whose gates
(min_*_subscribers) you want exact.
"""

from __future__ import annotations

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException


def message_class(msgtype: str):
    """The rclpy class of 'pkg/msg/Type' (or 'pkg/Type')."""
    import importlib

    parts = msgtype.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise ValueError(f'not a message type: {msgtype!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'message type {msgtype} is not installed') from None


def message_to_text(msg, indent: str = '') -> str:
    """YAML-like text of a message (what ``ros2 topic echo`` prints)."""
    lines = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            lines.append(f'{indent}{name}:')
            lines.append(message_to_text(value, indent + '  '))
        elif isinstance(value, (list, tuple)) and value and hasattr(value[0], 'get_fields_and_field_types'):
            lines.append(f'{indent}{name}:')
            for item in value:
                text = message_to_text(item, indent + '  ')
                lines.append(indent + '- ' + text.lstrip())
        else:
            if hasattr(value, 'tolist'):
                value = value.tolist()
            lines.append(f'{indent}{name}: {list(value) if isinstance(value, (tuple,)) else value!r}')
    return '\n'.join(lines)


def _qos(topic: str):
    from tracking_common_pkg import topics

    return topics.TOPIC_QOS.get(topic, topics.STREAM_QOS)


def _topic_type(node, topic: str, wait: float) -> str | None:
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        for name, types in node.get_topic_names_and_types():
            if name == topic and types:
                return types[0]
        time.sleep(0.1)
    return None


def topic_list(wait: float = 1.0) -> int:
    rclpy.init()
    node = rclpy.create_node('cardiac_topic_list')
    try:
        time.sleep(wait)
        for name, types in sorted(node.get_topic_names_and_types()):
            print(f'{name} [{", ".join(types)}]')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def topic_echo(topic: str, count: int = 0, wait: float = 5.0) -> int:
    rclpy.init()
    node = rclpy.create_node('cardiac_topic_echo')
    try:
        msgtype = _topic_type(node, topic, wait)
        if msgtype is None:
            print(f'cardiac topic echo: no publisher of {topic} within {wait:.0f} s', file=sys.stderr)
            return 2
        seen = [0]

        def callback(msg) -> None:
            print(message_to_text(msg), end='\n---\n', flush=True)
            seen[0] += 1
            if count and seen[0] >= count:
                raise SystemExit(0)

        node.create_subscription(message_class(msgtype), topic, callback, _qos(topic))
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException, SystemExit):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def topic_hz(topic: str, window: int = 1000, duration: float = 0.0, wait: float = 5.0) -> int:
    rclpy.init()
    node = rclpy.create_node('cardiac_topic_hz')
    try:
        msgtype = _topic_type(node, topic, wait)
        if msgtype is None:
            print(f'cardiac topic hz: no publisher of {topic} within {wait:.0f} s', file=sys.stderr)
            return 2
        arrivals: list[float] = []

        def callback(_msg) -> None:
            arrivals.append(time.monotonic())
            del arrivals[:-window]

        node.create_subscription(message_class(msgtype), topic, callback, _qos(topic), raw=True)
        start = time.monotonic()
        last_print = start
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            now = time.monotonic()
            if now - last_print >= 1.0 and len(arrivals) > 1:
                span = arrivals[-1] - arrivals[0]
                print(
                    f'{topic}: {(len(arrivals) - 1) / span:.1f} Hz over {len(arrivals)} messages', flush=True
                )
                last_print = now
            if duration and now - start >= duration:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
