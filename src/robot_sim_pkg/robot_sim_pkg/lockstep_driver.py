"""robot_sim's lockstep machine: start-up gate, one step per command stamped t_k, stall detection.

docs/architecture.md "Time".  After start-up (``LockstepGraph.startup_missing`` is empty) the
driver publishes the state at t_0 with /clock and then, for k = 0 .. K-1, integrates [t_k, t_{k+1}]
only once the command stamped t_k has arrived (and, with the safety supervisor, every /heart/poi
sample with stamp <= t_k: a sample after t_k or the end of data; then the supervised torque is
integrated), and publishes the state at t_{k+1} (not after the
last step: the run is over).  Commands stamped for another step are rejected (``rejected_past``,
``rejected_future``) and never integrated; unstamped ones answer the pending step and are
counted (``unstamped_commands``).  No valid command within ``stall_timeout`` wall seconds, or a
graph still not ready after ``startup_timeout``: the stall is logged with who publishes and who
subscribes, and the run ends with ``EXIT_STALLED``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from tracking_common_pkg import topics

from .plant_driver import EXIT_STALLED, DriverContext, PlantDriver

#: Wall period of ``on_housekeeping`` in the node [s].
HOUSEKEEPING_PERIOD = 0.02


class LockstepGraph(Protocol):
    """What the lockstep driver asks of the ROS graph (the node implements it)."""

    def startup_missing(self) -> list[str]:
        """What start-up still waits for ('2 matched subscription(s) on /joint_states (have 1)')."""

    def endpoints(self, topic: str, publishers: bool) -> str:
        """The nodes publishing (or subscribing to) ``topic``: '[/a, /b]' or 'none'."""


class LockstepDriver(PlantDriver):
    """Steps the plant when the command for the pending step arrives (see the module docstring).

    Args:
        context: plant, step budget, node, counters, logger, clock.
        graph: start-up state and endpoint names (``LockstepGraph``).
        stall_timeout: wall seconds without a valid command before stalling out [s].
        startup_timeout: wall seconds to wait for the graph at start-up [s]; 0 = forever.
    """

    def __init__(
        self, context: DriverContext, graph: LockstepGraph, *, stall_timeout: float, startup_timeout: float
    ) -> None:
        super().__init__(context)
        self.graph = graph
        self.stall_timeout = stall_timeout
        self.startup_timeout = startup_timeout
        self.last_progress = self.wall_start
        #: The command for t_k while the heart data of step k is incomplete: (tau, failed).
        self._held: tuple[np.ndarray, bool] | None = None

    def on_command(self, tau: np.ndarray, stamp_ns: int | None, failed: bool = False) -> None:
        pending_ns = self.plant.time_ns
        if self._held is not None:
            self.io.reject(
                'rejected_duplicate', f'a command for t_k = {pending_ns} ns is already waiting for heart data'
            )
            return
        if stamp_ns is None:
            self.stats.counters['unstamped_commands'] += 1
        elif stamp_ns < pending_ns:
            self.io.reject(
                'rejected_past', f'stamped {stamp_ns} ns, before the pending step t_k = {pending_ns} ns'
            )
            return
        elif stamp_ns > pending_ns:
            self.io.reject(
                'rejected_future', f'stamped {stamp_ns} ns, after the pending step t_k = {pending_ns} ns'
            )
            return
        self._held = (tau, failed)
        self._step()

    def on_heart_data(self) -> None:
        if self.running and not self.finished:
            self._step()

    def _step(self) -> None:
        """Integrate the held command once the supervisor's heart inputs for t_k are complete."""
        if self._held is None:
            return
        t_ns = self.plant.time_ns
        if self.heart_ready is not None and not self.heart_ready(t_ns):
            return
        tau, failed = self._held
        self._held = None
        if self.supervise is not None:
            tau = self.supervise(t_ns, tau, 0.0, failed)
        if not self.integrate(tau):
            return
        self.last_progress = self.clock()
        if self.all_steps_done():
            self.finish()
            return
        self.io.publish_state(self.plant.time_ns, True)

    def on_housekeeping(self) -> None:
        """Every ``HOUSEKEEPING_PERIOD``: open the start-up gate, or detect a stall."""
        if self.finished:
            return
        now = self.clock()
        if not self.running:
            self._check_startup(now)
            return
        if now - self.last_progress > self.stall_timeout:
            graph = self.graph
            counters = self.stats.counters
            rejected = sum(v for k, v in counters.items() if k.startswith('rejected_'))
            self.logger.fatal(
                f'stalled at step {self.plant.step_index} (t_k = {self.plant.time_ns} ns): no valid command '
                f'stamped t_k on {topics.EFFORT_COMMANDS} for {now - self.last_progress:.3g} s '
                f'(stall_timeout {self.stall_timeout:g} s); '
                f'publishers on {topics.EFFORT_COMMANDS}: {graph.endpoints(topics.EFFORT_COMMANDS, True)}; '
                f'subscribers on {topics.JOINT_STATES}: {graph.endpoints(topics.JOINT_STATES, False)}, '
                f'on {topics.CLOCK}: {graph.endpoints(topics.CLOCK, False)}; '
                f'commands received {self.stats.received[topics.EFFORT_COMMANDS]}, rejected {rejected}'
                + (
                    f'; the command for t_k is held: the safety supervisor waits for {topics.HEART_POI} '
                    f'samples after t_k or {topics.HEART_END_OF_DATA} '
                    f'(publishers: {graph.endpoints(topics.HEART_POI, True)})'
                    if self._held is not None
                    else ''
                )
            )
            self.finish(EXIT_STALLED)

    def _check_startup(self, now: float) -> None:
        missing = self.graph.startup_missing()
        if not missing:
            self.running = True
            self.wall_start = self.last_progress = now
            self.logger.info('graph ready: stepping')
            self.io.publish_state(self.plant.time_ns, True)
        elif self.startup_timeout > 0.0 and now - self.wall_start > self.startup_timeout:
            graph = self.graph
            self.logger.fatal(
                f'stalled at start-up after {self.startup_timeout:g} s: waiting for {"; ".join(missing)}; '
                f'publishers on {topics.EFFORT_COMMANDS}: {graph.endpoints(topics.EFFORT_COMMANDS, True)}; '
                f'subscribers on {topics.JOINT_STATES}: {graph.endpoints(topics.JOINT_STATES, False)}'
            )
            self.finish(EXIT_STALLED)


__all__ = ['HOUSEKEEPING_PERIOD', 'LockstepDriver', 'LockstepGraph']
