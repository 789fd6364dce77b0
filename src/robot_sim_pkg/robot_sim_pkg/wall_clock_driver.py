"""robot_sim's wall-clock machine: start-up gate, the plant's time locked to the wall clock, watchdog.

Start-up is gated as in lockstep (docs/architecture.md "Start-up"): nothing is integrated or
published until ``startup_missing()`` is empty (the ``min_*_subscribers`` matched subscriptions
and ``min_command_publishers`` matched publishers), so no subscriber -- the recorder included --
misses the first states; a graph still not ready after ``startup_timeout`` wall seconds is logged
with what is missing and the run ends with ``EXIT_STALLED``.  The plant's clock starts at the tick
the gate opens.

After start-up a timer at the control rate calls ``on_tick``; each tick integrates every step whose start time
the wall clock has passed (normally one; several after the process was starved, at most
``MAX_CATCH_UP_STEPS``, counted as ``wall_catch_up_steps``; wall time beyond that is dropped and
counted as ``wall_steps_skipped``), each with the command held at that moment, and publishes each
step's state stamped with the plant's own time on the wall clock.  So stamps and physics agree
even when ticks come late, as for a real robot, which keeps moving while its computer stalls.

A command older than ``command_timeout`` (or none yet) is replaced by the watchdog hold (gravity
compensation plus joint damping, ``watchdog_hold_torque``). A command's age is the longer of the time
since it arrived and, when it is stamped (``step@<stamp>``, the joint state it answers), the time
since that state: a controller that stalled 340 ms in the middle of a step and then answered the
state it had started on must not steer the robot, which has moved on, with it (on this 2-core
machine that command kicked the tip 5 mm). The check is on the plant's own clock (the stamp is one
robot_sim published), so no clock has to agree with another. The hold is logged when it engages and when
commands resume, counted (``watchdog_trips``, ``watchdog_steps``).  With the safety supervisor
(``DriverContext.supervise``) the supervisor judges the latest command and its age instead (a
stale one is its ``stale_command`` safe state); before the first command it passes the hold.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tracking_common_pkg import topics
from tracking_common_pkg.core.timing import NS_PER_S

from .core.phantom_model import PhantomParams
from .core.phantom_plant import watchdog_hold_torque
from .plant_driver import EXIT_STALLED, DriverContext, PlantDriver

#: Most steps one tick integrates to catch up with the wall clock (0.1 s at 1 kHz).
MAX_CATCH_UP_STEPS = 100


class WallClockDriver(PlantDriver):
    """Steps the plant on the wall clock (see the module docstring).

    Args:
        context: plant, step budget, node, counters, logger, clock.
        phantom: the robot whose gravity the watchdog compensates.
        command_timeout: a command older than this trips the watchdog [s].
        watchdog_damping: joint damping of the hold [N m s/rad].
        wall_time_ns: the node clock's time now [ns] (the stamps' origin is taken from it).
        startup_missing: what start-up still waits for (``LockstepGraph.startup_missing``; empty
            when the graph is ready).
        startup_timeout: wall seconds to wait for the graph at start-up [s]; 0 = forever.
    """

    def __init__(
        self,
        context: DriverContext,
        phantom: PhantomParams,
        *,
        command_timeout: float,
        watchdog_damping: float,
        wall_time_ns: Callable[[], int],
        startup_missing: Callable[[], list[str]],
        startup_timeout: float,
    ) -> None:
        super().__init__(context)
        self.phantom = phantom
        self.command_timeout = command_timeout
        self.watchdog_damping = watchdog_damping
        self.wall_time_ns = wall_time_ns
        self.startup_missing = startup_missing
        self.startup_timeout = startup_timeout
        self._latest_command: np.ndarray | None = None
        self._latest_command_time = 0.0
        self._latest_stamp_ns: int | None = None
        self._latest_failed = False
        self._holding = False
        self._origin: float | None = None
        self._origin_ns = 0

    def on_command(self, tau: np.ndarray, stamp_ns: int | None, failed: bool = False) -> None:
        self._latest_command = tau
        self._latest_command_time = self.clock()
        self._latest_stamp_ns = stamp_ns
        self._latest_failed = failed

    def _command_age(self, now: float) -> float:
        """The latest command's age [s]: since it arrived, or since the state it answers (its
        stamp, on this plant's clock) if that is longer (see the module docstring)."""
        age = now - self._latest_command_time
        if self._latest_stamp_ns is not None:
            age = max(age, (self._origin_ns + self.plant.time_ns - self._latest_stamp_ns) * 1e-9)
        return age

    def on_tick(self) -> None:
        """Integrate and publish the steps the wall clock has passed (see the module docstring)."""
        if self.finished:
            return
        now = self.clock()
        if not self.running and not self._check_startup(now):
            return
        rate = self.plant.params.control_rate
        counters = self.stats.counters
        if self._origin is None:
            self._origin = now
            self._origin_ns = self.wall_time_ns() - self.plant.time_ns
        behind = int((now - self._origin) * rate) + 1 - self.plant.step_index
        if behind > MAX_CATCH_UP_STEPS:
            # Starved for longer than we replay: drop the excess wall time, say so by the counter.
            skipped = behind - MAX_CATCH_UP_STEPS
            counters['wall_steps_skipped'] += skipped
            self._origin += skipped / rate
            self._origin_ns += round(skipped * NS_PER_S / rate)
            behind = MAX_CATCH_UP_STEPS
        if behind > 1:
            counters['wall_catch_up_steps'] += behind - 1
        for _ in range(behind):
            tau = self._torque(now)
            if self.supervise is not None:
                tau = self._supervised(now, tau)
            if not self.integrate(tau):
                return
            self.io.publish_state(self._origin_ns + self.plant.time_ns, False)
            if self.all_steps_done():
                self.finish()
                return

    def _supervised(self, now: float, hold: np.ndarray) -> np.ndarray:
        """The supervisor's torque: it judges the latest command and its age (before the first
        command it is given the watchdog hold, which passes)."""
        assert self.supervise is not None
        t_ns = self._origin_ns + self.plant.time_ns
        if self._latest_command is None:
            return self.supervise(t_ns, hold, 0.0, False)
        return self.supervise(t_ns, self._latest_command, self._command_age(now), self._latest_failed)

    def _check_startup(self, now: float) -> bool:
        """Open the start-up gate when nothing is missing (True), or stall out after the timeout."""
        missing = self.startup_missing()
        if not missing:
            self.running = True
            self.wall_start = now
            self.logger.info('graph ready: stepping on the wall clock')
            return True
        if self.startup_timeout > 0.0 and now - self.wall_start > self.startup_timeout:
            self.logger.fatal(
                f'stalled at start-up after {self.startup_timeout:g} s: waiting for {"; ".join(missing)}'
            )
            self.finish(EXIT_STALLED)
        return False

    def _torque(self, now: float) -> np.ndarray:
        """The latest command, or the watchdog's hold when it is missing or stale."""
        tau = self._latest_command
        counters = self.stats.counters
        if tau is not None and self._command_age(now) <= self.command_timeout:
            if self._holding:
                self._holding = False
                self.logger.info(
                    f'watchdog: commands on {topics.EFFORT_COMMANDS} resumed after '
                    f'{counters["watchdog_steps"]} held step(s) in total'
                )
            return tau
        if not self._holding:
            self._holding = True
            if tau is None:
                self.logger.warning(
                    f'watchdog: no command on {topics.EFFORT_COMMANDS} yet: holding with gravity compensation'
                )
            else:
                counters['watchdog_trips'] += 1
                self.logger.warning(
                    f'watchdog: last command on {topics.EFFORT_COMMANDS} is {self._command_age(now):.3f} s '
                    f'old (command_timeout {self.command_timeout:g} s): holding with gravity compensation '
                    f'(watchdog_trips = {counters["watchdog_trips"]})'
                )
        counters['watchdog_steps'] += 1
        theta, dtheta = self.plant.state
        return watchdog_hold_torque(theta, dtheta, self.phantom, self.watchdog_damping)


__all__ = ['MAX_CATCH_UP_STEPS', 'WallClockDriver']
