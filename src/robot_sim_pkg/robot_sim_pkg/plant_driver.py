"""What robot_sim's two drivers share: the node interface they talk through, stepping, exit codes.

A driver decides *when* the plant steps and with which torque (``LockstepDriver``: when the
command stamped t_k arrives; ``WallClockDriver``: when the wall clock passes t_k, with the latest
command or the watchdog's hold).  It owns no ROS entity: it reaches the node through
``DriverIO`` (``RobotSim`` implements it, the driver tests fake it), counts into the node's
``NodeStats`` and reads time from an injected clock, so it runs without DDS.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import time
from typing import Protocol

import numpy as np

from tracking_common_pkg.stats import NodeStats

from .core.phantom_plant import PhantomPlant

EXIT_STALLED = 3
EXIT_INTEGRATION_FAILED = 4


class Logger(Protocol):
    """The part of rclpy's node logger a driver uses."""

    def info(self, message: str) -> object: ...
    def warning(self, message: str) -> object: ...
    def error(self, message: str) -> object: ...
    def fatal(self, message: str) -> object: ...


class DriverIO(Protocol):
    """What a driver asks of the node."""

    def publish_state(self, stamp_ns: int, with_clock: bool) -> None:
        """Publish the plant's current state stamped ``stamp_ns`` (and /clock when asked)."""

    def reject(self, counter: str, why: str) -> None:
        """Count a rejected command under ``counter`` and log it (throttled)."""

    def simulation_finished(self, exit_code: int) -> None:
        """The simulation ended (``exit_code`` 0: all steps done)."""


@dataclass(frozen=True)
class DriverContext:
    """What every driver is given.

    Attributes:
        plant: the plant to step.
        total_steps: K, the steps to integrate before finishing (0: run until stopped).
        io: the node (``DriverIO``).
        stats: the node's counters (``stats.counters``, ``stats.received``).
        logger: the node's logger.
        clock: monotonic wall time [s] (``time.monotonic``; a fake one in tests).
        supervise: the safety supervisor on the command path (``RobotSim.supervise``):
            ``supervise(t_ns, tau or None, command_age_s, controller_failed) -> tau`` for the plant;
            None: commands go to the plant unsupervised.
        heart_ready: lockstep: every /heart/poi sample with stamp <= t_ns has arrived (the
            supervisor's inputs for step t_ns are complete); None: never wait.
    """

    plant: PhantomPlant
    total_steps: int
    io: DriverIO
    stats: NodeStats
    logger: Logger
    clock: Callable[[], float] = time.monotonic
    supervise: Callable[[int, np.ndarray | None, float, bool], np.ndarray] | None = None
    heart_ready: Callable[[int], bool] | None = None


class PlantDriver:
    """Common state of the drivers: the plant, the step budget, running / finished flags."""

    def __init__(self, context: DriverContext) -> None:
        self.plant = context.plant
        self.total_steps = context.total_steps
        self.io = context.io
        self.stats = context.stats
        self.logger = context.logger
        self.clock = context.clock
        self.supervise = context.supervise
        self.heart_ready = context.heart_ready
        #: Wall time the stepping started [s] (for the real-time factor of the summary).
        self.wall_start = self.clock()
        self.running = False
        self.finished = False

    @property
    def accepting(self) -> bool:
        """Commands are taken (stepping has started and not ended)."""
        return self.running and not self.finished

    def on_command(self, tau: np.ndarray, stamp_ns: int | None, failed: bool = False) -> None:
        """A command of three torques [N m] (finite unless a supervisor handles it), stamped
        ``stamp_ns`` (None: unstamped); ``failed``: the controller's failure fallback."""
        raise NotImplementedError

    def on_heart_data(self) -> None:
        """New /heart/poi data or end of data arrived (lockstep: a held step may go on)."""

    def integrate(self, tau) -> bool:
        """One plant step; on an integration failure log it and finish with exit code 4."""
        try:
            self.plant.step(tau)
        except FloatingPointError as exc:
            self.logger.fatal(f'{exc}; stopping')
            self.finish(EXIT_INTEGRATION_FAILED)
            return False
        return True

    def all_steps_done(self) -> bool:
        return bool(self.total_steps) and self.plant.step_index >= self.total_steps

    def finish(self, exit_code: int = 0) -> None:
        if self.finished:
            return
        self.finished = True
        self.io.simulation_finished(exit_code)


__all__ = ['EXIT_INTEGRATION_FAILED', 'EXIT_STALLED', 'DriverContext', 'DriverIO', 'Logger', 'PlantDriver']
