"""Once-per-cycle estimation of the respiratory and cardiac frequencies (paper eq. 5).

Two modes (``FrequencyEstimatorParams.mode``):

``paper``
    Section IV.A as written: at each boundary t_b fit eq. (2) on the previous cycle (1 s) by the
    Levenberg-Marquardt iteration of eq. (5), x(n+1) = x(n) + (D^T D + lambda I)^-1 D^T (Y - F(x(n))),
    over all parameters jointly (two shared frequencies, every axis' linear coefficients), started
    from x(0) = [2.146, 12.591, 0, ..., 0] every cycle. A 1 s window holds a third of a breathing
    period, so w_r is poorly identified there; this mode exists to show it.

``varpro`` (default)
    A sliding window ending at t_b that holds one breathing period of the last good w_r (clipped
    to [window_s, max_window_s] = [3, 8] s), fitted once per cycle by variable projection:
    Levenberg-Marquardt on (w_r, w_c) only, the linear coefficients of all three axes solved
    inside by least squares (Kaufman's Jacobian of the projected residual). Warm-started from the
    last good frequencies; the first fit starts from the given initial frequencies or from the
    best pair of a coarse search (w_r on a grid over its band, w_c among the strongest spectral
    peaks of its band). Each frequency is gated on its own (band, standard error, jump since its
    last good value, and for w_r a window of at least ``min_window_periods`` of its periods); a
    rejected one is held at its last good value while the other is refitted with it fixed, so one
    frequency is never frozen because the other was rejected.

Statuses (docs/architecture.md): per frequency ``fitted`` | ``held`` | ``initial`` |
``unavailable``; overall ``unavailable`` if a frequency is NaN, else ``initial`` if one is still
its initial guess, else ``held`` if one is held, else ``ok``.

Everything is a pure function of the samples and the boundaries: no decision depends on the
wall clock (``fit_time_s`` is reported in ``extra`` only when ``report_fit_time`` is set).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from tracking_common_pkg.core import FrequencyEstimate

from .heart_model import HeartModelParams, design_matrix

NS_PER_S = 1_000_000_000
MODES = ('varpro', 'paper')
#: Section IV.A: frequency analysis of the pig-heart data [rad/s].
PAPER_INITIAL_W_R = 2.146
PAPER_INITIAL_W_C = 12.591

_MODE_DEFAULTS = {
    # window_s, min_window_s, (n_r, n_c, n_h), w_r_init, w_c_init, max_iterations
    'varpro': (3.0, 2.5, (4, 6, 2), math.nan, math.nan, 30),
    'paper': (1.0, 1.0, (2, 3, 1), PAPER_INITIAL_W_R, PAPER_INITIAL_W_C, 200),
}


def _band(name: str, value) -> tuple[float, float]:
    lo, hi = (float(v) for v in value)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(
            f'FrequencyEstimatorParams.{name} must be (low, high) with 0 < low < high rad/s, got {value!r}'
        )
    return lo, hi


@dataclass(frozen=True)
class FrequencyEstimatorParams:
    """Configuration of ``FrequencyEstimator`` (None / NaN fields take the mode's default).

    Attributes:
        mode: 'varpro' (default) or 'paper' (module docstring).
        window_s: fit window ending at the boundary [s] (paper 1.0); varpro: the shortest window (3.0).
        window_periods: varpro: the window holds at least this many breathing periods of the last
            good w_r (1.0 -> 2.93 s at 2.146 rad/s, 5.2 s at 1.2 rad/s) ...
        max_window_s: ... up to this length [s] (8.0); the first fit uses all data up to it.
        min_window_periods: varpro: a fitted w_r is accepted only if the window spans at least
            this many of its periods (0.8): a shorter window cannot identify it.
        min_window_s: shortest data span that is fitted [s]; shorter -> initial guess (varpro 2.5).
        n_r, n_c, n_h: orders of the fitted eq. (2) model (varpro 4/6/2, paper 2/3/1 = 7 harmonics).
        w_r_init, w_c_init: initial frequencies [rad/s]; NaN = from the data's spectral peaks
            (varpro default), paper: 2.146 / 12.591.
        w_r_band, w_c_band: plausible ranges [rad/s] for gating and the spectral search.
        max_w_r_std, max_w_c_std: largest accepted standard error of a fitted frequency [rad/s].
        max_w_r_jump, max_w_c_jump: largest accepted change from the last good value per cycle
            elapsed since it [rad/s].
        cycle_s: estimator cycle [s], scales the jump gate.
        max_iterations: LM iteration limit.
        report_fit_time: put the fit's wall time into ``extra['fit_time_s']`` (breaks payload
            reproducibility; no decision uses it).
    """

    mode: str = 'varpro'
    window_s: float | None = None
    min_window_s: float | None = None
    n_r: int | None = None
    n_c: int | None = None
    n_h: int | None = None
    w_r_init: float | None = None
    w_c_init: float | None = None
    window_periods: float = 1.0
    min_window_periods: float = 0.8
    max_window_s: float = 8.0
    w_r_band: tuple[float, float] = (0.6, 4.0)
    w_c_band: tuple[float, float] = (5.0, 20.0)
    max_w_r_std: float = 0.1
    max_w_c_std: float = 0.05
    max_w_r_jump: float = 0.3
    max_w_c_jump: float = 0.5
    cycle_s: float = 1.0
    max_iterations: int | None = None
    report_fit_time: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f'FrequencyEstimatorParams.mode must be one of {MODES}, got {self.mode!r}')
        window, min_window, orders, w_r0, w_c0, iterations = _MODE_DEFAULTS[self.mode]

        def pick(name, default):
            value = getattr(self, name)
            if value is None:
                value = default
            object.__setattr__(self, name, value)
            return value

        pick('window_s', window)
        pick('min_window_s', min(min_window, self.window_s))
        for name, default in zip(('n_r', 'n_c', 'n_h'), orders, strict=True):
            pick(name, default)
        pick('w_r_init', w_r0)
        pick('w_c_init', w_c0)
        pick('max_iterations', iterations)
        object.__setattr__(self, 'w_r_band', _band('w_r_band', self.w_r_band))
        object.__setattr__(self, 'w_c_band', _band('w_c_band', self.w_c_band))
        for name in (
            'window_s',
            'min_window_s',
            'window_periods',
            'min_window_periods',
            'max_window_s',
            'cycle_s',
            'max_w_r_std',
            'max_w_c_std',
            'max_w_r_jump',
            'max_w_c_jump',
        ):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f'FrequencyEstimatorParams.{name} must be a positive finite number, '
                    f'got {getattr(self, name)!r}'
                )
            object.__setattr__(self, name, value)
        if self.min_window_s > self.window_s:
            raise ValueError(
                f'FrequencyEstimatorParams.min_window_s ({self.min_window_s}) must not exceed '
                f'window_s ({self.window_s})'
            )
        for name, band in (('w_r_init', self.w_r_band), ('w_c_init', self.w_c_band)):
            value = float(getattr(self, name))
            if not math.isnan(value) and not (band[0] <= value <= band[1]):
                raise ValueError(
                    f'FrequencyEstimatorParams.{name} = {value!r} rad/s lies outside its band '
                    f'{band} (NaN = from the data)'
                )
            object.__setattr__(self, name, value)
        if not isinstance(self.max_iterations, int) or self.max_iterations < 1:
            raise ValueError(
                f'FrequencyEstimatorParams.max_iterations must be an integer >= 1, '
                f'got {self.max_iterations!r}'
            )
        try:
            HeartModelParams(self.n_r, self.n_c, self.n_h)
        except ValueError as exc:
            raise ValueError(f'FrequencyEstimatorParams model orders: {exc}') from None

    @property
    def model(self) -> HeartModelParams:
        return HeartModelParams(self.n_r, self.n_c, self.n_h)


@dataclass(frozen=True)
class FitResult:
    """One fit of a window: frequencies [rad/s], their standard errors, RMS residual [m]."""

    w_r: float
    w_c: float
    w_r_std: float
    w_c_std: float
    residual: float
    iterations: int
    converged: bool


# -- variable projection ----------------------------------------------------------------------
def fast_design_matrix(t: np.ndarray, w_r: float, w_c: float, model: HeartModelParams) -> np.ndarray:
    """``heart_model.design_matrix`` by complex recurrences (two exponentials instead of 2 (N_r + N_c +
    2 N_h) sines and cosines); equal to it within a few 1e-15 (tested)."""
    n = t.shape[0]
    z_r = np.exp(1j * w_r * t)
    z_c = np.exp(1j * w_c * t)
    nf = model.n_frequencies
    Z = np.empty((n, nf), dtype=complex)
    Z[:, 0] = z_r
    for i in range(1, model.n_r):
        Z[:, i] = Z[:, i - 1] * z_r
    k = model.n_r
    Z[:, k] = z_c
    for j in range(1, model.n_c):
        Z[:, k + j] = Z[:, k + j - 1] * z_c
    z_r_conj = np.conj(z_r)
    for m in range(model.n_h):
        Z[:, k + model.n_c + m] = Z[:, k + m] * z_r_conj
        Z[:, k + model.n_c + model.n_h + m] = Z[:, k + m] * z_r
    A = np.empty((n, 1 + 2 * nf))
    A[:, 0] = 1.0
    A[:, 1 : 1 + nf] = Z.imag
    A[:, 1 + nf :] = Z.real
    return A


def _projected(
    t: np.ndarray,
    Y: np.ndarray,
    w_r: float,
    w_c: float,
    model: HeartModelParams,
    free: tuple[bool, bool],
    jacobian: bool = True,
):
    """Residual (3L,) of the best linear fit at (w_r, w_c) and Kaufman's Jacobian (3L, n_free).

    The linear coefficients C solve the normal equations (Cholesky of A^T A, A = eq. 2's design
    matrix); the Jacobian column of frequency k is -P_perp (dA/dw_k) C with P_perp = I - A A^+.
    dA/dw_k C is formed without dA: d sin(f t)/dw_k = mult_k t cos(f t), d cos(f t)/dw_k = -mult_k t sin(f t).
    Returns (None, None) if A^T A is not positive definite (coinciding harmonics).
    """
    A = fast_design_matrix(t, w_r, w_c, model)
    gram = A.T @ A
    try:
        factor = cho_factor(gram, check_finite=False)
    except np.linalg.LinAlgError:
        return None, None
    C = cho_solve(factor, A.T @ Y, check_finite=False)
    res = Y - A @ C
    if not jacobian:
        return res.ravel(order='F'), None
    nf = model.n_frequencies
    S = A[:, 1 : 1 + nf]
    Co = A[:, 1 + nf :]
    Cs = C[1 : 1 + nf]
    Cc = C[1 + nf :]
    cols = []
    for is_free, mult in zip(free, model.multipliers(), strict=True):
        if is_free:
            G = t[:, None] * (Co @ (mult[:, None] * Cs) - S @ (mult[:, None] * Cc))
            G -= A @ cho_solve(factor, A.T @ G, check_finite=False)
            cols.append(-G.ravel(order='F'))
    return res.ravel(order='F'), np.column_stack(cols)


def varpro_fit(
    t: np.ndarray,
    Y: np.ndarray,
    w0: tuple[float, float],
    model: HeartModelParams,
    free: tuple[bool, bool] = (True, True),
    max_iterations: int = 30,
) -> FitResult:
    """LM on the free frequencies of eq. (2) with the linear coefficients projected out.

    Args:
        t: sample times [s] (L,), ideally centred on the window.
        Y: positions (L, 3) [m].
        w0: start (w_r, w_c) [rad/s]; a frequency with ``free`` False stays at its start value.
    """
    w = np.array(w0, dtype=float)
    idx = [i for i in range(2) if free[i]]
    r, J = _projected(t, Y, w[0], w[1], model, free)
    if r is None:
        return FitResult(math.nan, math.nan, math.inf, math.inf, math.nan, 0, False)
    cost = float(r @ r)
    lam = 1e-3
    converged = False
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - reported
        JtJ = J.T @ J
        g = J.T @ r
        scale = np.diag(JtJ).copy()
        scale[scale <= 0.0] = 1.0
        improved = False
        while lam < 1e12:
            step = -np.linalg.solve(JtJ + lam * np.diag(scale), g)
            trial = w.copy()
            trial[idx] += step
            r_t, J_t = _projected(t, Y, trial[0], trial[1], model, free)
            cost_t = math.inf if r_t is None else float(r_t @ r_t)
            if cost_t < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            converged = True  # no descent direction left: at a minimum to working precision
            break
        rel = (cost - cost_t) / max(cost, 1e-300)
        w, r, J, cost = trial, r_t, J_t, cost_t
        lam = max(lam / 10.0, 1e-12)
        if np.max(np.abs(step)) < 1e-9 or rel < 1e-12:
            converged = True
            break
    n = r.shape[0]
    dof = max(n - (model.n_linear * Y.shape[1] + len(idx)), 1)
    sigma2 = cost / dof
    std = np.zeros(2)
    try:
        cov = np.linalg.inv(J.T @ J) * sigma2
        std[idx] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std[idx] = math.inf
    return FitResult(
        float(w[0]), float(w[1]), float(std[0]), float(std[1]), math.sqrt(cost / n), iterations, converged
    )


def projected_cost(t: np.ndarray, Y: np.ndarray, w_r: float, w_c: float, model: HeartModelParams) -> float:
    """Sum of squared residuals [m^2] of the best linear fit of eq. (2) at (w_r, w_c)."""
    r, _ = _projected(t, Y, w_r, w_c, model, (True, True), jacobian=False)
    return math.inf if r is None else float(r @ r)


def _spectrum(t: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w [rad/s], summed 3-axis power) of the detrended, Hann-windowed, 32x zero-padded data."""
    L = t.shape[0]
    dt = (t[-1] - t[0]) / (L - 1)
    tc = t - t.mean()
    coeffs = np.polyfit(tc, Y, 1)
    Z = (Y - np.outer(tc, coeffs[0]) - coeffs[1]) * np.hanning(L)[:, None]
    n_fft = 1 << int(math.ceil(math.log2(32 * L)))
    power = np.sum(np.abs(np.fft.rfft(Z, n=n_fft, axis=0)) ** 2, axis=1)
    return 2.0 * math.pi * np.fft.rfftfreq(n_fft, d=dt), power


