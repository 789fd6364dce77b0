"""Previous-cycle heart motion prediction (Rotella [5], Bebek & Cavusoglu [6] of the source paper).

The POI motion is taken to repeat every heart period T = 2 pi / w_c; the motion one period ago,
shifted by the respiratory offset, is the prediction:

    y_hat(t) = y(t - n T) + delta,      n = max(1, ceil((t - t_s) / T)),
    delta    = mean_{i in last m samples} [ y_i - y(t_i - T) ]          (offset correction)

where t_s is the stamp of the latest measurement, y(.) at past times is the cubic Hermite
interpolant of the buffered samples with central-difference slopes (Catmull-Rom on a uniform
grid: exact for quadratics, error O(h^3) for a sample spacing h, where linear interpolation errs
h^2 / 8 max|y''| -- at a 25 Hz video-rate sensor, h = 40 ms, that is 1-13 % of a harmonic's
amplitude between 8 and 25 rad/s, against 0.2-2 % for the cubic), and n T is the smallest whole
number of periods that reaches back into measured data (n = 1 for every query up to one period
after t_s). The period T need not be a whole number of samples.  ``delta`` anchors the
prediction at the latest measurement: breathing moves the heart by millimetres between two
beats, and without the correction the previous-cycle predictor carries that drift straight
into the tracking error (about 4.5 mm RMS in a prototype against about 0.23 mm with it).

The period comes from the frequency estimator's w_c (once per cycle); the respiratory frequency
is not used (an estimate reporting no breathing, w_r "absent", is as good as any).  [6] aligns
cycles on the ECG's R-waves instead; our heart data carries no ECG channel, so the estimated w_c
is the only period source.

Optional smoothing of the past cycle is a centred moving average over a fixed *time* span
(``history_smoothing_s``), so it means the same at every sensor rate: w = 2 floor(span fs / 2) + 1
samples at the buffer's mean sample rate fs (9 samples at 257 Hz for 35 ms, none at 25 Hz, where
9 samples would span 360 ms and take a third off an 8 rad/s heart).

Measurement delay is handled here: the controller asks for y_hat at the times its torque acts
(t_k + j dt), and the latest sample may be up to one sample period older than t_k; the
prediction covers that gap because it is built from data one period back, not from the latest
sample alone.

Degraded modes (each reported by ``PredictionStatus``): no sample yet, no usable period yet
(the first estimator cycle), or a buffer shorter than one period: the prediction is then the
latest measurement held (zero-order hold), never an extrapolation from missing data.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from . import hermite_kernel
from .hermite_kernel import hermite_evaluate

#: Prediction statuses, from best to worst.
PREVIOUS_CYCLE = 'previous_cycle'
HOLD_SHORT_BUFFER = 'hold_short_buffer'
HOLD_NO_PERIOD = 'hold_no_period'
NO_SAMPLES = 'no_samples'
PREDICTION_STATUSES = (PREVIOUS_CYCLE, HOLD_SHORT_BUFFER, HOLD_NO_PERIOD, NO_SAMPLES)
#: ``_interp`` keeps the smoothed samples and slopes this many samples past its queries' window.
WINDOW_PAD = 16


@dataclass(frozen=True)
class PredictorParams:
    """Parameters of the previous-cycle predictor.

    Attributes:
        buffer_s: history kept [s]; must exceed ``max_period_s`` plus the longest look-ahead.
        offset_correction: anchor the prediction at the latest measurement (respiratory offset).
        offset_samples: number m of latest samples whose one-period difference is averaged into
            the offset (1 = the latest sample only; more averages measurement noise).
        history_smoothing_s: time span [s] of a centred moving average applied to the past cycle
            before it is interpolated (0 = none): w = 2 floor(span fs / 2) + 1 samples at the
            buffer's mean sample rate fs (``smoothing_width``).  Centred, so no phase lag: the
            data one period back has neighbours on both sides.  It attenuates white measurement
            noise by sqrt(w) and a harmonic at f by |sin(w pi f / fs) / (w sin(pi f / fs))|.
        min_period_s, max_period_s: heart periods accepted from the estimator [s]; an estimate
            outside is rejected (counted) and the previous period kept.
        max_sample_jump: a sample farther than this [m] from the latest buffered one is skipped
            as a tracking glitch (counted ``heart_samples_outliers``); a second one in a row is
            buffered (the POI really moved). 0 = off. As the regulator's ``max_innovation``
            (10 mm): the heart moves at most ~4 mm between two 25 Hz samples.
    """

    buffer_s: float = 4.0
    offset_correction: bool = True
    offset_samples: int = 1
    history_smoothing_s: float = 0.0
    min_period_s: float = 0.25
    max_period_s: float = 2.0
    max_sample_jump: float = 0.01

    def __post_init__(self) -> None:
        for name in ('buffer_s', 'min_period_s', 'max_period_s'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ValueError(f'PredictorParams.{name} must be positive seconds, got {value!r}')
        if not isinstance(self.offset_correction, bool):
            raise ValueError(
                f'PredictorParams.offset_correction must be a bool, got {self.offset_correction!r}'
            )
        if not (isinstance(self.offset_samples, int) and self.offset_samples >= 1):
            raise ValueError(
                f'PredictorParams.offset_samples must be an integer >= 1, got {self.offset_samples!r}'
            )
        span = self.history_smoothing_s
        if not (isinstance(span, (int, float)) and math.isfinite(span) and 0.0 <= span <= 1.0):
            raise ValueError(f'PredictorParams.history_smoothing_s must be in [0, 1] s, got {span!r}')
        jump = self.max_sample_jump
        if not (isinstance(jump, (int, float)) and math.isfinite(jump) and jump >= 0.0):
            raise ValueError(f'PredictorParams.max_sample_jump must be >= 0 m, got {jump!r}')
        if self.min_period_s >= self.max_period_s:
            raise ValueError(
                f'PredictorParams.min_period_s ({self.min_period_s}) must be below max_period_s '
                f'({self.max_period_s})'
            )
        if self.buffer_s <= self.max_period_s:
            raise ValueError(
                f'PredictorParams.buffer_s ({self.buffer_s}) must exceed max_period_s ({self.max_period_s}): '
                'the buffer has to hold one whole period'
            )


class PreviousCyclePredictor:
    """Buffers POI samples and predicts the POI from the previous heart cycle (module docstring).

    Counters (``counters``): ``heart_samples_non_finite``, ``heart_samples_non_monotonic``,
    ``heart_samples_outliers`` (refused samples), ``periods_rejected`` (period outside the accepted
    range or non-finite).
    """

    def __init__(self, params: PredictorParams = PredictorParams()) -> None:
        self.params = params
        hermite_kernel.warm_up()  # compiled (or loaded) before the first step
        self._t = np.empty(1024)  # stamps [s]
        self._y = np.empty((1024, 3))  # positions [m]
        self._start = 0
        self._end = 0
        self._last_ns: int | None = None
        self.period_s: float | None = None
        self._width_memo: tuple[tuple[int, int], int] = ((-1, -1), 1)  # ((start, end), w)
        self._kernel = np.zeros(0)  # the moving average's kernel, reversed (a view)
        self._generation = 0  # bumped when the buffer's samples move in memory (``_append``)
        #: ``_interp``'s window: ((generation, w), first, end (buffer indices), its HermiteIntervals)
        self._window_memo: tuple | None = None
        self.counters = {
            'heart_samples_non_finite': 0,
            'heart_samples_non_monotonic': 0,
            'heart_samples_outliers': 0,
            'periods_rejected': 0,
        }
        self._outlier_before = False  # the last sample was skipped as an outlier

    # -- inputs -----------------------------------------------------------------------------
    def add_samples(self, stamps_ns: np.ndarray, positions: np.ndarray) -> int:
        """Buffer samples (stamp order); returns how many were refused (non-finite, not increasing,
        or an outlier: ``max_sample_jump``)."""
        stamps_ns = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        refused = 0
        jump = self.params.max_sample_jump
        isfinite = math.isfinite
        # Python ints and floats per sample (numpy's per-row views and reductions cost more here
        # than the checks themselves: every control step with a sample comes through here)
        for stamp, position in zip(stamps_ns.tolist(), positions.tolist(), strict=True):
            x, y, z = position
            if not (isfinite(x) and isfinite(y) and isfinite(z)):
                self.counters['heart_samples_non_finite'] += 1
                refused += 1
                continue
            if self._last_ns is not None and stamp <= self._last_ns:
                self.counters['heart_samples_non_monotonic'] += 1
                refused += 1
                continue
            if jump > 0.0 and not self._outlier_before and self._end > self._start:
                x0, y0, z0 = self._y[self._end - 1].tolist()
                dx, dy, dz = x - x0, y - y0, z - z0
                if math.sqrt(dx * dx + dy * dy + dz * dz) > jump:
                    self._outlier_before = True
                    self.counters['heart_samples_outliers'] += 1
                    refused += 1
                    continue
            self._outlier_before = False
            self._append(stamp * 1e-9, position)
            self._last_ns = stamp
        if self._end > self._start:
            oldest = self._t[self._end - 1] - self.params.buffer_s
            if self._t[self._start] < oldest:  # else the search finds 0 (asked at every sample)
                self._start += int(np.searchsorted(self._t[self._start : self._end], oldest, side='left'))
        return refused

    def _append(self, t: float, y: list[float]) -> None:
        if self._end == self._t.shape[0]:
            n = self._end - self._start
            if n > self._t.shape[0] // 2:
                grown_t = np.empty(2 * self._t.shape[0])
                grown_y = np.empty((2 * self._t.shape[0], 3))
                grown_t[:n] = self._t[self._start : self._end]
                grown_y[:n] = self._y[self._start : self._end]
                self._t, self._y = grown_t, grown_y
            else:
                self._t[:n] = self._t[self._start : self._end].copy()
                self._y[:n] = self._y[self._start : self._end].copy()
            self._start, self._end = 0, n
            self._generation += 1
        self._t[self._end] = t
        self._y[self._end] = y
        self._end += 1

    def set_period(self, period_s: float) -> bool:
        """Use heart period ``period_s`` [s] from now on; refused (False, counted) if outside the range."""
        p = self.params
        if not (math.isfinite(period_s) and p.min_period_s <= period_s <= p.max_period_s):
            self.counters['periods_rejected'] += 1
            return False
        self.period_s = float(period_s)
        return True

    # -- state ------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self._end - self._start

    @property
    def latest(self) -> tuple[float, np.ndarray] | None:
        """(stamp [s], position [m]) of the latest buffered sample, or None."""
        if self._end == self._start:
            return None
        return float(self._t[self._end - 1]), self._y[self._end - 1].copy()

    def status(self) -> str:
        """Which prediction ``predict`` gives now (one of ``PREDICTION_STATUSES``)."""
        if self._end == self._start:
            return NO_SAMPLES
        if self.period_s is None:
            return HOLD_NO_PERIOD
        t_s = self._t[self._end - 1]
        m = min(self.params.offset_samples, self._end - self._start)
        oldest_needed = (
            self._t[self._end - m] - self.period_s if self.params.offset_correction else t_s - self.period_s
        )
        if self._t[self._start] > oldest_needed:
            return HOLD_SHORT_BUFFER
        return PREVIOUS_CYCLE

    def smoothing_width(self) -> int:
        """w: samples of the past-cycle moving average at the buffer's mean rate (odd, >= 1)."""
        key = (self._start, self._end)  # the buffer's extent (asked every step, changes per sample)
        if self._width_memo[0] != key:
            self._width_memo = (key, self._smoothing_width())
        return self._width_memo[1]

    def _smoothing_width(self) -> int:
        n = self._end - self._start
        span = self.params.history_smoothing_s
        if span <= 0.0 or n < 2:
            return 1
        rate = (n - 1) / (self._t[self._end - 1] - self._t[self._start])
        return 2 * int(math.floor(span * rate / 2.0 + 1e-9)) + 1

    # -- prediction -------------------------------------------------------------------------
    def _interp(self, t_query: np.ndarray, smooth: bool = False) -> np.ndarray:
        """Cubic Hermite interpolant (module docstring) of the buffer at ``t_query``, optionally of
        its centred moving average; only the samples around the queries are touched.

        The smoothed samples and their slopes are kept (``_window_memo``) for a window reaching
        WINDOW_PAD samples past the queries' (the step's queries move on by one control period):
        a moving average and an interior central difference depend on their neighbours only, so
        they are the same numbers in the wider window, and the queries use interior slopes only
        (or the same buffer-edge ones: the memo is not used where the window meets an edge)."""
        t = self._t[self._start : self._end]
        n = t.size
        w = self.smoothing_width() if smooth else 1
        half = w // 2
        i0 = max(int(t.searchsorted(t_query.min(), side='right')) - 1, 0)
        i1 = min(int(t.searchsorted(t_query.max(), side='left')), n - 1)
        lo, hi = i0 - half - 1, i1 + half + 2
        if smooth and lo >= 0 and hi <= n and hi - lo - (w - 1) >= 3:  # away from the buffer's ends
            start = self._start
            memo = self._window_memo
            if (
                memo is None
                or memo[0] != (self._generation, w)
                or not (memo[1] <= start + lo and start + hi <= memo[2])
            ):
                wide_hi = min(hi + WINDOW_PAD, n)
                t_w, y_w = self._window(lo, wide_hi, w)
                memo = ((self._generation, w), start + lo, start + wide_hi, HermiteIntervals(t_w, y_w))
                self._window_memo = memo
            return memo[3](t_query)
        t_w, y_w = self._window(max(lo, 0), min(hi, n), w)
        return cubic_hermite(t_w, y_w, t_query)

    def _window(self, lo: int, hi: int, w: int) -> tuple[np.ndarray, np.ndarray]:
        """Buffer samples lo:hi (relative to the oldest kept), their centred moving average over w
        samples when w > 1 and the window holds w (the times trimmed to match)."""
        t = self._t[self._start + lo : self._start + hi]
        y = self._y[self._start + lo : self._start + hi]
        if w > 1 and hi - lo >= w:
            if self._kernel.size != w:  # np.full(w, 1.0 / w), reversed as np.convolve reverses it
                self._kernel = np.full(w, 1.0 / w)[::-1]
            kernel = self._kernel
            smoothed = np.empty((y.shape[0] - w + 1, 3))
            for i in range(3):  # = np.convolve(y[:, i], np.full(w, 1 / w), mode='valid'), its own kernel call
                smoothed[:, i] = _moving_average(y[:, i], kernel)
            half = w // 2
            return t[half : t.size - half], smoothed
        return t, y

    def offset(self) -> np.ndarray:
        """delta [m]: mean one-period difference of the latest m samples (zero without correction)."""
        if not self.params.offset_correction or self.status() != PREVIOUS_CYCLE:
            return np.zeros(3)
        period = self.period_s
        assert period is not None  # status() is PREVIOUS_CYCLE only with a period
        m = min(self.params.offset_samples, self._end - self._start)
        t_last = self._t[self._end - m : self._end]
        y_last = self._y[self._end - m : self._end]
        return np.mean(y_last - self._interp(t_last - period, smooth=True), axis=0)

    def predict(self, t_query: np.ndarray) -> tuple[np.ndarray, str]:
        """Predicted POI (m, 3) [m] at times ``t_query`` (m,) [s], and the status used.

        ``NO_SAMPLES`` returns NaN rows (the caller decides what to track).
        """
        t_query = np.asarray(t_query, dtype=float).reshape(-1)
        status = self.status()
        if status == NO_SAMPLES:
            return np.full((t_query.size, 3), np.nan), status
        if status != PREVIOUS_CYCLE:
            return np.tile(self._y[self._end - 1], (t_query.size, 1)), status
        period = self.period_s
        assert period is not None  # status() is PREVIOUS_CYCLE only with a period
        t_s = self._t[self._end - 1]
        n_periods = np.maximum(1.0, np.ceil((t_query - t_s) / period))
        if not self.params.offset_correction:
            return self._interp(t_query - n_periods * period, smooth=True), status
        # One interpolation for the past cycle and the offset's y(t_i - T) (same buffer region).
        m = min(self.params.offset_samples, self._end - self._start)
        t_last = self._t[self._end - m : self._end]
        past = self._interp(np.concatenate((t_query - n_periods * period, t_last - period)), smooth=True)
        # = np.mean(..., axis=0): the sum over the m rows divided by m, the same numbers
        offset = (self._y[self._end - m : self._end] - past[t_query.size :]).sum(axis=0) / m
        return past[: t_query.size] + offset, status


