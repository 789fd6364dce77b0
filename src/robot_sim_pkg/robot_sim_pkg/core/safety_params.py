"""Parameters of the safety supervisor (``safety_supervisor``): robot_sim's ``safety.*``.

Limits with their units, the safe-state law, resumption; defaults a surgeon would accept and
their measured reasons are in docs/architecture.md, "Safety supervisor".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter

from .safety_envelope import HEART_MAX_SPEED

#: During acquisition the tip may also be this much farther than it started [m].
ACQUISITION_SLACK = 0.001


def _vector3(name: str, value) -> tuple[float, float, float]:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f'SafetySupervisorParams.{name} must be three finite numbers, got {value!r}')
    return tuple(array.tolist())


@dataclass(frozen=True)
class SafetySupervisorParams:
    """Limits, safe-state law and resumption of the supervisor (robot_sim parameters ``safety.*``)."""

    enabled: bool = parameter(
        True,
        'Supervise every command before the plant; false only for robot_sim tests without a heart source.',
    )
    envelope: float = parameter(
        0.003,
        'Tracking envelope: largest allowed distance of the tip from the latest measured POI (at '
        'least heart_max_speed times the interval before that sample: 6 mm at 25 Hz, safety_envelope)',
        units='m',
        low=1e-4,
        high=0.1,
    )
    acquisition_time: float = parameter(
        1.0,
        'Start-up: for this long from the first step with a POI the envelope is acquisition_envelope '
        '(or the initial distance plus 1 mm, if larger) while the controller converges',
        units='s',
        low=0.0,
        high=60.0,
    )
    acquisition_envelope: float = parameter(
        0.006, 'Tracking envelope during acquisition', units='m', low=1e-4, high=0.2
    )
    workspace_min: tuple[float, float, float] = parameter(
        (-0.03, -0.03, -0.03),
        'Workspace box, lower corner, in the base frame (the default POI rest position is its origin)',
        units='m',
        low=-1.0,
        high=1.0,
    )
    workspace_max: tuple[float, float, float] = parameter(
        (0.03, 0.03, 0.03), 'Workspace box, upper corner, in the base frame', units='m', low=-1.0, high=1.0
    )
    max_tip_speed: float = parameter(1.0, 'Largest tip speed', units='m/s', low=1e-3, high=100.0)
    max_tip_acceleration: float = parameter(
        300.0, 'Largest tip acceleration under the commanded torque', units='m/s^2', low=0.1, high=1e5
    )
    max_joint_velocity: tuple[float, float, float] = parameter(
        (5.0, 5.0, 5.0), 'Largest joint velocity per joint', units='rad/s', low=1e-3, high=1000.0
    )
    heart_timeout: float = parameter(
        0.2,
        'Heart data stopped: no valid /heart/poi sample for this long (once the first one came)',
        units='s',
        low=1e-3,
        high=100.0,
    )
    heart_max_speed: float = parameter(
        HEART_MAX_SPEED,
        'Largest heart (POI) speed: the envelope is at least this times the interval between the two '
        'latest valid samples and grows by this times the age of the latest one (each up to '
        'heart_timeout), and a sample farther from the last valid one than this times '
        'their stamp difference plus outlier_gate is an outlier (safety_envelope: 0.15 m/s = the '
        "bundled bags' largest true speed 0.1225 m/s + 20 %)",
        units='m/s',
        low=0.0,
        high=10.0,
    )
    outlier_gate: float = parameter(
        0.002,
        'Measurement noise allowed on top of heart_max_speed between two valid samples',
        units='m',
        low=0.0,
        high=0.1,
    )
    heart_clock_tolerance: float = parameter(
        0.02,
        'Wall clock: a /heart/poi sample stamped more than this after its arrival (the sensor clock '
        "ahead of the robot's) is not valid",
        units='s',
        low=0.0,
        high=10.0,
    )
    command_timeout: float = parameter(
        0.05, 'Wall clock: a command older than this is stale', units='s', low=1e-4, high=100.0
    )
    resumption: str = parameter(
        'latched',
        'After healthy_time of passing commands: latched = hold until /safety/reset, automatic = resume',
        choices=('latched', 'automatic'),
    )
    max_resumptions: int = parameter(
        3,
        'resumption automatic: at most this many automatic resumptions; the next safe state latches '
        '(a controller that keeps pushing out is not re-engaged forever; a reset starts the count again)',
        low=0,
        high=1_000_000,
    )
    healthy_time: float = parameter(
        0.5,
        'Passing commands needed before resuming (or before a reset is accepted)',
        units='s',
        low=0.0,
        high=600.0,
    )
    safe_natural_frequency: float = parameter(
        100.0, 'Safe law: natural frequency of the Cartesian spring', units='rad/s', low=1.0, high=1000.0
    )
    safe_damping_ratio: float = parameter(1.0, 'Safe law: damping ratio', low=0.1, high=10.0)
    safe_max_acceleration: float = parameter(
        100.0, 'Safe law: largest commanded tip acceleration', units='m/s^2', low=0.1, high=1e4
    )
    braking_deceleration: float = parameter(
        50.0,
        'Envelope check: tip deceleration the safe law is assumed to achieve when braking',
        units='m/s^2',
        low=0.1,
        high=1e4,
    )
    max_torque_rate: float = parameter(
        500.0,
        'Safe state and the return from it: largest torque change per joint (x dt per step)',
        units='N m/s',
        low=1.0,
        high=1e6,
    )
    diagnostics_period: float = parameter(
        0.1,
        'robot_sim: /diagnostics period in step time (and on every state change)',
        units='s',
        low=1e-3,
        high=60.0,
    )

    def __post_init__(self) -> None:
        for name in ('workspace_min', 'workspace_max', 'max_joint_velocity'):
            object.__setattr__(self, name, _vector3(name, getattr(self, name)))
        check_parameters(self)
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max)):
            raise ValueError(
                f'SafetySupervisorParams.workspace_min {self.workspace_min} must be below '
                f'workspace_max {self.workspace_max} on every axis'
            )


__all__ = ['ACQUISITION_SLACK', 'SafetySupervisorParams']
