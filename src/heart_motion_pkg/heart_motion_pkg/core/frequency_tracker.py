"""The ``varpro`` mode's per-cycle logic: find both fundamentals in the data, track them, and say
honestly when breathing cannot be measured yet (``unavailable``) or is not there (``absent``).

At each boundary t_b, on the buffered samples (up to ``max_window_s``), block-averaged to at
least ``fit_rate_hz`` (``block_average``; every model sinusoid stays below 0.8 of the Nyquist
frequency of the fitted samples, ``FitModel.limited``):

1. w_c start: the last good w_c (or ``w_c_init`` with ``start`` 'given'), else -- no value yet,
   or ``max_held_cycles`` rejections in a row -- ``spectral_start.fundamental`` on the last
   ``acquisition_window_s`` (harmonic sum of the velocity spectrum, sub-harmonic test, refined
   below the FFT bin). Its fit may move at most one cycle's jump from that start.
2. Breathing ``absent``: the last ``absence_window_s`` are watched (``slow_share``); w_c is fitted
   by the cardiac-only model; breathing is searched for again once the share exceeds twice
   ``absent_slow_share``.
3. Otherwise w_r start: the last good w_r; while w_r is not claimed, or after ``max_held_cycles``
   rejections, a search (``respiratory_candidates`` of what the cardiac-only model leaves and the
   last fit's candidate, compared by projected cost, sub-harmonic test). One joint fit (both
   free) on ``claim_breaths`` breaths (claim, uniform weights) or ``window_periods`` breaths
   weighted u^``recent_weight_power`` towards t_b (tracking), at least ``heart_periods`` beats:
   **w_r is never claimed before the window spans ``claim_breaths`` breaths of it**. It is
   accepted if its harmonics explain ``min_breathing_share`` of the non-cardiac motion
   (``breathing_share``), the last ``window_s`` still hold slow motion, it is no sub-harmonic and
   passes the gate. w_c is then fitted on ``heart_periods`` beats with that w_r fixed.
4. A w_r not accepted: ``absent`` if the last ``absence_window_s`` hold no slow motion, else
   rejected (``held`` while tracked, ``unavailable`` while not claimed).

Per frequency the result is ``fitted`` (accepted now), ``held`` (rejected, last good value, at
most ``max_held_cycles`` cycles in a row: then it is searched for again and, if not found,
``unavailable`` and claimed anew), ``initial`` (start 'given', before the data confirms it),
``unavailable`` (NaN) or, for w_r, ``absent`` (published as 0.0). Nothing is published from a
band edge or a guess.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .frequency_estimator_params import FrequencyEstimatorParams
from .frequency_fits import (
    FitModel,
    FitResult,
    block_average,
    harmonic_amplitudes,
    linear_fit,
    projected_cost,
    varpro_fit,
)
from .frequency_gate import ABSENT, FITTED, FrequencyGate
from .heart_model import fast_design_matrix
from .spectral_start import SUBHARMONIC_ODD_SHARE, fundamental, respiratory_candidates

TWO_PI = 2.0 * math.pi
#: Fraction of the Nyquist frequency of the fitted samples below which every model sinusoid stays.
NYQUIST_MARGIN = 0.8
#: A window shorter than this fraction of the wanted span counts as the span (sample spacing).
SPAN_TOLERANCE = 0.98
#: Degree of the polynomials (1..d, ``frequency_fits.slow_basis``) that hold the breathing in a
#: w_c fit while breathing is neither found nor absent (before w_r is claimed, or after it was
#: lost). Without them the breathing biases w_c and inflates its standard error past the gate.
SLOW_DEGREE = 4


@dataclass(frozen=True)
class TrackerOutput:
    """One cycle: published (w_r, w_c) [rad/s], their statuses, RMS residual [m], extras."""

    w_r: float
    w_c: float
    w_r_status: str
    w_c_status: str
    residual: float
    extra: dict


class _Window:
    """The fitted samples: times t [s] relative to t_b (<= 0), positions Y (n, 3) [m]."""

    def __init__(self, t: np.ndarray, Y: np.ndarray) -> None:
        self.t, self.Y = t, Y

    @property
    def span(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.shape[0] >= 2 else 0.0

    def last(self, seconds: float) -> _Window:
        first = int(np.searchsorted(self.t, self.t[-1] - seconds * (1.0 + 1e-9), side='left'))
        return _Window(self.t[first:], self.Y[first:])

    def centred(self) -> tuple[np.ndarray, np.ndarray]:
        """(t - mean t, Y): centred times keep ``fast_design_matrix`` accurate."""
        return self.t - float(np.mean(self.t)), self.Y


def subharmonic(t: np.ndarray, Y: np.ndarray, w_r: float, w_c: float, model: FitModel) -> bool:
    """True if w_r is a sub-harmonic of the breathing: its odd harmonics 1, 3, ... carry less than
    ``SUBHARMONIC_ODD_SHARE`` of the fitted amplitude of its even ones."""
    if model.n_r < 2:
        return False
    C, _ = linear_fit(t, Y, w_r, w_c, model)
    amp = harmonic_amplitudes(C, model)[: model.n_r]
    return bool(float(np.sum(amp[0::2])) < SUBHARMONIC_ODD_SHARE * float(np.sum(amp[1::2])))


def slow_share(win: _Window, w_c: float, cardiac: FitModel, fs: float) -> float:
    """Share of the motion's variance that is slower than the heart: the motion the cardiac-only
    model at w_c leaves, averaged over one cardiac period (which removes every harmonic of w_c
    and most noise), over the variance of the motion. Model-free about breathing: it sees a
    breath that stops half-way as well as a periodic one (measured: 0.65-0.77 with breathing in
    the suite, 0.001 on the phantom and in apnoea once the window holds no breath)."""
    t, Y = win.centred()
    n = t.shape[0]
    length = int(round(TWO_PI / w_c * fs))
    if n < 2 * length + 2 or length < 1:
        return math.nan
    C, _ = linear_fit(t, Y, 0.0, w_c, cardiac)
    if not np.all(np.isfinite(C)):
        return math.nan
    R = Y - fast_design_matrix(t, 0.0, w_c, cardiac) @ C
    csum = np.cumsum(np.vstack([np.zeros((1, Y.shape[1])), R]), axis=0)
    slow = (csum[length:] - csum[:-length]) / length
    slow -= slow.mean(axis=0)
    total = float(np.sum((Y - Y.mean(axis=0)) ** 2)) / n
    return float(np.sum(slow * slow)) / slow.shape[0] / total if total > 0.0 else 0.0


def breathing_share(win: _Window, w_r: float, w_c: float, model: FitModel) -> float:
    """Share of the motion left by the cardiac-only model that the respiratory harmonics at w_r
    explain: 1 - cost(cardiac + respiratory) / cost(cardiac). Respiratory harmonics within
    0.3 w_c of a cardiac harmonic are left out (they would explain beat-to-beat variation), and so
    are the coupled terms; 0 if nothing remains."""
    if not (math.isfinite(w_r) and math.isfinite(w_c) and w_r > 0.0):
        return 0.0
    n_r = min(model.n_r, int((0.7 * w_c) // w_r))
    if n_r < 1:
        return 0.0
    t, Y = win.centred()
    _, cost_cardiac = linear_fit(t, Y, 0.0, w_c, model.cardiac_only)
    _, cost = linear_fit(t, Y, w_r, w_c, FitModel(n_r, model.n_c, 0))
    if not (math.isfinite(cost) and math.isfinite(cost_cardiac)) or cost_cardiac <= 0.0:
        return 0.0
    return max(0.0, 1.0 - cost / cost_cardiac)


class VarproTracker:
    """State of the ``varpro`` mode between cycles (module docstring)."""

    def __init__(self, params: FrequencyEstimatorParams, gates: tuple[FrequencyGate, FrequencyGate]) -> None:
        self.params = params
        self.gates = gates
        self.absent = False  #: breathing found absent (w_r published 0.0, status 'absent')
        self.candidate: float | None = None  #: unclaimed w_r of the last search (models only)
        self._full = FitModel(params.n_r, params.n_c, params.n_h)
        self._fs = math.nan  # rate of the fitted (block-averaged) samples [Hz]

    # -- helpers ------------------------------------------------------------------------------
    def _window(self, periods: float, w: float) -> float:
        p = self.params
        return min(max(periods * TWO_PI / w, p.window_s), p.max_window_s)

    def _search_w_r(self, win: _Window, w_c: float, w_max: float) -> float | None:
        """Breathing fundamental in ``win`` at w_c: the harmonic-sum maxima of what the cardiac-only
        model leaves (a strong 2 w_r adds to its fundamental's score) and the last fit's candidate,
        compared by the projected cost of eq. (2), then the sub-harmonic test on the fitted
        amplitudes (odd harmonics weaker than ``SUBHARMONIC_ODD_SHARE`` of the even ones:
        doubled). Halves are not tried: a w_r / 2 model fits every harmonic of w_r and more, so
        its cost is lower although it is wrong. None if nothing is found."""
        p = self.params
        if win.span < p.min_window_s * SPAN_TOLERANCE:
            return None
        t, Y = win.centred()
        cardiac = self._full.cardiac_only.limited(0.0, w_c, w_max)
        A = fast_design_matrix(t, 0.0, w_c, cardiac)
        C, _ = linear_fit(t, Y, 0.0, w_c, cardiac)
        if not np.all(np.isfinite(C)):
            return None
        peaks = respiratory_candidates(t, Y - A @ C, p.w_r_band, p.n_r, 0.7 * w_c)
        lo, hi = p.w_r_band
        previous = [self.candidate] if self.candidate is not None else []
        tried = sorted({round(w, 9) for w in peaks + previous if lo <= w <= hi})
        if not tried:
            return None
        model = self._full.limited(hi, w_c, w_max)
        w_r = min(tried, key=lambda w: projected_cost(t, Y, w, w_c, model))
        while 2.0 * w_r <= hi and subharmonic(t, Y, w_r, w_c, model):
            w_r *= 2.0
        return w_r

    def _absence(self, data: _Window, w_c: float, w_max: float, fs: float) -> tuple[bool, float]:
        """(no breathing in the last ``absence_window_s``, the window's ``slow_share``): absent if
        it spans ``absence_window_s`` and less than ``absent_slow_share`` of its motion is slow."""
        p = self.params
        win = data.last(p.absence_window_s)
        share = slow_share(win, w_c, self._full.cardiac_only.limited(0.0, w_c, w_max), fs)
        return win.span >= p.absence_window_s * SPAN_TOLERANCE and share < p.absent_slow_share, share

    def _recent_weights(self, win: _Window) -> np.ndarray:
        """Weights u^p of a tracking fit, u = 0 at the window's start .. 1 at its end,
        p = ``recent_weight_power``: two breaths of data (well conditioned) with less lag than
        one (p = 4: the weighted centroid is a fifth of the window before t_b)."""
        u = (win.t - win.t[0]) / max(win.span, 1e-12)
        return u**self.params.recent_weight_power

    def _cardiac(
        self, data: _Window, w_c0: float, w_max: float, w_r: float | None = None
    ) -> tuple[_Window, FitResult]:
        """w_c fit on ``heart_periods`` beats (uniform weights), w_r fixed (None: cardiac-only;
        while breathing is neither found nor absent, with ``SLOW_DEGREE`` polynomials for it)."""
        win = data.last(self._window(self.params.heart_periods, w_c0))
        slow = 0
        if w_r is None:
            model = self._full.cardiac_only.limited(0.0, w_c0, w_max)
            slow = 0 if self.absent else SLOW_DEGREE
        else:
            model = self._full.limited(w_r, w_c0, w_max)
        start = (w_r if w_r is not None else 1.0, w_c0)
        fit = varpro_fit(
            *win.centred(), start, model, (False, True), self.params.max_iterations, slow_degree=slow
        )
        return win, fit

    # -- one cycle ----------------------------------------------------------------------------
    def update(self, t: np.ndarray, Y: np.ndarray, boundary_ns: int) -> TrackerOutput:
        """Estimate at ``boundary_ns`` from samples at times ``t`` [s] relative to it (<= 0)."""
        p = self.params
        gate_r, gate_c = self.gates
        fs = (t.shape[0] - 1) / max(float(t[-1] - t[0]), 1e-12)
        factor = max(1, int(fs // p.fit_rate_hz))
        data = _Window(*block_average(t, Y, factor))
        self._fs = fs / factor
        w_max = NYQUIST_MARGIN * math.pi * self._fs
        extra: dict[str, float] = {'decimation': float(factor)}

        # w_c start: the last good (or given) value, else the harmonic-sum search
        searched_c = gate_c.known() is None or gate_c.rejections >= p.max_held_cycles
        w_c0 = gate_c.known()
        if searched_c:
            acq = data.last(p.acquisition_window_s)
            w_c0 = fundamental(*acq.centred(), p.w_c_band, p.n_c, w_max)
        if w_c0 is None:
            gate_c.forget()
            return self._unfitted(data, extra)

        # w_r start: absent -> look for breathing again; else the last good / given / candidate
        # value, else the search
        if self.absent:
            _, share = self._absence(data, w_c0, w_max, self._fs)
            extra['slow_share'] = share
            if not share >= 2.0 * p.absent_slow_share:  # hysteresis: twice the share to return
                return self._without_breathing(data, w_c0, w_max, searched_c, boundary_ns, extra)
            self.absent, self.candidate = False, None  # breathing again: search and claim it anew
        claiming = gate_r.good is None
        searched_r = claiming or gate_r.rejections >= p.max_held_cycles
        w_r0 = gate_r.good
        if searched_r:
            found = self._search_w_r(data, w_c0, w_max)
            w_r0 = found if found is not None else self.candidate
            w_r0 = w_r0 if w_r0 is not None else gate_r.initial
        if w_r0 is None:
            return self._without_breathing(data, w_c0, w_max, searched_c, boundary_ns, extra)

        # one joint fit: two breaths and heart_periods beats (tracking: weighted towards t_b)
        periods = p.claim_breaths if searched_r else p.window_periods
        span = max(periods * TWO_PI / w_r0, p.heart_periods * TWO_PI / w_c0)
        win = data.last(min(max(span, p.window_s), p.max_window_s))
        if win.span < p.min_window_s * SPAN_TOLERANCE:
            return self._unfitted(data, extra)
        model = self._full.limited(w_r0, w_c0, w_max)
        weights = None if searched_r else self._recent_weights(win)
        fit = varpro_fit(*win.centred(), (w_r0, w_c0), model, (True, True), p.max_iterations, weights)
        share = breathing_share(win, fit.w_r, fit.w_c, self._full)
        extra.update(w_r_window_s=win.span, w_r_std=fit.w_r_std, breathing_share=share)
        if weights is not None:
            extra['weight_centroid_s'] = float(np.sum(weights * win.t) / np.sum(weights))
        need = p.claim_breaths if searched_r else p.min_window_periods
        finite = math.isfinite(fit.w_r)
        measurable = finite and win.span * fit.w_r / TWO_PI >= need * SPAN_TOLERANCE
        if share >= p.min_breathing_share:
            half = finite and subharmonic(*win.centred(), fit.w_r, fit.w_c, model)
            # breathing must still be there at the end of the window (a stopped breath in a long
            # window is not a rate): slow motion in the last window_s
            recent = slow_share(
                data.last(p.window_s), w_c0, self._full.cardiac_only.limited(0.0, w_c0, w_max), self._fs
            )
            ok_r = (
                measurable
                and not half
                and recent >= 2.0 * p.absent_slow_share
                and gate_r.plausible(fit.w_r, fit.w_r_std, boundary_ns, check_jump=not searched_r)
            )
            # w_c on a few beats with this w_r fixed (the joint window is two breaths long)
            w_c_start = fit.w_c if abs(fit.w_c - w_c0) <= gate_c.max_jump else w_c0
            win_c, fit_c = self._cardiac(data, w_c_start, w_max, fit.w_r if finite else w_r0)
            w_c, w_c_status = self._gate_c(fit_c, w_c0, searched_c, boundary_ns, extra, win_c)
            if ok_r:
                gate_r.accept(fit.w_r, boundary_ns)
                return TrackerOutput(fit.w_r, w_c, FITTED, w_c_status, fit_c.residual, extra)
            w = 2.0 * fit.w_r if half else fit.w_r
            if finite and p.w_r_band[0] <= w <= p.w_r_band[1]:
                self.candidate = w
        # w_r not accepted: absent if the recent data holds no breathing, else rejected
        absent, extra['slow_share'] = self._absence(data, w_c0, w_max, self._fs)
        if absent or share < p.min_breathing_share:
            if absent:
                self.absent, self.candidate = True, None
                gate_r.forget()
            out = self._without_breathing(data, w_c0, w_max, searched_c, boundary_ns, extra, check=False)
            w_c, w_c_status, residual = out.w_c, out.w_c_status, out.residual
        else:
            residual = fit_c.residual
        if self.absent:
            return TrackerOutput(0.0, w_c, ABSENT, w_c_status, residual, extra)
        w_r, w_r_status = _settle(gate_r, False, math.nan, boundary_ns, searched_r, measurable or not finite)
        return TrackerOutput(w_r, w_c, w_r_status, w_c_status, residual, extra)

    def _gate_c(
        self, fit: FitResult, w_c0: float, searched: bool, boundary_ns: int, extra: dict, win: _Window
    ):
        gate = self.gates[1]
        ok = gate.plausible(fit.w_c, fit.w_c_std, boundary_ns, jump_from=w_c0 if searched else None)
        if ok and gate.good is None and win.span < self.params.window_s * SPAN_TOLERANCE:
            # a claim from a short window (the first seconds): only a well-determined one
            ok = fit.w_c_std <= self.params.short_window_max_w_c_std
        extra.update(
            window_s=win.span,
            n_samples=float(win.t.shape[0]),
            w_c_std=fit.w_c_std,
            iterations=float(fit.iterations),
            converged=float(fit.converged),
        )
        return _settle(gate, ok, fit.w_c, boundary_ns, searched, True)

    def _without_breathing(
        self,
        data: _Window,
        w_c0: float,
        w_max: float,
        searched_c: bool,
        boundary_ns: int,
        extra: dict,
        check: bool = True,
    ) -> TrackerOutput:
        """w_c by the cardiac-only model; w_r absent, or not found (unavailable / initial /
        held); ``check``: test for absence first when w_r has no good value."""
        win, fit = self._cardiac(data, w_c0, w_max)
        w_c, w_c_status = self._gate_c(fit, w_c0, searched_c, boundary_ns, extra, win)
        if self.absent:
            return TrackerOutput(0.0, w_c, ABSENT, w_c_status, fit.residual, extra)
        w_r, w_r_status = self.gates[0].published(False, math.nan)
        if check and self.gates[0].good is None:
            absent, extra['slow_share'] = self._absence(data, w_c0, w_max, self._fs)
            if absent:
                self.absent, self.candidate = True, None
                self.gates[0].forget()
                return TrackerOutput(0.0, w_c, ABSENT, w_c_status, fit.residual, extra)
        return TrackerOutput(w_r, w_c, w_r_status, w_c_status, fit.residual, extra)

    def _unfitted(self, data: _Window, extra: dict) -> TrackerOutput:
        extra.update(window_s=data.span, n_samples=float(data.t.shape[0]))
        r = self.gates[0].published(False, math.nan) if not self.absent else (0.0, ABSENT)
        c = self.gates[1].published(False, math.nan)
        return TrackerOutput(r[0], c[0], r[1], c[1], math.nan, extra)


def _settle(gate: FrequencyGate, ok: bool, w: float, boundary_ns: int, searched: bool, counted: bool):
    """Accept or reject ``w``: (published value, status). A failed search for a held frequency
    forgets it (``unavailable``: lost, claimed again from scratch); a rejection of a tracked value
    that the data could decide (``counted``) counts towards the next search (``held``)."""
    if ok:
        gate.accept(w, boundary_ns)
        return w, FITTED
    if searched and gate.good is not None:
        gate.forget()  # held max_held_cycles, and the search did not find it again: lost
    elif counted and gate.good is not None:
        gate.rejections += 1
    return gate.published(False, w)


__all__ = ['TrackerOutput', 'VarproTracker', 'breathing_share']
