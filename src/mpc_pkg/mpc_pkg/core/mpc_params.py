"""Parameters of the receding-horizon MPC core: ``MpcParams`` and the two presets.

Symbols as in ``receding_horizon_mpc``'s module docstring (q, r, s, N, N_u).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Any

from tracking_common_pkg.core.heart_predictor import PredictorParams
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter

MODES = ('tuned', 'paper')
#: The ``PredictorParams`` fields, flattened into ``MpcParams`` (``MpcParams.predictor`` rebuilds it).
PREDICTOR_FIELDS = (
    'buffer_s',
    'offset_correction',
    'offset_samples',
    'history_smoothing_s',
    'min_period_s',
    'max_period_s',
    'max_sample_jump',
)
_PREDICTOR_DEFAULTS = PredictorParams()


@dataclass(frozen=True)
class MpcParams:
    """Parameters of the receding-horizon MPC (see module docstring for the symbols); each field
    but ``control_rate`` is also a ROS parameter of the ``mpc_controller`` node.

    Attributes:
        control_rate: control rate f [Hz]; dt = 1 / f (the node's ``control_rate``).
        horizon_s: prediction horizon [s]; N = round(horizon_s * f) steps (>= 2).
        control_horizon_steps: free moves N_u (1 .. N); 0 means N_u = N.
        tracking_weight: q [1/m^2], > 0.
        acceleration_weight: r [s^4/m^2], >= 0.
        jerk_weight: s [s^6/m^2], >= 0: weight of the jerk (a_i - a_(i-1)) / dt, so the discrete
            increment weight is s / dt^2 (``increment_weight``) and the cost does not change
            character with the control rate.
        torque_limits: |tau_i| bounds [N m] used as constraints; None = the robot's peak limits
            (the node's default).
        solver_max_iterations: active-set iteration cap of the constrained solve.
        buffer_s, offset_correction, offset_samples, history_smoothing_s, min_period_s,
            max_period_s, max_sample_jump: the previous-cycle predictor's parameters, as
            ``predictor`` (``PredictorParams``) returns them.
    """

    control_rate: float = 1000.0
    horizon_s: float = parameter(
        0.05, 'Prediction horizon (N = round(horizon_s * control_rate) >= 2)', units='s', low=0.0, high=10.0
    )
    control_horizon_steps: int = parameter(0, 'Free moves N_u (0 = whole horizon).', low=0, high=100000)
    tracking_weight: float = parameter(
        1.0, 'q: weight of the predicted tracking error', units='1/m^2', low=0.0, high=1e12
    )
    acceleration_weight: float = parameter(
        1e-9, 'r: weight of the tip acceleration', units='s^4/m^2', low=0.0, high=1e12
    )
    jerk_weight: float = parameter(
        0.0,
        's: weight of the jerk (a_i - a_i-1) / dt, the GPC Delta-u penalty',
        units='s^6/m^2',
        low=0.0,
        high=1e12,
    )
    torque_limits: tuple[float, float, float] | None = parameter(
        None, 'Torque constraints |tau_i| <= limit_i, at most the robot peak limits', units='N m'
    )
    solver_max_iterations: int = parameter(
        100, 'Active-set iteration cap of the constrained solve.', low=1, high=10000
    )
    buffer_s: float = parameter(
        _PREDICTOR_DEFAULTS.buffer_s, 'Heart history kept by the predictor', units='s', low=0.5, high=60.0
    )
    offset_correction: bool = parameter(
        _PREDICTOR_DEFAULTS.offset_correction,
        'Anchor the previous-cycle prediction at the latest measurement.',
    )
    offset_samples: int = parameter(
        _PREDICTOR_DEFAULTS.offset_samples,
        'Latest samples averaged into the respiratory offset.',
        low=1,
        high=1000,
    )
    history_smoothing_s: float = parameter(
        _PREDICTOR_DEFAULTS.history_smoothing_s,
        'Time span of the centred moving average of the past cycle (2 floor(span fs / 2) + 1 samples '
        'at the heart data rate fs; 0 = none)',
        units='s',
        low=0.0,
        high=1.0,
    )
    min_period_s: float = parameter(
        _PREDICTOR_DEFAULTS.min_period_s, 'Shortest heart period accepted', units='s', low=0.05, high=10.0
    )
    max_period_s: float = parameter(
        _PREDICTOR_DEFAULTS.max_period_s, 'Longest heart period accepted', units='s', low=0.05, high=10.0
    )
    max_sample_jump: float = parameter(
        _PREDICTOR_DEFAULTS.max_sample_jump,
        'A sample this far from the latest one is skipped as an outlier, a second in a row kept (0 = off)',
        units='m',
        low=0.0,
        high=1.0,
    )

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_rate) and self.control_rate > 0.0):
            raise ValueError(
                f'MpcParams.control_rate must be a positive rate in Hz, got {self.control_rate!r}'
            )
        if not (math.isfinite(self.horizon_s) and self.horizon_s > 0.0):
            raise ValueError(f'MpcParams.horizon_s must be positive seconds, got {self.horizon_s!r}')
        if self.horizon_steps < 2:
            raise ValueError(
                f'MpcParams.horizon_s = {self.horizon_s} s is {self.horizon_steps} step(s) at '
                f'{self.control_rate} Hz; the horizon needs at least 2 steps'
            )
        if not (
            isinstance(self.control_horizon_steps, int)
            and 0 <= self.control_horizon_steps <= self.horizon_steps
        ):
            raise ValueError(
                f'MpcParams.control_horizon_steps must be an integer in [0, {self.horizon_steps}] '
                f'(0 = whole horizon), got {self.control_horizon_steps!r}'
            )
        if not (math.isfinite(self.tracking_weight) and self.tracking_weight > 0.0):
            raise ValueError(f'MpcParams.tracking_weight must be positive, got {self.tracking_weight!r}')
        for name in ('acceleration_weight', 'jerk_weight'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'MpcParams.{name} must be finite and >= 0, got {value!r}')
        if self.torque_limits is not None:
            limits = tuple(float(v) for v in self.torque_limits)
            if len(limits) != 3 or not all(math.isfinite(v) and v > 0.0 for v in limits):
                raise ValueError(
                    f'MpcParams.torque_limits must be 3 positive N m values, got {self.torque_limits!r}'
                )
            object.__setattr__(self, 'torque_limits', limits)
        if not (isinstance(self.solver_max_iterations, int) and self.solver_max_iterations >= 1):
            raise ValueError(
                f'MpcParams.solver_max_iterations must be an integer >= 1, got {self.solver_max_iterations!r}'
            )
        try:
            PredictorParams(**{name: getattr(self, name) for name in PREDICTOR_FIELDS})
        except ValueError as exc:
            raise ValueError(str(exc).replace('PredictorParams.', 'MpcParams.')) from None
        if self.buffer_s < self.max_period_s + self.horizon_s:
            raise ValueError(
                f'MpcParams.buffer_s ({self.buffer_s} s) must cover max_period_s + '
                f'horizon_s ({self.max_period_s + self.horizon_s} s)'
            )
        check_parameters(self)

    @property
    def predictor(self) -> PredictorParams:
        """The previous-cycle predictor's parameters."""
        return PredictorParams(**{name: getattr(self, name) for name in PREDICTOR_FIELDS})

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate

    @property
    def increment_weight(self) -> float:
        """s / dt^2 [s^4/m^2]: the weight of (a_i - a_(i-1))^2 in the discrete cost."""
        return self.jerk_weight * self.control_rate**2

    @property
    def horizon_steps(self) -> int:
        """N."""
        return int(round(self.horizon_s * self.control_rate))

    @property
    def moves(self) -> int:
        """N_u."""
        return self.control_horizon_steps or self.horizon_steps


#: The two documented presets (src/mpc_pkg/README.md; config/mpc_controller.yaml repeats them).
#: paper: [6]'s generalised-predictive-control form as the source paper's section IV uses it --
#:   cost on the predicted error and on the input increments only, no extra filtering of the
#:   previous cycle; the source paper gives no weights or horizon, so these are ours.
#: tuned: acceleration (effort) weight instead of the increment weight, 35 ms centred smoothing
#:   of the previous cycle (9 samples at 257 Hz, none at 25 Hz); chosen by the sweep in benchmarks/bench_mpc_controller.py as
#:   the point that beats the paper mode on both tracking error and torque effort.
PRESETS: Mapping[str, Mapping[str, Any]] = {
    'tuned': dict(
        horizon_s=0.05,
        control_horizon_steps=0,
        tracking_weight=1.0,
        acceleration_weight=3e-10,
        jerk_weight=0.0,
        offset_correction=True,
        offset_samples=1,
        history_smoothing_s=0.035,
    ),
    'paper': dict(
        horizon_s=0.04,
        control_horizon_steps=0,
        tracking_weight=1.0,
        acceleration_weight=0.0,
        jerk_weight=1.5e-15,
        offset_correction=True,
        offset_samples=1,
        history_smoothing_s=0.0,
    ),
}
#: The fields each mode sets (the ``<mode>.*`` blocks of config/mpc_controller.yaml).
PRESET_FIELDS = tuple(PRESETS['tuned'])


def preset_params(mode: str, control_rate: float) -> MpcParams:
    """The ``mode`` preset ('paper' or 'tuned') at ``control_rate`` [Hz]."""
    if mode not in PRESETS:
        raise ValueError(f'MPC mode must be one of {MODES}, got {mode!r}')
    return MpcParams(control_rate=control_rate, **PRESETS[mode])


__all__ = ['MODES', 'PREDICTOR_FIELDS', 'PRESETS', 'PRESET_FIELDS', 'MpcParams', 'preset_params']
