"""Parameters of the output regulator core: ``RegulatorParams`` and the mode presets.

Symbols (paper section III): N_r, N_c, N_h of eq. (17) (``RegulatorParams.exosystem``); the observer of
eq. (43); the control law of eq. (42) with K_1 = -omega_n^2 M(0), K_2 = -2 zeta omega_n M(0).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import math
from typing import Any

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter

from .exosystem import ExosystemParams
from .internal_model import INTERNAL_MODELS

#: The exosystem's model orders as ``RegulatorParams`` fields (N_r, N_c, N_h of eq. 17).
ORDER_FIELDS = ('n_respiratory', 'n_cardiac', 'n_coupled')
#: Paper mode (section IV: "the heart motion model consists of seven harmonics").
PAPER_ORDERS = {'n_respiratory': 2, 'n_cardiac': 3, 'n_coupled': 1}
PAPER_EXOSYSTEM = ExosystemParams(**PAPER_ORDERS)
_EXOSYSTEM_DEFAULTS = ExosystemParams()


@dataclass(frozen=True)
class RegulatorParams:
    """All settings of the output regulator core (SI units); each field is also a ROS parameter
    of the ``output_regulator`` node (description, units and range in its metadata).

    Attributes:
        n_respiratory, n_cardiac, n_coupled, min_separation: harmonic content of eq. (17), as
            ``exosystem`` (``ExosystemParams``) returns it.
        internal_model: 'exact' (eqs. 34-41) or 'linearised' (joint-space oscillators).
        initial_w_r, initial_w_c: frequencies [rad/s] used until the first usable estimate
            (section IV.A: 2.146 and 12.591 rad/s).
        observer_decay_rate: every observer pole is the exosystem's shifted left by this [1/s]
            (after the start-up ramp).
        observer_initial_decay_rate: the decay rate at the first heart sample [1/s]; it ramps
            (quintic) to ``observer_decay_rate`` over ``observer_settling_time``: a fast start,
            then a slow observer that passes less noise.
        observer_settling_time: length of that ramp [s] (0 = constant ``observer_decay_rate``).
        feedback_natural_frequency: omega_n [rad/s] of K_1 = -omega_n^2 M(0).
        feedback_damping_ratio: zeta of K_2 = -2 zeta omega_n M(0).
        control_rate: control rate [Hz] (for the command lead); the node's ``control_rate``.
        command_lead_periods: the internal model is evaluated this many control periods after
            t_k (0.5 = middle of the zero-order-held torque interval).
        soft_start_duration: length [s] of the reference blend after the first heart sample.
        max_correction_interval: the observer error of a sample is held at most this long [s]
            (during a sensor dropout the internal model runs free instead of being pushed on).
        w_r_range, w_c_range: plausible frequency ranges [rad/s]; estimates outside are rejected.
    """

    n_respiratory: int = parameter(
        _EXOSYSTEM_DEFAULTS.n_respiratory, 'N_r: respiratory harmonics i w_r (eqs. 2, 17).', low=0, high=50
    )
    n_cardiac: int = parameter(_EXOSYSTEM_DEFAULTS.n_cardiac, 'N_c: cardiac harmonics j w_c.', low=0, high=50)
    n_coupled: int = parameter(
        _EXOSYSTEM_DEFAULTS.n_coupled, 'N_h: coupled pairs m w_c -+ w_r.', low=0, high=50
    )
    min_separation: float = parameter(
        _EXOSYSTEM_DEFAULTS.min_separation,
        'Oscillators closer than this are merged',
        units='rad/s',
        low=1e-6,
        high=10.0,
    )
    internal_model: str = parameter(
        'exact',
        'Joint-space internal model (eqs. 34-41 or linearised).',
        choices=INTERNAL_MODELS,
    )
    initial_w_r: float = parameter(
        2.146, 'w_r used before the first usable estimate', units='rad/s', low=0.01, high=100.0
    )
    initial_w_c: float = parameter(
        12.591, 'w_c used before the first usable estimate', units='rad/s', low=0.01, high=200.0
    )
    observer_decay_rate: float = parameter(
        1.0,
        'Observer poles = exosystem poles shifted left by this (eq. 43)',
        units='1/s',
        low=1e-3,
        high=600.0,
    )
    observer_initial_decay_rate: float = parameter(
        2.5,
        'Decay rate at the first sample, ramping to observer_decay_rate',
        units='1/s',
        low=1e-3,
        high=600.0,
    )
    observer_settling_time: float = parameter(
        6.0, 'Length of that ramp (0 = constant observer_decay_rate)', units='s', low=0.0, high=600.0
    )
    feedback_natural_frequency: float = parameter(
        150.0, 'omega_n of K1 = -omega_n^2 M(0) (eq. 42)', units='rad/s', low=1e-3, high=2000.0
    )
    feedback_damping_ratio: float = parameter(1.0, 'zeta of K2 = -2 zeta omega_n M(0).', low=1e-3, high=10.0)
    control_rate: float = 1000.0
    command_lead_periods: float = parameter(
        0.5, 'Feedforward evaluated this many control periods after t_k.', low=0.0, high=10.0
    )
    soft_start_duration: float = parameter(
        1.0, 'Reference blend after the first sample', units='s', low=0.0, high=60.0
    )
    max_correction_interval: float = parameter(
        0.02, "Longest time a sample's observer error is held", units='s', low=1e-4, high=10.0
    )
    w_r_range: tuple[float, float] = parameter(
        (0.2, 6.0), 'Plausible w_r (low, high); estimates outside are rejected', units='rad/s'
    )
    w_c_range: tuple[float, float] = parameter(
        (2.0, 40.0), 'Plausible w_c (low, high); estimates outside are rejected', units='rad/s'
    )

    def __post_init__(self) -> None:
        try:
            ExosystemParams(**{name: getattr(self, name) for name in (*ORDER_FIELDS, 'min_separation')})
        except ValueError as exc:
            raise ValueError(str(exc).replace('ExosystemParams.', 'RegulatorParams.')) from None
        if self.internal_model not in INTERNAL_MODELS:
            raise ValueError(
                f'RegulatorParams.internal_model must be one of {INTERNAL_MODELS}, got {self.internal_model!r}'
            )
        positive = (
            'observer_decay_rate',
            'observer_initial_decay_rate',
            'feedback_natural_frequency',
            'feedback_damping_ratio',
            'control_rate',
            'max_correction_interval',
        )
        for name in positive:
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'RegulatorParams.{name} must be positive, got {getattr(self, name)!r}')
            object.__setattr__(self, name, value)
        for name in ('command_lead_periods', 'soft_start_duration', 'observer_settling_time'):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'RegulatorParams.{name} must be non-negative, got {getattr(self, name)!r}')
            object.__setattr__(self, name, value)
        for name in ('w_r_range', 'w_c_range'):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
                raise ValueError(
                    f'RegulatorParams.{name} must be (low, high) with 0 < low < high, got '
                    f'{getattr(self, name)!r}'
                )
            object.__setattr__(self, name, (lo, hi))
        if not self.frequencies_plausible(self.initial_w_r, self.initial_w_c):
            raise ValueError(
                f'RegulatorParams.initial_w_r={self.initial_w_r!r} / initial_w_c={self.initial_w_c!r} must be '
                f'finite, within w_r_range {self.w_r_range} / w_c_range {self.w_c_range}, with w_c > w_r'
            )
        check_parameters(self)

    @property
    def exosystem(self) -> ExosystemParams:
        """The harmonic content (N_r, N_c, N_h, merge distance) of eq. (17)."""
        return ExosystemParams(
            n_respiratory=self.n_respiratory,
            n_cardiac=self.n_cardiac,
            n_coupled=self.n_coupled,
            min_separation=self.min_separation,
        )

    def frequencies_plausible(self, w_r: float, w_c: float) -> bool:
        return (
            math.isfinite(w_r)
            and math.isfinite(w_c)
            and self.w_r_range[0] <= w_r <= self.w_r_range[1]
            and self.w_c_range[0] <= w_c <= self.w_c_range[1]
            and w_c > w_r
        )

    @property
    def command_lead(self) -> float:
        """Time [s] after t_k at which the internal model is evaluated for the torque."""
        return self.command_lead_periods / self.control_rate


#: Mode presets: the model orders and observer speed of each mode (docs: src/regulator_pkg/README.md).
#: default -- chosen by benchmarks/bench_output_regulator.py --sweep on bags/benchmark_heart;
#: paper -- the paper's seven harmonics; the paper gives no observer gain: 6 1/s is the fastest
#: constant rate whose torque stays within the continuous limits with the 1 s LM fit.
MODES = ('default', 'paper')
#: The fields each mode sets (the ``<mode>.*`` blocks of config/output_regulator.yaml).
PRESET_FIELDS = (
    *ORDER_FIELDS,
    'observer_decay_rate',
    'observer_initial_decay_rate',
    'observer_settling_time',
)
MODE_PRESETS: Mapping[str, Mapping[str, Any]] = {
    'default': {
        **{name: getattr(_EXOSYSTEM_DEFAULTS, name) for name in ORDER_FIELDS},
        'observer_decay_rate': 1.0,
        'observer_initial_decay_rate': 2.5,
        'observer_settling_time': 6.0,
    },
    'paper': {
        **PAPER_ORDERS,
        'observer_decay_rate': 6.0,
        'observer_initial_decay_rate': 6.0,
        'observer_settling_time': 0.0,
    },
}


def preset_params(mode: str = 'default', **overrides) -> RegulatorParams:
    """``RegulatorParams`` of a mode preset (``MODES``), with any field overridden."""
    if mode not in MODE_PRESETS:
        raise ValueError(f'regulator mode must be one of {MODES}, got {mode!r}')
    return RegulatorParams(**{**MODE_PRESETS[mode], **overrides})


__all__ = [
    'MODES',
    'MODE_PRESETS',
    'ORDER_FIELDS',
    'PAPER_EXOSYSTEM',
    'PAPER_ORDERS',
    'PRESET_FIELDS',
    'RegulatorParams',
    'preset_params',
]
