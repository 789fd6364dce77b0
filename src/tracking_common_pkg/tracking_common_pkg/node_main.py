"""The Jazzy ``main()`` pattern in one place, with the EventsExecutor (fast lockstep round trips)."""

from __future__ import annotations

from collections.abc import Callable
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

#: At shutdown, wait at most this long [s] for every subscriber to acknowledge what was published.
DRAIN_TIMEOUT_S = 3.0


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


def spin_until_shutdown(executor, stop: threading.Event | None = None) -> None:
    """Spin until the context shuts down (or ``stop`` is set: SIGINT/SIGTERM in ``run_node``).

    The EventsExecutor's ``spin()`` never returns to the interpreter, so SIGINT/SIGTERM would not
    be acted on (seen here: the process ignored both); spinning in ``spin_once`` slices lets
    the signal be acted on.
    """
    while rclpy.ok() and not (stop is not None and stop.is_set()):
        executor.spin_once(timeout_sec=0.1)


def drain_publishers(node: Node, timeout_s: float = DRAIN_TIMEOUT_S) -> list[str]:
    """Wait (at most ``timeout_s`` in all) until every reliable subscriber acknowledged everything
    ``node`` published; returns the topics still unacknowledged. Without it a node stopped
    mid-stream loses the messages still in flight (rcl has no drain: seen as a recorder 2 short
    of heart_source's count under load)."""
    deadline = time.monotonic() + timeout_s
    late = []
    for pub in list(node.publishers):
        left = max(deadline - time.monotonic(), 0.0)
        try:
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                late.append(pub.topic_name)
        except Exception:  # an invalid publisher: nothing more can be delivered
            late.append(pub.topic_name)
    return late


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
    * SIGINT/SIGTERM stop spinning; then every publisher is drained (``drain_publishers``: what
      was published before the signal reaches the subscribers that are still there), the node's
      ``destroy_node`` (which writes its ``stats_file``) runs, and the context shuts down.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.set())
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
            spin_until_shutdown(executor, stop)
        else:
            # Bounded waits only (see spin_until_shutdown).
            while rclpy.ok(context=node.context) and not finished.done() and not stop.is_set():
                executor.spin_until_future_complete(finished, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        late = drain_publishers(node) if rclpy.ok() else []
        if late:
            node.get_logger().warning(f'shutdown: not acknowledged within {DRAIN_TIMEOUT_S:g} s on {late}')
        node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0) or 0)