def cubic_hermite(t: np.ndarray, y: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolant of samples ``y`` (n, d) at strictly increasing ``t`` (n,) [s],
    slopes by central differences (one-sided at the ends), evaluated at ``t_query`` (m,) and held
    constant outside [t_0, t_n-1] as ``np.interp`` does. Fewer than 3 samples: linear."""
    if t.size < 3:
        return np.column_stack([np.interp(t_query, t, y[:, i]) for i in range(y.shape[1])])
    return hermite_values(t, y, hermite_slopes(t, y), t_query)


def hermite_slopes(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``cubic_hermite``'s slopes (n, d): central differences, one-sided at the ends (n >= 3)."""
    slope = np.empty_like(y)
    slope[1:-1] = (y[2:] - y[:-2]) / (t[2:] - t[:-2])[:, None]
    slope[0] = (y[1] - y[0]) / (t[1] - t[0])
    slope[-1] = (y[-1] - y[-2]) / (t[-1] - t[-2])
    return slope


def hermite_values(t: np.ndarray, y: np.ndarray, slope: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """``cubic_hermite`` at ``t_query`` from the samples and their ``hermite_slopes`` (n >= 3)."""
    n = t.size
    tq = np.minimum(np.maximum(t_query, t[0]), t[-1])  # = np.clip, without its dispatch cost
    i = np.minimum(np.maximum(t.searchsorted(tq, side='right') - 1, 0), n - 2)
    j = i + 1
    t_i = t[i]
    h_flat = t[j] - t_i
    h = h_flat[:, None]
    s = ((tq - t_i) / h_flat)[:, None]
    s2 = s * s
    s3 = s2 * s  # = s * s * s (evaluated left to right)
    three_s2 = 3 * s2
    return (
        (2 * s3 - three_s2 + 1) * y[i]
        + (s3 - 2 * s2 + s) * h * slope[i]
        + (-2 * s3 + three_s2) * y[j]
        + (s3 - s2) * h * slope[j]
    )


class HermiteIntervals:
    """``cubic_hermite`` of fixed samples (n >= 3) as a function of the queries, with each interval's
    start, width and end values and slopes laid out side by side, evaluated by the compiled
    ``hermite_kernel.hermite_evaluate`` (the same numbers: the same differences, the same products
    in the same order)."""

    def __init__(self, t: np.ndarray, y: np.ndarray) -> None:
        slope = hermite_slopes(t, y)
        self.t = t
        self.starts = t[:-1]
        self.widths = t[1:] - t[:-1]  # = t[j] - t[i], j = i + 1
        self.ends = np.hstack((y[:-1], slope[:-1], y[1:], slope[1:]))  # (n - 1, 4 d)

    def __call__(self, t_query: np.ndarray) -> np.ndarray:
        return hermite_evaluate(self.t, self.starts, self.widths, self.ends, t_query)


try:  # np.convolve's own kernel call (np.convolve(a, v) is correlate(a, v[::-1])), without its
    # wrapper's conversions: three calls per control step
    from numpy._core.multiarray import correlate as _correlate
except ImportError:  # pragma: no cover - another numpy layout
    _correlate = None  # type: ignore[assignment]


def _moving_average(column: np.ndarray, reversed_kernel: np.ndarray) -> np.ndarray:
    """np.convolve(column, reversed_kernel[::-1], mode='valid')."""
    if _correlate is None:  # pragma: no cover
        return np.convolve(column, reversed_kernel[::-1], mode='valid')
    return _correlate(column, reversed_kernel, 'valid')