def spectral_candidates(t: np.ndarray, Y: np.ndarray, band, count: int = 3) -> list[float]:
    """Up to ``count`` local maxima [rad/s] of the power spectrum inside ``band``, strongest first.

    Only interior local maxima count, so leakage of a strong peak outside the band (whose
    slope reaches into it) is not mistaken for a peak. Parabolic interpolation on log power.
    """
    w, power = _spectrum(t, Y)
    idx = np.flatnonzero((w >= band[0]) & (w <= band[1]))
    idx = idx[(idx > 0) & (idx < w.shape[0] - 1)]
    peaks = [k for k in idx if power[k] > power[k - 1] and power[k] >= power[k + 1]]
    peaks.sort(key=lambda k: -power[k])
    out = []
    for k in peaks[:count]:
        a, b, c = np.log(power[k - 1 : k + 2] + 1e-300)
        denom = a - 2.0 * b + c
        shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
        out.append(float(np.clip(w[k] + shift * (w[1] - w[0]), band[0], band[1])))
    return out or [0.5 * (band[0] + band[1])]


def spectral_peaks(t: np.ndarray, Y: np.ndarray, w_r_band, w_c_band) -> tuple[float, float]:
    """Strongest spectral peak [rad/s] in each band (``spectral_candidates``)."""
    return spectral_candidates(t, Y, w_r_band, 1)[0], spectral_candidates(t, Y, w_c_band, 1)[0]


