"""The Jazzy ``main()`` pattern in one place, with the EventsExecutor (fast lockstep round trips)."""

from __future__ import annotations

from collections.abc import Callable
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def make_executor():
    """rclpy's EventsExecutor (about 3x faster ping-pong here), else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    except Exception:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


def run_node(make_node: Callable[[], Node], args=None) -> int:
    """Init, build the node, spin until shutdown; an invalid configuration exits with code 2.

    A node that finishes by itself calls ``rclpy.shutdown()`` (or raises ``SystemExit``) and may
    set ``node.exit_code``.
    """
    rclpy.init(args=args)
    try:
        node = make_node()
    except ValueError as exc:
        print(f'[{getattr(make_node, "__name__", "node")}] invalid configuration: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = make_executor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0) or 0)
