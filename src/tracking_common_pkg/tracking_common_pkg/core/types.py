"""Plain data types exchanged between the cores (no rclpy, no messages)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math

import numpy as np

#: One 3-vector (a point [m], a joint configuration [rad], ...) in Python floats: what the per-step
#: scalar code (``kinematics.joint_motion``, the regulator's control law) passes around.
FloatTriple = tuple[float, float, float]
#: A 3-vector as the scalar entry points accept it: a float triple, a list or a (3,) array (they
#: only unpack or index it, so one formula serves all three).
Vector3 = Sequence[float] | np.ndarray

ESTIMATE_STATUSES = ('ok', 'held', 'initial', 'unavailable')
#: Per-frequency statuses; 'absent' is w_r only: no breathing in the data, published as w_r = 0.0
#: (the overall status is then 'ok' when w_c is fitted).
FREQUENCY_STATUSES = ('fitted', 'held', 'initial', 'unavailable', 'absent')


@dataclass(frozen=True)
class FrequencyEstimate:
    """One once-per-cycle estimate of the heart's fundamental frequencies.

    Attributes:
        stamp_ns: end t_b of the data window the fit used [ns].
        w_r, w_c: respiratory and cardiac fundamental frequencies [rad/s] (NaN if unavailable;
            w_r = 0.0 with w_r_status 'absent': no breathing).
        residual: RMS fit residual over the window [m] (NaN if no fit).
        status: overall status, one of ``ESTIMATE_STATUSES``.
        w_r_status, w_c_status: per-frequency status, one of ``FREQUENCY_STATUSES``.
        extra: further named figures (window_s, iterations, fit_time_s, ...).
    """

    stamp_ns: int
    w_r: float
    w_c: float
    residual: float
    status: str
    w_r_status: str
    w_c_status: str
    extra: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.status not in ESTIMATE_STATUSES:
            raise ValueError(
                f'FrequencyEstimate.status must be one of {ESTIMATE_STATUSES}, got {self.status!r}'
            )
        for name in ('w_r_status', 'w_c_status'):
            if getattr(self, name) not in FREQUENCY_STATUSES:
                raise ValueError(
                    f'FrequencyEstimate.{name} must be one of {FREQUENCY_STATUSES}, got {getattr(self, name)!r}'
                )
        if self.w_c_status == 'absent':
            raise ValueError("FrequencyEstimate.w_c_status 'absent' is not allowed (only w_r may be absent)")
        if self.w_r_status == 'absent' and self.w_r != 0.0:
            raise ValueError(f'FrequencyEstimate: an absent w_r is published as 0.0, got {self.w_r!r}')
        object.__setattr__(self, 'stamp_ns', int(self.stamp_ns))

    @property
    def stamp(self) -> float:
        """t_b [s]."""
        return self.stamp_ns * 1e-9

    @property
    def usable(self) -> bool:
        """w_c finite and positive, and w_r finite and positive or absent (no breathing)."""
        return _positive(self.w_c) and (_positive(self.w_r) or self.w_r_status == 'absent')

    @property
    def heart_period_s(self) -> float | None:
        """2 pi / w_c [s] where w_c is a finite positive value not reported ``unavailable`` (the
        previous-cycle predictor's period); None otherwise."""
        return 2.0 * math.pi / self.w_c if self.w_c_status != 'unavailable' and _positive(self.w_c) else None

    @property
    def breathing(self) -> bool:
        """w_r usable and not absent: the motion has a respiratory component at w_r."""
        return _positive(self.w_r) and self.w_r_status != 'absent'


def _positive(w: float) -> bool:
    return math.isfinite(w) and w > 0.0


@dataclass(frozen=True)
class HeartSamples:
    """A batch of POI samples: ``stamps_ns`` (n,) int64 [ns], ``positions`` (n, 3) [m]."""

    stamps_ns: np.ndarray
    positions: np.ndarray

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps_ns, dtype=np.int64).reshape(-1)
        positions = np.asarray(self.positions, dtype=float).reshape(-1, 3)
        if stamps.shape[0] != positions.shape[0]:
            raise ValueError(f'HeartSamples: {stamps.shape[0]} stamps but {positions.shape[0]} positions')
        object.__setattr__(self, 'stamps_ns', stamps)
        object.__setattr__(self, 'positions', positions)

    @classmethod
    def empty(cls) -> HeartSamples:
        return cls(np.zeros(0, dtype=np.int64), np.zeros((0, 3)))

    @property
    def times(self) -> np.ndarray:
        """Stamps in seconds (float)."""
        return self.stamps_ns * 1e-9

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])


@dataclass(frozen=True)
class StepInputs:
    """Everything a controller core may use at control step k, in canonical order.

    Attributes:
        stamp_ns: t_k [ns].
        theta, dtheta: joint positions [rad] and velocities [rad/s] measured at t_k.
        heart: POI samples that became visible this step (stamp <= t_k), in stamp order.
        estimates: frequency estimates that became due this step, in boundary order.
        end_of_data_ns: stamp of the last heart sample if the source has ended, else None.
    """

    stamp_ns: int
    theta: np.ndarray
    dtheta: np.ndarray
    heart: HeartSamples
    estimates: tuple[FrequencyEstimate, ...] = ()
    end_of_data_ns: int | None = None

    @property
    def stamp(self) -> float:
        return self.stamp_ns * 1e-9


@dataclass(frozen=True)
class ControlOutput:
    """A controller's answer: joint torques ``tau`` (3,) [N m] and its POI estimate ``reference`` (3,) [m]."""

    tau: np.ndarray
    reference: np.ndarray