# -- paper mode: eq. (5) over all parameters --------------------------------------------------
def paper_lm_fit(
    t: np.ndarray, Y: np.ndarray, w0: tuple[float, float], model: HeartModelParams, max_iterations: int = 200
) -> FitResult:
    """Eq. (5) with D the Jacobian of F over x = [w_r, w_c, coefficients of x, y, z], zero start."""
    L, n_axes = Y.shape
    p = model.n_linear
    x = np.zeros(2 + n_axes * p)
    x[:2] = w0
    y = Y.ravel(order='F')

    def evaluate(x):
        A, dA_r, dA_c = design_matrix(t, x[0], x[1], model, with_derivatives=True)
        C = x[2:].reshape(n_axes, p).T  # (p, axes)
        F = (A @ C).ravel(order='F')
        D = np.zeros((L * n_axes, x.shape[0]))
        D[:, 0] = (dA_r @ C).ravel(order='F')
        D[:, 1] = (dA_c @ C).ravel(order='F')
        for axis in range(n_axes):
            D[axis * L : (axis + 1) * L, 2 + axis * p : 2 + (axis + 1) * p] = A
        return y - F, D

    r, D = evaluate(x)
    cost = float(r @ r)
    lam = None
    converged = False
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - reported
        DtD = D.T @ D
        g = D.T @ r
        if lam is None:
            lam = 1e-3 * float(np.max(np.diag(DtD)))
        improved = False
        for _ in range(30):
            step = np.linalg.solve(DtD + lam * np.eye(x.shape[0]), g)  # eq. (5)
            trial = x + step
            r_t, D_t = evaluate(trial)
            cost_t = float(r_t @ r_t)
            if math.isfinite(cost_t) and cost_t < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            converged = True
            break
        rel = (cost - cost_t) / max(cost, 1e-300)
        x, r, D, cost = trial, r_t, D_t, cost_t
        lam = lam / 10.0
        if rel < 1e-12:
            converged = True
            break
    n = r.shape[0]
    sigma2 = cost / max(n - x.shape[0], 1)
    try:
        cov = np.linalg.inv(D.T @ D) * sigma2
        std = np.sqrt(np.maximum(np.diag(cov)[:2], 0.0))
    except np.linalg.LinAlgError:
        std = np.array([math.inf, math.inf])
    return FitResult(
        float(x[0]), float(x[1]), float(std[0]), float(std[1]), math.sqrt(cost / n), iterations, converged
    )


