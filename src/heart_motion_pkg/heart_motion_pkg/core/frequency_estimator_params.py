"""Parameters of the frequency estimator: ``FrequencyEstimatorParams`` and the mode presets.

Every field that is a ROS parameter of the ``frequency_estimator`` node carries its description,
units and range (``tracking_common_pkg.core.parameter_fields.parameter``); the node declares
``mode`` plus one block ``<mode>.*`` of ``PRESET_FIELDS`` per mode (``declare_with_presets``) and
the other fields once. The dataclass defaults are the ``varpro`` mode; ``preset_params('paper')``
gives section IV.A's settings. No field has a "use the mode default" value.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter, parameter_info

from .heart_model import HeartModelParams

MODES = ('varpro', 'paper')
#: How the first fit starts (and what is published before it).
STARTS = ('spectral_search', 'given')
#: Section IV.A: frequency analysis of the pig-heart data [rad/s].
PAPER_INITIAL_W_R = 2.146
PAPER_INITIAL_W_C = 12.591


@dataclass(frozen=True)
class FrequencyEstimatorParams:
    """Configuration of ``FrequencyEstimator`` (modes: ``core/frequency_estimator.py``).

    Attributes:
        mode: 'varpro' (default) or 'paper'.
        window_s: fit window ending at the boundary [s] (paper 1.0); varpro: the shortest window (3.0).
        min_window_s: shortest data span that is fitted [s]; shorter -> initial guess (varpro 2.0:
            the first w_c at 2 s, from three beats at 9.4 rad/s; 2.5 until 2026-12-23, first w_c
            at 3 s).
        n_r, n_c, n_h: orders of the fitted eq. (2) model (varpro 4/6/2, paper 2/3/1 = 7 harmonics).
        start: 'spectral_search' (varpro): the first fit starts from the best pair of a coarse
            search of the data (w_r on a grid over its band, w_c among the strongest spectral peaks
            of its band), nothing is published before it; 'given' (paper): from w_r_init /
            w_c_init, published as 'initial' until the first good fit.
        w_r_init, w_c_init: initial frequencies [rad/s] with ``start`` 'given' (2.146 / 12.591).
        window_periods: varpro: while w_r is tracked its fit window holds this many breathing
            periods of the last good w_r (2.0 -> 5.9 s at 2.146 rad/s, 10.5 s at 1.2 rad/s;
            one period is too few for an irregular breath) ...
        max_window_s: ... up to this length [s] (21.0: two breaths at the band's 0.6 rad/s); the
            buffer holds this much data.
        min_window_periods: varpro: a tracked w_r is accepted only if the window spans at least
            this many of its periods (0.8): a shorter window cannot identify it.
        claim_breaths: varpro: w_r is first claimed (and claimed again after it was lost) only
            from a window of at least this many of its periods (2.0).
        heart_periods: varpro: the w_c fit window holds this many cardiac periods (4.0), clipped
            to [window_s, max_window_s].
        acquisition_window_s: varpro: w_c is searched (harmonic sum) on this much data [s] (6.0).
        absence_window_s: varpro: 'absent' (no breathing) is reported when this much data [s]
            (8.0) holds no breathing ...
        absent_slow_share: ... that is, less than this share (0.05) of its motion's variance is
            slower than the heart (``frequency_tracker.slow_share``; 0.65-0.77 with breathing,
            0.001 without); breathing is looked for again once the share exceeds twice it.
        min_breathing_share: varpro: breathing is present if its harmonics explain at least this
            share (0.2) of the motion the cardiac-only model leaves.
        recent_weight_power: varpro: a tracking fit weights its samples by u^p, u = 0 at the
            window's start to 1 at t_b (4.0: the weighted centroid lies a fifth of the window
            before t_b, less lag than a one-breath window, with the conditioning of two; on the
            benchmark w_r RMS 0.0124 / 0.0112 / 0.0105 rad/s at p = 2 / 3 / 4; 0 = uniform).
        max_held_cycles: varpro: a frequency rejected this many cycles in a row (2) is searched
            for again in the data (the bounded recovery: no ratchet, no freeze).
        fit_rate_hz: varpro: samples are block-averaged to at least this rate [Hz] (40) before
            fitting (a 500 Hz sensor is fitted at 41.7 Hz, 257 Hz at 42.8 Hz, 100 Hz at 50 Hz).
        w_r_band, w_c_band: plausible ranges [rad/s] for gating and the spectral search.
        max_w_r_std, max_w_c_std: largest accepted standard error of a fitted frequency [rad/s].
        short_window_max_w_c_std: varpro: a w_c claimed (first, or again after it was lost) from
            less than ``window_s`` of data needs a standard error at most this [rad/s] (0.02): a
            2 s window of a varying heart errs 0.12 rad/s (tachycardia's std 0.032: left to the
            3 s window; the benchmark's and the phantom's 0.007-0.010 pass).
        max_w_r_jump, max_w_c_jump: largest accepted change from the last good value per cycle
            elapsed since it [rad/s] (0.3 / 0.5). w_c: an ectopic beat (prematurity q) moves the
            mean rate of a W s window by up to 2 pi (1 - q) / W in one cycle (0.6-0.7 rad/s on the
            suite), but the heart is back at its rate by then: at 0.75 rad/s tachycardia's w_c
            RMS against the window mean fell 0.222 -> 0.155 rad/s while the regulator's RMS rose
            0.364 -> 0.370 mm (the held value was nearer the heart's rate after the pair).
        cycle_s: estimator cycle [s], scales the jump gate (the node's ``estimator_cycle``).
        max_iterations: Levenberg-Marquardt iteration limit (varpro 30, paper 200).
        report_fit_time: put the fit's wall time into ``extra['fit_time_s']`` (breaks payload
            reproducibility; no decision uses it).
    """

    mode: str = parameter(
        'varpro',
        'Estimation method: varpro = sliding window fitted by variable projection, gated per '
        'frequency; paper = section IV.A, the previous window fitted by eq. (5) over all parameters.',
        choices=MODES,
    )
    window_s: float = parameter(
        3.0,
        'Fit window ending at each boundary (varpro: the shortest window)',
        units='s',
        low=0.01,
        high=60.0,
    )
    min_window_s: float = parameter(
        2.0,
        'Shortest data span that is fitted; shorter gives the initial guess',
        units='s',
        low=0.01,
        high=60.0,
    )
    n_r: int = parameter(4, 'Respiratory harmonics N_r of the fitted eq. (2) model.', low=1, high=50)
    n_c: int = parameter(6, 'Cardiac harmonics N_c of the fitted eq. (2) model.', low=1, high=50)
    n_h: int = parameter(
        2, 'Coupled pairs N_h (m w_c -+ w_r) of the fitted model, at most N_c.', low=0, high=50
    )
    start: str = parameter(
        'spectral_search',
        'Start of the first fit: spectral_search = coarse search of the data (w_r grid, w_c '
        'spectral peaks), nothing published before it; given = w_r_init / w_c_init, published '
        'as initial until the first good fit.',
        choices=STARTS,
    )
    w_r_init: float = parameter(
        PAPER_INITIAL_W_R, 'Initial w_r when start is given', units='rad/s', low=0.01, high=100.0
    )
    w_c_init: float = parameter(
        PAPER_INITIAL_W_C, 'Initial w_c when start is given', units='rad/s', low=0.01, high=200.0
    )
    window_periods: float = parameter(
        2.0,
        'varpro: the window holds this many breathing periods of the last good w_r.',
        low=0.01,
        high=100.0,
    )
    min_window_periods: float = parameter(
        0.8, 'varpro: a fitted w_r needs a window of at least this many of its periods.', low=1e-3, high=100.0
    )
    max_window_s: float = parameter(
        21.0, 'varpro: longest fit window (and buffered data)', units='s', low=0.01, high=120.0
    )
    claim_breaths: float = parameter(
        2.0,
        'varpro: w_r is claimed only from a window spanning this many of its periods.',
        low=0.5,
        high=20.0,
    )
    heart_periods: float = parameter(
        4.0, 'varpro: the w_c fit window holds this many cardiac periods.', low=0.5, high=100.0
    )
    acquisition_window_s: float = parameter(
        6.0, 'varpro: data searched for w_c (harmonic sum)', units='s', low=0.5, high=120.0
    )
    absence_window_s: float = parameter(
        8.0,
        'varpro: absent is reported when this much data holds no breathing',
        units='s',
        low=0.5,
        high=120.0,
    )
    min_breathing_share: float = parameter(
        0.2,
        'varpro: breathing is present if its harmonics explain this share of the motion the '
        'cardiac-only model leaves.',
        low=0.0,
        high=1.0,
    )
    absent_slow_share: float = parameter(
        0.05,
        'varpro: absent when less than this share of the motion is slower than the heart '
        '(breathing is looked for again above twice it).',
        low=0.0,
        high=1.0,
    )
    recent_weight_power: float = parameter(
        4.0,
        'varpro: tracking fits weight sample u of the window (0 at its start, 1 at t_b) by u^power.',
        low=0.0,
        high=10.0,
    )
    max_held_cycles: int = parameter(
        2, 'varpro: a frequency rejected this many cycles in a row is searched for again.', low=1, high=1000
    )
    fit_rate_hz: float = parameter(
        40.0,
        'varpro: samples are block-averaged to at least this rate before fitting',
        units='Hz',
        low=1.0,
        high=1e6,
    )
    w_r_band: tuple[float, float] = parameter(
        (0.6, 4.0), 'Plausible w_r range [low, high] (gate and spectral search)', units='rad/s', low=0.0
    )
    w_c_band: tuple[float, float] = parameter(
        (5.0, 20.0), 'Plausible w_c range [low, high] (gate and spectral search)', units='rad/s', low=0.0
    )
    max_w_r_std: float = parameter(
        0.1, 'Largest accepted standard error of a fitted w_r', units='rad/s', low=1e-6, high=100.0
    )
    max_w_c_std: float = parameter(
        0.05, 'Largest accepted standard error of a fitted w_c', units='rad/s', low=1e-6, high=100.0
    )
    short_window_max_w_c_std: float = parameter(
        0.02,
        'varpro: largest standard error of a w_c claimed from less than window_s of data',
        units='rad/s',
        low=1e-6,
        high=100.0,
    )
    max_w_r_jump: float = parameter(
        0.3,
        'Largest accepted change of w_r from its last good value per elapsed cycle',
        units='rad/s',
        low=1e-6,
        high=100.0,
    )
    max_w_c_jump: float = parameter(
        0.5,
        'Largest accepted change of w_c from its last good value per elapsed cycle',
        units='rad/s',
        low=1e-6,
        high=100.0,
    )
    cycle_s: float = parameter(1.0, 'Estimator cycle (scales the jump gate)', units='s', low=0.01, high=60.0)
    max_iterations: int = parameter(30, 'Levenberg-Marquardt iteration limit.', low=1, high=10000)
    report_fit_time: bool = parameter(
        False, 'Add the wall time of each fit (fit_time_s) to the estimate (not reproducible).'
    )

    def __post_init__(self) -> None:
        check_parameters(self)
        for f in fields(self):
            if isinstance(f.default, float) and parameter_info(f) is not None:
                object.__setattr__(self, f.name, float(getattr(self, f.name)))
        for name in ('w_r_band', 'w_c_band'):
            object.__setattr__(self, name, _band(name, getattr(self, name)))
        if self.min_window_s > self.window_s:
            raise ValueError(
                f'FrequencyEstimatorParams.min_window_s ({self.min_window_s}) must not exceed '
                f'window_s ({self.window_s})'
            )
        for name, band in (('w_r_init', self.w_r_band), ('w_c_init', self.w_c_band)):
            value = getattr(self, name)
            if not band[0] <= value <= band[1]:
                raise ValueError(
                    f'FrequencyEstimatorParams.{name} = {value!r} rad/s lies outside its band {band}'
                )
        if self.mode == 'paper' and self.start != 'given':
            raise ValueError(
                "FrequencyEstimatorParams.start must be 'given' in paper mode (eq. 5 starts from "
                f'x(0) = [w_r_init, w_c_init, 0, ...]), got {self.start!r}'
            )
        for name in ('max_iterations', 'max_held_cycles'):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise ValueError(f'FrequencyEstimatorParams.{name} must be an integer >= 1, got {value!r}')
        try:
            HeartModelParams(self.n_r, self.n_c, self.n_h)
        except ValueError as exc:
            raise ValueError(str(exc).replace('HeartModelParams.', 'FrequencyEstimatorParams.')) from None

    @property
    def model(self) -> HeartModelParams:
        return HeartModelParams(self.n_r, self.n_c, self.n_h)


def _band(name: str, value) -> tuple[float, float]:
    values = tuple(float(v) for v in value)
    if len(values) != 2 or not (
        math.isfinite(values[0]) and math.isfinite(values[1]) and 0.0 < values[0] < values[1]
    ):
        raise ValueError(
            f'FrequencyEstimatorParams.{name} must be (low, high) with 0 < low < high rad/s, got {value!r}'
        )
    return values


#: The fields each mode sets (the node's ``<mode>.*`` parameter blocks).
PRESET_FIELDS = (
    'window_s',
    'min_window_s',
    'n_r',
    'n_c',
    'n_h',
    'start',
    'w_r_init',
    'w_c_init',
    'max_iterations',
)
#: varpro: the dataclass defaults; paper: section IV.A (previous 1 s, seven harmonics, eq. 5 from
#: x(0) = [2.146, 12.591, 0, ...], at most 200 iterations).
MODE_PRESETS = {
    'varpro': FrequencyEstimatorParams(),
    'paper': FrequencyEstimatorParams(
        mode='paper',
        window_s=1.0,
        min_window_s=1.0,
        n_r=2,
        n_c=3,
        n_h=1,
        start='given',
        w_r_init=PAPER_INITIAL_W_R,
        w_c_init=PAPER_INITIAL_W_C,
        max_iterations=200,
    ),
}


def preset_params(mode: str = 'varpro', **overrides) -> FrequencyEstimatorParams:
    """``FrequencyEstimatorParams`` of a mode preset (``MODES``), with any field overridden."""
    if mode not in MODE_PRESETS:
        raise ValueError(f'FrequencyEstimatorParams.mode must be one of {MODES}, got {mode!r}')
    return replace(MODE_PRESETS[mode], **overrides)


__all__ = [
    'MODES',
    'MODE_PRESETS',
    'PAPER_INITIAL_W_C',
    'PAPER_INITIAL_W_R',
    'PRESET_FIELDS',
    'STARTS',
    'FrequencyEstimatorParams',
    'preset_params',
]
