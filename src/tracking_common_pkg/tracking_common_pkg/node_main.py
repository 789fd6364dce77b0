"""The Jazzy ``main()`` pattern in one place, with the EventsExecutor (fast lockstep round trips)."""

from __future__ import annotations

from collections.abc import Callable
import faulthandler
import gc
import os
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

# The shutdown budgets live in ros_env (rclpy-free), beside the runner's stop that outlasts them.
from .ros_env import SHUTDOWN_ACK_TIMEOUT_S, TEARDOWN_TIMEOUT_S, use_dds_profiles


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


class StopRequest:
    """SIGINT/SIGTERM handler: records the request; the spin loop ends, the node shuts down.

    ``run_node`` handles the signals itself (rclpy's handler would shut the context down at once,
    and a publisher of a shut-down context can no longer wait for its subscribers'
    acknowledgement: a reliable sample still in flight to a lagging reader -- the niced recorder
    -- was lost with the writer, seen as 'published 515 recorded 513').
    """

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum, frame) -> None:
        self.requested = True

    def ok(self) -> bool:
        return not self.requested and rclpy.ok()


def spin_until_shutdown(executor, stop: StopRequest | None = None) -> None:
    """Spin until the context shuts down (or ``stop`` is requested).

    The EventsExecutor's ``spin()`` never returns to the interpreter, so SIGINT/SIGTERM would not
    be acted on (seen here: the process ignored both); spinning in ``spin_once`` slices lets
    the signal handler run. (``spin_until_future_complete`` slices, many callbacks per return to
    Python, left the estimator deaf after truncated CDR: test_malformed_inputs.py.)
    """
    while rclpy.ok() and (stop is None or not stop.requested):
        executor.spin_once(timeout_sec=0.1)


class SubscriberQuota:
    """``count`` subscriptions a latched (transient local) publisher must have had before its node
    may stop (``wait_for_acknowledgements``): its history reaches a subscriber matched late only
    while the writer lives, and a writer with nothing matched counts as acknowledged at once.
    (Seen: a 1.5 s run's recorder matched the estimator's /heart/frequencies writer only after the
    estimator had stopped; the one estimate was lost, exit 4.)

    Counted over time: the publisher's matched events (``event_callbacks``, given to
    ``create_publisher``; ``total_count``, every match since it was created) while the node
    spins, plus the matches since the last event that the subscription count shows once it is
    stopped. So a subscriber stopped before this node (the controller, or every node at once
    under ``ros2 launch``) still counts, and so does one matched only after another one left.
    ``attach(publisher)`` after ``create_publisher``.
    """

    def __init__(self, count: int) -> None:
        self.count = int(count)
        self.publisher = None
        self._total = 0  # matches counted by the events so far
        self._current = 0  # subscriptions matched at the last event

    def event_callbacks(self) -> PublisherEventCallbacks:
        return PublisherEventCallbacks(matched=self._on_matched)

    def attach(self, publisher) -> SubscriberQuota:
        self.publisher = publisher
        return self

    def _on_matched(self, info) -> None:
        self._total, self._current = int(info.total_count), int(info.current_count)

    @property
    def matched(self) -> int:
        """Subscriptions matched so far, every one counted once (a lower bound while stopped)."""
        now = self.publisher.get_subscription_count() if self.publisher is not None else 0
        return self._total + max(now - self._current, 0)

    def met(self) -> bool:
        return self.matched >= self.count


def wait_for_acknowledgements(node: Node, timeout_s: float = SHUTDOWN_ACK_TIMEOUT_S) -> list[str]:
    """Wait (``timeout_s`` for all together) until every ``SubscriberQuota`` the node lists in
    ``shutdown_subscribers`` is met and every reliable publisher's samples are acknowledged by its
    subscribers; returns the topics not acknowledged in time (a subscriber that died or hangs), a
    quota not met as ``<topic> (matched k of n)``."""
    deadline = time.monotonic() + timeout_s
    late = []
    for quota in getattr(node, 'shutdown_subscribers', ()):
        try:
            while not quota.met() and time.monotonic() < deadline:
                time.sleep(0.01)
            if not quota.met():
                late.append(f'{quota.publisher.topic_name} (matched {quota.matched} of {quota.count})')
        except Exception:  # a publisher already destroyed, or its context gone
            continue
    for pub in list(node.publishers):
        if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            continue
        left = max(deadline - time.monotonic(), 0.0)
        try:
            acked = pub.wait_for_all_acked(Duration(seconds=left))
        except Exception:  # a publisher already destroyed, or its context gone
            continue
        if not acked:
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


def freeze_setup_objects() -> int:
    """Move every object built so far (the modules of rclpy, numpy and scipy, the node, its bag)
    to the collector's permanent generation; returns how many. They live as long as the process,
    and a full collection scanned them all: 17-23 ms here over the ~49 000 objects the imports
    alone make, a stall a wall-clock robot spends on the last torque (a controller's steps take
    0.1-4 ms). After the freeze a full collection scans only what the run allocates."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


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
    * SIGINT/SIGTERM stop the spinning (``StopRequest``); every reliable publisher then waits (at
      most ``SHUTDOWN_ACK_TIMEOUT_S`` in all) for the subscriptions its ``shutdown_subscribers``
      (``SubscriberQuota``) name and its subscribers' acknowledgement, and the node's
      ``destroy_node`` (which writes its ``stats_file``) runs, after the executor's shutdown and
      within ``TEARDOWN_TIMEOUT_S`` (``teardown``).
    * Fast DDS uses the graph's profiles (``ros_env.use_dds_profiles``: lost samples resent within
      0.1 s) unless the environment names a profiles file of the user's.
    * Before spinning, what the set-up built is frozen out of the garbage collector's scans
      (``freeze_setup_objects``).
    """
    use_dds_profiles(os.environ)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, stop)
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
    freeze_setup_objects()
    node.get_logger().info(f'executor: {type(executor).__name__}')
    finished = getattr(node, 'finished', None)
    try:
        if finished is None:
            spin_until_shutdown(executor, stop)
        else:
            # Bounded waits only (see spin_until_shutdown).
            while stop.ok() and not finished.done():
                executor.spin_until_future_complete(finished, timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if rclpy.ok():  # what we published reaches every live subscriber before the writers go
            late = wait_for_acknowledgements(node)
            if late:
                node.get_logger().warning(
                    f'at shutdown, not acknowledged within {SHUTDOWN_ACK_TIMEOUT_S:g} s on {", ".join(late)} '
                    '(a subscriber that died, hangs or never matched?)'
                )
        teardown(executor, node)
    return int(getattr(node, 'exit_code', 0) or 0)


def teardown(executor, node: Node, timeout_s: float = TEARDOWN_TIMEOUT_S) -> None:
    """The executor shut down first (it unregisters its middleware callbacks from the node's
    entities while they still exist), then the node (``destroy_node``: its stats file, then its
    entities), then the context; bounded by ``timeout_s`` (``TEARDOWN_TIMEOUT_S``): past it every
    thread's traceback goes to stderr and the process exits with code 1."""
    faulthandler.dump_traceback_later(timeout_s, exit=True)
    try:
        try:
            executor.shutdown(timeout_s)
        except Exception as exc:  # a context already gone: the node must still be destroyed
            print(f'[{node.get_name()}] executor shutdown: {exc!r}', file=sys.stderr, flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        faulthandler.cancel_dump_traceback_later()