# -- the estimator ----------------------------------------------------------------------------
class FrequencyEstimator:
    """Buffer POI samples and estimate (w_r, w_c) at cycle boundaries (module docstring).

    ``add_samples(stamps_ns, positions)`` takes strictly increasing int64 stamps [ns] and finite
    positions (n, 3) [m] (``ValueError`` otherwise: the node filters and counts bad samples
    first); ``estimate(boundary_ns)`` fits the samples with stamp <= boundary_ns. Boundaries must
    not decrease.
    """

    def __init__(self, params: FrequencyEstimatorParams | None = None) -> None:
        self.params = params if params is not None else FrequencyEstimatorParams()
        self._model = self.params.model
        self._window_ns = int(round(self.params.window_s * NS_PER_S))
        self._max_window_ns = max(self._window_ns, int(round(self.params.max_window_s * NS_PER_S)))
        self._min_span_ns = int(round(self.params.min_window_s * NS_PER_S))
        self._chunks_t: list[np.ndarray] = []
        self._chunks_p: list[np.ndarray] = []
        self._stamps = np.zeros(0, dtype=np.int64)
        self._positions = np.zeros((0, 3))
        self._last_stamp: int | None = None
        self._last_boundary: int | None = None
        # last good value and the boundary it was fitted at, per frequency
        self._good: list[float | None] = [None, None]
        self._good_ns: list[int | None] = [None, None]
        self._initial: list[float] = [self.params.w_r_init, self.params.w_c_init]
        self.fits = 0

    # -- samples ------------------------------------------------------------------------------
    def add_samples(self, stamps_ns: np.ndarray, positions: np.ndarray) -> None:
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        pos = np.asarray(positions, dtype=float).reshape(-1, 3)
        if stamps.shape[0] != pos.shape[0]:
            raise ValueError(f'add_samples: {stamps.shape[0]} stamps but {pos.shape[0]} positions')
        if stamps.shape[0] == 0:
            return
        if not np.all(np.isfinite(pos)):
            raise ValueError('add_samples: non-finite position (filter and count them before the core)')
        if np.any(np.diff(stamps) <= 0) or (self._last_stamp is not None and stamps[0] <= self._last_stamp):
            raise ValueError('add_samples: stamps must be strictly increasing')
        self._chunks_t.append(stamps)
        self._chunks_p.append(pos)
        self._last_stamp = int(stamps[-1])

    def _consolidate(self) -> None:
        if self._chunks_t:
            self._stamps = np.concatenate([self._stamps, *self._chunks_t])
            self._positions = np.concatenate([self._positions, *self._chunks_p])
            self._chunks_t.clear()
            self._chunks_p.clear()

    def window_ns(self) -> int:
        """Length of the next fit's window [ns].

        paper: ``window_s``. varpro: ``window_periods`` breathing periods of the last good w_r,
        clipped to [window_s, max_window_s]; before any good w_r, everything up to max_window_s.
        """
        if self.params.mode == 'paper':
            return self._window_ns
        if self._good[0] is None:
            return self._max_window_ns
        wanted = int(round(self.params.window_periods * 2.0 * math.pi / self._good[0] * NS_PER_S))
        return min(max(wanted, self._window_ns), self._max_window_ns)

    # -- estimate -----------------------------------------------------------------------------
    def estimate(self, boundary_ns: int) -> FrequencyEstimate:
        boundary_ns = int(boundary_ns)
        if self._last_boundary is not None and boundary_ns < self._last_boundary:
            raise ValueError(
                f'estimate: boundary {boundary_ns} ns precedes the previous one {self._last_boundary} ns'
            )
        self._last_boundary = boundary_ns
        self._consolidate()
        keep = self._stamps > boundary_ns - self._max_window_ns
        self._stamps = self._stamps[keep]  # older samples are never needed again
        self._positions = self._positions[keep]
        first = int(np.searchsorted(self._stamps, boundary_ns - self.window_ns(), side='right'))
        last = int(np.searchsorted(self._stamps, boundary_ns, side='right'))
        stamps = self._stamps[first:last]
        Y = self._positions[first:last]
        n_in = last - first
        span_ns = int(stamps[-1] - stamps[0]) if n_in >= 2 else 0
        extra = {'window_s': span_ns * 1e-9, 'n_samples': float(n_in)}
        if span_ns < self._min_span_ns * 0.98 or n_in < 4 * self._model.n_linear:
            return self._publishable(boundary_ns, None, math.nan, extra)
        clock = time.perf_counter() if self.params.report_fit_time else 0.0
        if self.params.mode == 'paper':
            t = (stamps - stamps[0]) * 1e-9
            fit = paper_lm_fit(
                t, Y, (self.params.w_r_init, self.params.w_c_init), self._model, self.params.max_iterations
            )
            accepted = [
                self._plausible(0, fit.w_r, None, boundary_ns),
                self._plausible(1, fit.w_c, None, boundary_ns),
            ]
        else:
            fit, accepted = self._varpro_estimate(stamps, Y, boundary_ns)
        self.fits += 1
        extra.update(
            iterations=float(fit.iterations),
            w_r_std=fit.w_r_std,
            w_c_std=fit.w_c_std,
            converged=float(fit.converged),
        )
        if self.params.report_fit_time:
            extra['fit_time_s'] = time.perf_counter() - clock
        values = (fit.w_r, fit.w_c)
        for i in range(2):
            if accepted[i]:
                self._good[i] = values[i]
                self._good_ns[i] = boundary_ns
        return self._publishable(boundary_ns, accepted, fit.residual, extra, values)

    def _plausible(
        self, i: int, w: float, std: float | None, boundary_ns: int, span_s: float = math.inf
    ) -> bool:
        """Gate of frequency i (0 = w_r, 1 = w_c); ``std`` None = paper mode (band check only)."""
        band = (self.params.w_r_band, self.params.w_c_band)[i]
        if not (math.isfinite(w) and band[0] <= w <= band[1]):
            return False
        if std is not None:
            if i == 0 and span_s * w / (2.0 * math.pi) < self.params.min_window_periods:
                return False
            max_std = (self.params.max_w_r_std, self.params.max_w_c_std)[i]
            if not (math.isfinite(std) and std <= max_std):
                return False
            if self._good[i] is not None:
                cycles = max((boundary_ns - self._good_ns[i]) / (self.params.cycle_s * NS_PER_S), 1.0)
                max_jump = (self.params.max_w_r_jump, self.params.max_w_c_jump)[i] * cycles
                if abs(w - self._good[i]) > max_jump:
                    return False
        return True

    def _start(self, t: np.ndarray, Y: np.ndarray) -> tuple[float, float]:
        """Warm start from the last good values; a frequency without one starts from its initial
        value, or (none given) from the best pair of a coarse search: w_r on a grid over its band,
        w_c among the strongest spectral peaks in its band."""
        candidates = []
        for i, band in enumerate((self.params.w_r_band, self.params.w_c_band)):
            if self._good[i] is not None:
                candidates.append([self._good[i]])
            elif not math.isnan(self._initial[i]):
                candidates.append([self._initial[i]])
            elif i == 0:
                candidates.append(list(np.linspace(band[0], band[1], 35)))
            else:
                candidates.append(spectral_candidates(t, Y, band, 3))
        if len(candidates[0]) == 1 and len(candidates[1]) == 1:
            return candidates[0][0], candidates[1][0]
        best = min(
            (
                (projected_cost(t, Y, w_r, w_c, self._model), w_r, w_c)
                for w_c in candidates[1]
                for w_r in candidates[0]
            ),
            key=lambda item: item[0],
        )
        for i in range(2):
            if self._good[i] is None and math.isnan(self._initial[i]):
                self._initial[i] = float(best[1 + i])
        return float(best[1]), float(best[2])

    def _varpro_estimate(self, stamps: np.ndarray, Y: np.ndarray, boundary_ns: int):
        centre_ns = (int(stamps[0]) + int(stamps[-1])) // 2
        t = (stamps - centre_ns) * 1e-9
        start = self._start(t, Y)
        fit = varpro_fit(t, Y, start, self._model, (True, True), self.params.max_iterations)
        span_s = (int(stamps[-1]) - int(stamps[0])) * 1e-9
        ok = [
            self._plausible(0, fit.w_r, fit.w_r_std, boundary_ns, span_s),
            self._plausible(1, fit.w_c, fit.w_c_std, boundary_ns, span_s),
        ]
        if ok[0] != ok[1]:
            # Refit the acceptable frequency with the rejected one fixed at its held/initial value.
            bad = 0 if not ok[0] else 1
            good = 1 - bad
            w0 = [fit.w_r, fit.w_c]
            w0[bad] = self._good[bad] if self._good[bad] is not None else start[bad]
            refit = varpro_fit(t, Y, tuple(w0), self._model, (bad != 0, bad != 1), self.params.max_iterations)
            w_good = (refit.w_r, refit.w_c)[good]
            std_good = (refit.w_r_std, refit.w_c_std)[good]
            ok = [False, False]
            ok[good] = self._plausible(good, w_good, std_good, boundary_ns, span_s)
            values = [math.nan, math.nan]
            values[good] = w_good
            stds = [fit.w_r_std, fit.w_c_std]
            stds[good] = std_good
            fit = FitResult(
                values[0],
                values[1],
                stds[0],
                stds[1],
                refit.residual,
                fit.iterations + refit.iterations,
                refit.converged,
            )
        return fit, ok

    def _publishable(
        self, boundary_ns: int, accepted, residual: float, extra: dict, values=(math.nan, math.nan)
    ) -> FrequencyEstimate:
        w = [math.nan, math.nan]
        status = ['unavailable', 'unavailable']
        for i in range(2):
            if accepted is not None and accepted[i]:
                w[i], status[i] = values[i], 'fitted'
            elif self._good[i] is not None:
                w[i], status[i] = self._good[i], 'held'
            elif not math.isnan(self._initial[i]):
                w[i], status[i] = self._initial[i], 'initial'
        if 'unavailable' in status:
            overall = 'unavailable'
        elif 'initial' in status:
            overall = 'initial'
        elif 'held' in status:
            overall = 'held'
        else:
            overall = 'ok'
        return FrequencyEstimate(
            stamp_ns=boundary_ns,
            w_r=float(w[0]),
            w_c=float(w[1]),
            residual=float(residual),
            status=overall,
            w_r_status=status[0],
            w_c_status=status[1],
            extra=extra,
        )
