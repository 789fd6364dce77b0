"""robot_sim's wall-clock machine: the plant's time locked to the wall clock, with a watchdog.

A timer at the control rate calls ``on_tick``; each tick integrates every step whose start time
the wall clock has passed (normally one; several after the process was starved, at most
``MAX_CATCH_UP_STEPS``, counted as ``wall_catch_up_steps``; wall time beyond that is dropped and
counted as ``wall_steps_skipped``), each with the command held at that moment, and publishes each
step's state stamped with the plant's own time on the wall clock.  So stamps and physics agree
even when ticks come late, as for a real robot, which keeps moving while its computer stalls.

A command older than ``command_timeout`` (or none yet) is replaced by the watchdog hold (gravity
compensation plus joint damping, ``watchdog_hold_torque``): logged when it engages and when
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
from .plant_driver import DriverContext, PlantDriver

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
    """

    def __init__(
        self,
        context: DriverContext,
        phantom: PhantomParams,
        *,
        command_timeout: float,
        watchdog_damping: float,
        wall_time_ns: Callable[[], int],
    ) -> None:
        super().__init__(context)
        self.phantom = phantom
        self.command_timeout = command_timeout
        self.watchdog_damping = watchdog_damping
        self.wall_time_ns = wall_time_ns
        self.running = True
        self._latest_command: np.ndarray | None = None
        self._latest_command_time = 0.0
        self._latest_failed = False
        self._holding = False
        self._origin: float | None = None
        self._origin_ns = 0

    def on_command(self, tau: np.ndarray, stamp_ns: int | None, failed: bool = False) -> None:
        self._latest_command = tau
        self._latest_command_time = self.clock()
        self._latest_failed = failed

    def on_tick(self) -> None:
        """Integrate and publish the steps the wall clock has passed (see the module docstring)."""
        if self.finished:
            return
        now = self.clock()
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
        age = now - self._latest_command_time
        return self.supervise(t_ns, self._latest_command, age, self._latest_failed)

    def _torque(self, now: float) -> np.ndarray:
        """The latest command, or the watchdog's hold when it is missing or stale."""
        tau = self._latest_command
        counters = self.stats.counters
        if tau is not None and now - self._latest_command_time <= self.command_timeout:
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
                    f'watchdog: last command on {topics.EFFORT_COMMANDS} is {now - self._latest_command_time:.3f} s '
                    f'old (command_timeout {self.command_timeout:g} s): holding with gravity compensation '
                    f'(watchdog_trips = {counters["watchdog_trips"]})'
                )
        counters['watchdog_steps'] += 1
        theta, dtheta = self.plant.state
        return watchdog_hold_torque(theta, dtheta, self.phantom, self.watchdog_damping)


__all__ = ['MAX_CATCH_UP_STEPS', 'WallClockDriver']
