"""Once-per-cycle estimation of the respiratory and cardiac frequencies (paper eq. 5).

Two modes (``FrequencyEstimatorParams.mode``, presets in ``frequency_estimator_params``):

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
    inside by least squares (``frequency_fits``). Warm-started from the last good frequencies; the
    first fit starts from the given initial frequencies (``start`` 'given') or from the best pair
    of a coarse search (``spectral_start``). Each frequency is gated on its own
    (``frequency_gate``); a rejected one is held at its last good value while the other is
    refitted with it fixed, so one frequency is never frozen because the other was rejected.

Statuses (docs/architecture.md): per frequency ``fitted`` | ``held`` | ``initial`` |
``unavailable``; overall ``unavailable`` if a frequency is NaN, else ``initial`` if one is still
its initial guess, else ``held`` if one is held, else ``ok``.

Everything is a pure function of the samples and the boundaries: no decision depends on the
wall clock (``fit_time_s`` is reported in ``extra`` only when ``report_fit_time`` is set).
"""

from __future__ import annotations

import math
import time

import numpy as np

from tracking_common_pkg.core import FrequencyEstimate
from tracking_common_pkg.core.timing import NS_PER_S

from .frequency_estimator_params import FrequencyEstimatorParams
from .frequency_fits import FitResult, paper_lm_fit, varpro_fit
from .frequency_gate import HELD, INITIAL, UNAVAILABLE, FrequencyGate
from .spectral_start import search_start


# -- the estimator ----------------------------------------------------------------------------
class FrequencyEstimator:
    """Buffer POI samples and estimate (w_r, w_c) at cycle boundaries (module docstring).

    ``add_samples(stamps_ns, positions)`` takes strictly increasing int64 stamps [ns] and finite
    positions (n, 3) [m] (``ValueError`` otherwise: the node filters and counts bad samples
    first); ``estimate(boundary_ns)`` fits the samples with stamp <= boundary_ns. Boundaries must
    not decrease.
    """

    def __init__(self, params: FrequencyEstimatorParams | None = None) -> None:
        self.params = p = params if params is not None else FrequencyEstimatorParams()
        self._model = p.model
        self._window_ns = int(round(p.window_s * NS_PER_S))
        self._max_window_ns = max(self._window_ns, int(round(p.max_window_s * NS_PER_S)))
        self._min_span_ns = int(round(p.min_window_s * NS_PER_S))
        self._chunks_t: list[np.ndarray] = []
        self._chunks_p: list[np.ndarray] = []
        self._stamps = np.zeros(0, dtype=np.int64)
        self._positions = np.zeros((0, 3))
        self._last_stamp: int | None = None
        self._last_boundary: int | None = None
        given = p.start == 'given'
        #: one gate per frequency: 0 = w_r, 1 = w_c
        self.gates = (
            FrequencyGate(
                p.w_r_band,
                p.max_w_r_std,
                p.max_w_r_jump,
                p.cycle_s,
                min_window_periods=p.min_window_periods,
                initial=p.w_r_init if given else None,
            ),
            FrequencyGate(
                p.w_c_band, p.max_w_c_std, p.max_w_c_jump, p.cycle_s, initial=p.w_c_init if given else None
            ),
        )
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
        w_r = self.gates[0].good
        if w_r is None:
            return self._max_window_ns
        wanted = int(round(self.params.window_periods * 2.0 * math.pi / w_r * NS_PER_S))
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
            return self._publishable(boundary_ns, (False, False), math.nan, extra)
        clock = time.perf_counter() if self.params.report_fit_time else 0.0
        if self.params.mode == 'paper':
            t = (stamps - stamps[0]) * 1e-9
            fit = paper_lm_fit(
                t, Y, (self.params.w_r_init, self.params.w_c_init), self._model, self.params.max_iterations
            )
            accepted = (
                self.gates[0].plausible(fit.w_r, None, boundary_ns),
                self.gates[1].plausible(fit.w_c, None, boundary_ns),
            )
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
        for gate, ok, w in zip(self.gates, accepted, values, strict=True):
            if ok:
                gate.accept(w, boundary_ns)
        return self._publishable(boundary_ns, accepted, fit.residual, extra, values)

    def _start(self, t: np.ndarray, Y: np.ndarray) -> tuple[float, float]:
        """Warm start from the last good values, else the initial ones, else ``search_start``; a
        searched value becomes the frequency's initial value (published until a good fit)."""
        known = (self.gates[0].known(), self.gates[1].known())
        start = search_start(t, Y, self._model, self.params.w_r_band, self.params.w_c_band, known)
        for gate, value, w in zip(self.gates, known, start, strict=True):
            if value is None:
                gate.initial = w
        return start

    def _varpro_estimate(self, stamps: np.ndarray, Y: np.ndarray, boundary_ns: int):
        centre_ns = (int(stamps[0]) + int(stamps[-1])) // 2
        t = (stamps - centre_ns) * 1e-9
        start = self._start(t, Y)
        fit = varpro_fit(t, Y, start, self._model, (True, True), self.params.max_iterations)
        span_s = (int(stamps[-1]) - int(stamps[0])) * 1e-9
        ok = [
            self.gates[0].plausible(fit.w_r, fit.w_r_std, boundary_ns, span_s),
            self.gates[1].plausible(fit.w_c, fit.w_c_std, boundary_ns, span_s),
        ]
        if ok[0] != ok[1]:
            # Refit the acceptable frequency with the rejected one fixed at its held/initial value.
            bad = 0 if not ok[0] else 1
            good = 1 - bad
            w0 = [fit.w_r, fit.w_c]
            held = self.gates[bad].good
            w0[bad] = held if held is not None else start[bad]
            refit = varpro_fit(
                t, Y, (w0[0], w0[1]), self._model, (bad != 0, bad != 1), self.params.max_iterations
            )
            w_good = (refit.w_r, refit.w_c)[good]
            std_good = (refit.w_r_std, refit.w_c_std)[good]
            ok = [False, False]
            ok[good] = self.gates[good].plausible(w_good, std_good, boundary_ns, span_s)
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
                refit.status,
            )
        return fit, ok

    def _publishable(
        self, boundary_ns: int, accepted, residual: float, extra: dict, values=(math.nan, math.nan)
    ) -> FrequencyEstimate:
        (w_r, w_r_status), (w_c, w_c_status) = (
            gate.published(ok, w) for gate, ok, w in zip(self.gates, accepted, values, strict=True)
        )
        statuses = (w_r_status, w_c_status)
        if UNAVAILABLE in statuses:
            overall = UNAVAILABLE
        elif INITIAL in statuses:
            overall = INITIAL
        elif HELD in statuses:
            overall = HELD
        else:
            overall = 'ok'
        return FrequencyEstimate(
            stamp_ns=boundary_ns,
            w_r=float(w_r),
            w_c=float(w_c),
            residual=float(residual),
            status=overall,
            w_r_status=w_r_status,
            w_c_status=w_c_status,
            extra=extra,
        )
