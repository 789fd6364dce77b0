"""``cardiac topic list | echo | hz``: look at the live graph (what ``ros2 topic`` would do here).

Run them with the graph's ROS_DOMAIN_ID (``cardiac run`` prints it in <out>/run.json;
``ROS_DOMAIN_ID=<id> cardiac topic list``). Each tool is a small node of its own; it adds one
subscriber to the topic it watches, so in lockstep do not attach it to a graph whose gates
(min_*_subscribers) you want exact.

As their ros2cli namesakes: ``echo`` writes and flushes one message at a time (a pipe gets each
message as it arrives), stops after ``--once`` / ``--count N``, shortens arrays longer than
``--truncate-length`` (default 128) and replaces every array by its type and length with
``--no-arr``; Ctrl-C, SIGTERM or a closed pipe end every tool quietly with exit 0.
"""

from __future__ import annotations

from collections.abc import Callable
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from tracking_common_pkg.ros_env import use_dds_profiles

#: Ends a tool quietly: the context was shut down by a signal (rclpy's handlers) or we stopped.
_QUIET = (KeyboardInterrupt, ExternalShutdownException, BrokenPipeError)


class _Stop(Exception):  # noqa: N818 - a signal, not an error
    """SIGTERM (rclpy's own handler is replaced so the tool can close its node cleanly)."""


def _run_tool(name: str, body: Callable[[object], int]) -> int:
    """Run ``body(node)`` with a node of its own; Ctrl-C, SIGTERM and a closed stdout end it
    quietly (exit 0); the node and the context are always released without a traceback."""
    context = rclpy.Context()
    use_dds_profiles(os.environ)  # as the graph's nodes do (tracking_common_pkg.node_main)
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _on_signal(signum, frame):
        raise _Stop()

    for sig in previous:
        signal.signal(sig, _on_signal)
    node = None
    try:
        node = rclpy.create_node(name, context=context)
        return body(node)
    except (_Stop, *_QUIET) as exc:
        if isinstance(exc, BrokenPipeError):  # the reader went away: say nothing more to it
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        try:
            if node is not None:
                node.destroy_node()
        except Exception:  # shutting down: nothing left to report it to
            pass
        rclpy.try_shutdown(context=context)


def _spin_once(node, timeout: float = 0.1) -> None:
    from rclpy.executors import SingleThreadedExecutor

    executor = getattr(node, '_cardiac_executor', None)
    if executor is None:
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        node._cardiac_executor = executor
    executor.spin_once(timeout_sec=timeout)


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


def _array_text(type_name: str, length: int) -> str:
    """``ros2 topic echo --no-arr``'s placeholder: '<sequence type: double, length: 3>'."""
    if type_name.startswith('sequence<'):
        inner = type_name[len('sequence<') :].split('>')[0].split(',')[0]
        return f"'<sequence type: {inner}, length: {length}>'"
    return f"'<array type: {type_name}>'"


def message_to_text(msg, indent: str = '', *, no_arr: bool = False, truncate_length: int = 128) -> str:
    """YAML-like text of a message (what ``ros2 topic echo`` prints): arrays longer than
    ``truncate_length`` (0: no limit) end in '...'; ``no_arr`` prints only each array's type and
    length."""
    lines = []
    for name, type_name in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            lines.append(f'{indent}{name}:')
            lines.append(
                message_to_text(value, indent + '  ', no_arr=no_arr, truncate_length=truncate_length)
            )
            continue
        is_array = isinstance(value, (list, tuple)) or (
            hasattr(value, 'tolist') and hasattr(value, '__len__')
        )
        if is_array and no_arr:
            lines.append(f'{indent}{name}: {_array_text(type_name, len(value))}')
            continue
        if is_array and value is not None and len(value) and hasattr(value[0], 'get_fields_and_field_types'):
            lines.append(f'{indent}{name}:')
            items = list(value)
            shown = items[:truncate_length] if truncate_length else items
            for item in shown:
                text = message_to_text(item, indent + '  ', no_arr=no_arr, truncate_length=truncate_length)
                lines.append(indent + '- ' + text.lstrip())
            if len(shown) < len(items):
                lines.append(indent + '- ...')
            continue
        if hasattr(value, 'tolist'):
            value = value.tolist()
        if isinstance(value, (list, tuple)):
            value = list(value)
            if truncate_length and len(value) > truncate_length:
                lines.append(f'{indent}{name}: {value[:truncate_length]!r}'[:-1] + ", '...']")
                continue
        lines.append(f'{indent}{name}: {value!r}')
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
    def body(node) -> int:
        time.sleep(wait)
        for name, types in sorted(node.get_topic_names_and_types()):
            print(f'{name} [{", ".join(types)}]', flush=True)
        return 0

    return _run_tool('cardiac_topic_list', body)


def topic_echo(
    topic: str,
    count: int = 0,
    wait: float = 5.0,
    *,
    no_arr: bool = False,
    truncate_length: int = 128,
    out=None,
) -> int:
    """Print each message of ``topic`` as it arrives (written and flushed one at a time) until
    ``count`` messages (0: until Ctrl-C / SIGTERM)."""

    def body(node) -> int:
        msgtype = _topic_type(node, topic, wait)
        if msgtype is None:
            print(f'cardiac topic echo: no publisher of {topic} within {wait:.0f} s', file=sys.stderr)
            return 2
        stream = out or sys.stdout
        seen = [0]

        def callback(msg) -> None:
            if count and seen[0] >= count:
                return
            stream.write(message_to_text(msg, no_arr=no_arr, truncate_length=truncate_length) + '\n---\n')
            stream.flush()
            seen[0] += 1

        node.create_subscription(message_class(msgtype), topic, callback, _qos(topic))
        while not count or seen[0] < count:
            _spin_once(node)
        return 0

    return _run_tool('cardiac_topic_echo', body)


def topic_hz(topic: str, window: int = 1000, duration: float = 0.0, wait: float = 5.0) -> int:
    def body(node) -> int:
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
        while True:
            _spin_once(node)
            now = time.monotonic()
            if now - last_print >= 1.0 and len(arrivals) > 1:
                span = arrivals[-1] - arrivals[0]
                print(
                    f'{topic}: {(len(arrivals) - 1) / span:.1f} Hz over {len(arrivals)} messages', flush=True
                )
                last_print = now
            if duration and now - start >= duration:
                return 0

    return _run_tool('cardiac_topic_hz', body)
