"""Executor choice shared by the package's nodes.

rclpy's EventsExecutor makes lockstep round trips about 3x faster than the default executor, but
its ``spin()`` never returns to the interpreter, so SIGINT/SIGTERM are not acted on (seen here:
the process ignores both). ``spin_until_shutdown`` therefore spins it in ``spin_once`` slices,
which lets rclpy's signal handling shut the context down and raise ExternalShutdownException.
"""

import rclpy


def make_executor():
    """rclpy's EventsExecutor if available, else a SingleThreadedExecutor."""
    try:
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    except Exception:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()


def spin_until_shutdown(executor) -> None:
    """Spin until the context shuts down (signals work with either executor)."""
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
