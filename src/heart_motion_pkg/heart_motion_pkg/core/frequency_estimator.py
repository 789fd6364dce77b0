"""Once-per-cycle estimation of the respiratory and cardiac frequencies (paper eq. 5).

Two modes (``FrequencyEstimatorParams.mode``, presets in ``frequency_estimator_params``):

``paper``
    Section IV.A as written: at each boundary t_b fit eq. (2) on the previous cycle (1 s) by the
    Levenberg-Marquardt iteration of eq. (5), x(n+1) = x(n) + (D^T D + lambda I)^-1 D^T (Y - F(x(n))),
    over all parameters jointly (two shared frequencies, every axis' linear coefficients), started
    from x(0) = [2.146, 12.591, 0, ..., 0] every cycle. A 1 s window holds a third of a breathing
    period, so w_r is poorly identified there; this mode exists to show it.

``varpro`` (default)
    Both fundamentals found in the data and tracked by variable projection (Levenberg-Marquardt
    on the frequencies only, the linear coefficients of all three axes solved inside by least
    squares, ``frequency_fits``): w_c on a window of a few beats, w_r on one breath (two before
    it is first claimed), each gated on its own, searched for again after repeated rejections,
    and w_r reported ``absent`` when the data holds no breathing (``frequency_tracker``).

Statuses (docs/architecture.md): per frequency ``fitted`` | ``held`` | ``initial`` |
``unavailable`` | ``absent`` (w_r only, published 0.0); overall ``unavailable`` if a frequency is
NaN, else ``initial`` if one is still its initial guess, else ``held`` if one is held, else ``ok``
(both fitted, or w_c fitted and w_r absent).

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
from .frequency_fits import paper_lm_fit
from .frequency_gate import HELD, INITIAL, UNAVAILABLE, FrequencyGate
from .frequency_tracker import SLOW_DEGREE, VarproTracker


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
        #: fewer samples than 4 per linear coefficient of the first model fitted are not fitted: the
        #: paper's full eq. (2); varpro's first fit is cardiac-only with the slow polynomial for the
        #: breathing (the full model, 29 coefficients, needs 116 samples: 4.6 s at 25 Hz)
        first_model = p.model.n_linear if p.mode == 'paper' else 1 + 2 * p.model.n_c + SLOW_DEGREE
        self._min_samples = 4 * first_model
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
                p.w_r_band, p.max_w_r_std, p.max_w_r_jump, p.cycle_s, initial=p.w_r_init if given else None
            ),
            FrequencyGate(
                p.w_c_band, p.max_w_c_std, p.max_w_c_jump, p.cycle_s, initial=p.w_c_init if given else None
            ),
        )
        self.fits = 0
        self._tracker = VarproTracker(p, self.gates)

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
        """Length of the data handed to the next fit [ns]: paper ``window_s``; varpro everything up
        to ``max_window_s`` (the tracker picks its windows inside)."""
        return self._window_ns if self.params.mode == 'paper' else self._max_window_ns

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
        if span_ns < self._min_span_ns * 0.98 or n_in < self._min_samples:
            return self._publishable(boundary_ns, (False, False), math.nan, extra)
        clock = time.perf_counter() if self.params.report_fit_time else 0.0
        self.fits += 1
        if self.params.mode != 'paper':
            out = self._tracker.update((stamps - boundary_ns) * 1e-9, Y, boundary_ns)
            extra.update(out.extra)
            if self.params.report_fit_time:
                extra['fit_time_s'] = time.perf_counter() - clock
            return _estimate(
                boundary_ns, (out.w_r, out.w_c), (out.w_r_status, out.w_c_status), out.residual, extra
            )
        t = (stamps - stamps[0]) * 1e-9
        fit = paper_lm_fit(
            t, Y, (self.params.w_r_init, self.params.w_c_init), self._model, self.params.max_iterations
        )
        accepted = (
            self.gates[0].plausible(fit.w_r, None, boundary_ns),
            self.gates[1].plausible(fit.w_c, None, boundary_ns),
        )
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

    def _publishable(
        self, boundary_ns: int, accepted, residual: float, extra: dict, values=(math.nan, math.nan)
    ) -> FrequencyEstimate:
        (w_r, w_r_status), (w_c, w_c_status) = (
            gate.published(ok, w) for gate, ok, w in zip(self.gates, accepted, values, strict=True)
        )
        return _estimate(boundary_ns, (w_r, w_c), (w_r_status, w_c_status), residual, extra)


def _estimate(boundary_ns: int, values, statuses, residual: float, extra: dict) -> FrequencyEstimate:
    """The published estimate; overall status from the per-frequency ones (module docstring)."""
    if UNAVAILABLE in statuses:
        overall = UNAVAILABLE
    elif INITIAL in statuses:
        overall = INITIAL
    elif HELD in statuses:
        overall = HELD
    else:
        overall = 'ok'  # fitted, or w_c fitted and w_r absent
    return FrequencyEstimate(
        stamp_ns=boundary_ns,
        w_r=float(values[0]),
        w_c=float(values[1]),
        residual=float(residual),
        status=overall,
        w_r_status=statuses[0],
        w_c_status=statuses[1],
        extra=extra,
    )
