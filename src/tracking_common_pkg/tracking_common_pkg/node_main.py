"""The Jazzy ``main()`` pattern in one place, with the EventsExecutor (fast lockstep round trips)."""

from __future__ import annotations

from collections.abc import Callable
import os
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def make_executor():
    """rclpy's EventsExecutor (126 us vs 415 us ping-pong round trip here), else a SingleThreadedExecutor.

    The EventsExecutor only serves entities that exist when the node is added: create every
    subscription, publisher and timer in the node's constructor (a subscription created after
    ``add_node`` never receives anything). ``HEART_TRACKING_EXECUTOR=single`` in the environment
    forces the SingleThreadedExecutor, for comparison or debugging.
    """
    if os.environ.get('HEART_TRACKING_EXECUTOR', 'events') == 'single':
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    try:
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    except Exception:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


def spin_until_shutdown(executor) -> None:
    """Spin until the context shuts down.

    The EventsExecutor's ``spin()`` never returns to the interpreter, so SIGINT/SIGTERM would not
    be acted on (seen here: the process ignored both); spinning in ``spin_once`` slices lets
    rclpy's signal handler shut the context down.
    """
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)


def node_name_of(make_node: Callable[[], Node]) -> str:
    """The ROS node name ``make_node`` builds, for messages printed before the node exists.

    Looked up as: ``make_node.NODE_NAME``, ``make_node.spec.node_name`` (controllers), the defining
    module's ``NODE_NAME``, else the executable's name (executable and node names agree).
    """
    module = sys.modules.get(getattr(make_node, '__module__', '') or '')
    spec = getattr(make_node, 'spec', None)
    for name in (
        getattr(make_node, 'NODE_NAME', None),
        getattr(spec, 'node_name', None),
        getattr(module, 'NODE_NAME', None),
    ):
        if isinstance(name, str) and name:
            return name
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else 'node'


def run_node(
    make_node: Callable[[], Node],
    args=None,
    *,
    config_errors: tuple[type[BaseException], ...] = (ValueError,),
) -> int:
    """Init, build the node, spin until shutdown (or until the node says it is done); return the exit code.

    * A configuration error (``config_errors`` raised by the constructor: invalid parameters, a
      bad bag or scenario) is printed as ``[<node name>] invalid configuration: <why>`` and exits
      with code 2; nothing is spun. Exit code 2 means exactly this (the runner reports it as a
      bad input, not as a node failure).
    * A node that finishes by itself (robot_sim after its last step) has a ``finished`` rclpy
      ``Future``; spinning stops when it is done, and ``node.exit_code`` is returned.
    * SIGINT/SIGTERM shut the context down: the node's ``destroy_node`` (which writes its
      ``stats_file``) still runs.
    """
    rclpy.init(args=args)
    name = node_name_of(make_node)
    try:
        node = make_node()
    except config_errors as exc:
        print(f'[{name}] invalid configuration: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:  # SIGINT while the node was being built: stopped, as when spinning
        rclpy.try_shutdown()
        return 0
    executor = make_executor()
    executor.add_node(node)
    node.get_logger().info(f'executor: {type(executor).__name__}')
    finished = getattr(node, 'finished', None)
    try:
        if finished is None:
            spin_until_shutdown(executor)
        else:
            # Bounded waits only (see spin_until_shutdown).
            while rclpy.ok(context=node.context) and not finished.done():
                executor.spin_until_future_complete(finished, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0) or 0)
