"""The gain side of the harmonic observer (eq. 43): which oscillators run, their gain design for
the measured sensor interval, and the Kalman start (a mixin of ``HarmonicObserver``, which holds
the state; split out to keep each module readable).

* Frequencies: an estimate the policy accepts (``frequency_selection``) rebuilds S and G; the
  oscillator states carry over, so the reference stays continuous. Oscillators left out --
  coinciding ones (closer than ``min_separation``: merged, states added), those above
  ``nyquist_margin`` of the sensor's Nyquist frequency (``wide_nyquist_margin`` in the wide model
  that ``margin_selection`` chooses when it predicts the samples better), the respiratory and
  coupled ones without breathing -- fold into the oscillator they coincide with, or their
  position into the constant.
* Sensor interval: the median of the last ``INTERVAL_WINDOW`` intervals; a change of more than
  ``INTERVAL_TOLERANCE`` redesigns everything (the Nyquist exclusion too).
* Gains: ``observer_design.design_gains`` (Kalman or modal, checked, failures counted and fallen
  back). With the Kalman design oscillators that join (the first design, breathing found) start
  from the prior variance ``observer_prior_variance`` and the gain follows the Riccati recursion
  down to the steady state (``observer_design.TransientKalman``), one step per sample.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Callable
from dataclasses import replace
import math

import numpy as np

from tracking_common_pkg.core.timing import ns_to_seconds, seconds_to_ns
from tracking_common_pkg.core.types import FrequencyEstimate

from .adaptive_bandwidth import DesignArgs, InnovationColour
from .exosystem import StackedFlow, active_oscillators, harmonic_frequencies
from .frequency_selection import FrequencyChoice, Rejection, select_frequencies
from .observer_design import DesignError, TransientKalman, design_gains, nyquist_mask
from .regulator_params import RegulatorParams

#: The sensor interval is the median of this many recent intervals; a change of more than
#: INTERVAL_TOLERANCE (relative) from the designed one redesigns the gain.
INTERVAL_WINDOW = 32
INTERVAL_TOLERANCE = 0.1
#: The drift's bandwidth is at most this times the harmonics' decay rate (``_drift_bandwidth``).
DRIFT_MAX_RATIO = 4.0
#: ``apply_estimate(restart=True)``: a relative change of w_c beyond this restarts the Kalman start.
RESTART_JUMP = 0.05


class ObserverGains:
    """Frequencies, Nyquist exclusion, gain design and Kalman start of ``HarmonicObserver``."""

    params: RegulatorParams
    _count: Callable[..., None]
    _reanchor: Callable[[int], None]
    _restack: Callable[[], None]
    _correction_gain_sums: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray] | None]
    _gain_sums: tuple[np.ndarray, np.ndarray] | None
    _gain_order: np.ndarray
    _exact: bool
    _pos: np.ndarray
    _vel: np.ndarray
    _corr_pos: np.ndarray
    _corr_vel: np.ndarray
    _decay: float
    _hold_ns: int
    _start_ramp: Callable[[int, float, float], None]
    _colour: InnovationColour | None
    _kalman_start: Callable[[np.ndarray], type[TransientKalman]]
    _note_design: Callable[[DesignArgs], None]
    designs: int

    def _init_gains(self, n: int) -> None:
        """Gain-side state for N = ``n`` oscillators; designs the first gain (configured hint)."""
        #: True once an estimate's w_r (w_c) was used: never the configured hint
        self.w_r_from_data = self.w_c_from_data = False
        self._intervals: deque[int] = deque(maxlen=INTERVAL_WINDOW)
        self._sorted_intervals: list[int] = []  # the same intervals in order (the median's)
        self._median_interval: float | None = None  # ``sample_interval``, until the next interval
        self._last_seen_ns: int | None = None
        self._design_interval: float | None = None
        self._mask_interval: float | None = None  # the interval the active set was built for
        self.excluded = np.zeros(n, dtype=bool)  # left out: too close to the Nyquist frequency
        self._breathing_left_out = False  # respiratory and coupled harmonics left to the drift (slow sensor)
        #: the wide model (``set_wide_margin``), chosen by the samples (``margin_selection``)
        self.wide_margin = False
        #: engagement 'observer': False until an estimate supports w_c (the drift alone runs)
        self.harmonics_on = self.params.engagement != 'observer'
        #: the configured frequencies were confirmed by the data (``OutputRegulator``)
        self.hint_confirmed = False
        self._choice = FrequencyChoice(self.params.initial_w_r, self.params.initial_w_c)
        self._g_pos, self._g_vel = np.zeros(n + 1), np.zeros(n)
        self._designed_active = np.zeros(n, dtype=bool)
        self._transient: TransientKalman | None = None
        #: (``_active``, its indices) for ``_transient_gains`` (asked at every sample)
        self._active_index: tuple[np.ndarray | None, np.ndarray] = (None, np.zeros(0, dtype=np.intp))
        self._set_frequencies(self._choice)

    @property
    def w_r(self) -> float:
        """The respiratory fundamental in use [rad/s] (0.0 when the respiratory oscillators are out)."""
        return self._choice.w_r

    @property
    def w_c(self) -> float:
        return self._choice.w_c

    @property
    def designed_for_interval(self) -> bool:
        """True once the gain was designed for a measured sensor interval."""
        return self._design_interval is not None

    @property
    def sample_interval(self) -> float | None:
        """Median of the recent sensor intervals [s] (None before two samples)."""
        if self._median_interval is None and self._intervals:
            self._median_interval = ns_to_seconds(_median_ns(self._sorted_intervals))
        return self._median_interval

    def _note_interval(self, stamp_ns: int) -> None:
        """Track the sensor interval; redesign the gain when it moved away from the designed one."""
        last = self._last_seen_ns
        if last is not None and stamp_ns <= last:
            return
        self._last_seen_ns = stamp_ns
        if last is None:
            return
        intervals, ordered = self._intervals, self._sorted_intervals
        if len(intervals) == INTERVAL_WINDOW:  # the oldest leaves the window
            del ordered[bisect.bisect_left(ordered, intervals[0])]
        intervals.append(stamp_ns - last)
        bisect.insort(ordered, stamp_ns - last)
        self._median_interval = None
        if len(self._intervals) % 8:
            return
        interval = self.sample_interval
        designed = self._design_interval
        if designed is None and interval is not None and self.params.observer_design == 'kalman':
            self._set_frequencies(self._choice)  # the first design that knows the interval
        elif (
            designed is not None
            and interval is not None
            and abs(interval - designed) > INTERVAL_TOLERANCE * designed
        ):
            self._count(
                'sample_interval_changes',
                f'sensor interval now {interval * 1e3:.2f} ms (designed for {designed * 1e3:.2f} ms): '
                'observer redesigned',
            )
            self._set_frequencies(self._choice)

    def drift_only(self) -> None:
        """Engagement 'auto' on a slow sensor, before w_c is known: leave the harmonics (running on
        the configured hint) out -- their positions fold into the constant -- so the drift alone
        follows the POI until an estimate supports w_c."""
        if self.harmonics_on and not self.w_c_from_data:
            self.harmonics_on = False
            self._set_frequencies(self._choice)

    # -- frequencies ----------------------------------------------------------------------
    def apply_estimate(self, estimate: FrequencyEstimate, t_ns: int, restart: bool = False) -> bool:
        """New fundamentals from an estimate the policy accepts (``frequency_selection``; else
        counted and ignored: returns False). ``restart`` (the owner is not engaged yet): if w_c moves
        by more than RESTART_JUMP (relative), the states were fitted to the wrong model, so every
        state starts again from the prior variance (the Kalman start)."""
        confirmed = self.w_r_from_data or self.hint_confirmed
        current = self._choice if confirmed else replace(self._choice, respiratory=False)
        choice = select_frequencies(estimate, self.params, current)
        if isinstance(choice, Rejection):
            self._count(choice.counter, choice.message)
            return False
        if not confirmed and self._hint_agrees(choice):
            self.hint_confirmed = True
            self._count(
                'hint_confirmations',
                f'estimate t_b={estimate.stamp_ns} ns fits w_c={choice.w_c:.4f} rad/s within '
                f'{self.params.hint_w_c_tolerance:g} of initial_w_c={self.params.initial_w_c:.4f}: '
                f'initial_w_r={self.params.initial_w_r:.4f} rad/s used until w_r is fitted',
            )
            if self.params.hint_decay_rate > 0.0:
                self._start_ramp(t_ns, self.params.hint_decay_rate, self.params.hint_settling_time)
            hint = FrequencyChoice(self.params.initial_w_r, self.params.initial_w_c)
            choice = select_frequencies(estimate, self.params, hint)
            assert not isinstance(choice, Rejection)  # the same checks on w_c passed above
        self._reanchor(t_ns)
        if not choice.respiratory:
            self._count('cardiac_only_estimates')
        if restart and abs(choice.w_c - self._choice.w_c) > RESTART_JUMP * self._choice.w_c:
            self._designed_active[:] = False
        self.w_r_from_data = choice.respiratory
        self.w_c_from_data = True
        self.harmonics_on = True
        self._set_frequencies(choice)
        self._count('estimates_applied')
        return True

    def _hint_agrees(self, choice: FrequencyChoice) -> bool:
        """Engagement 'data', ``hint_w_c_tolerance`` > 0: True when a cardiac-only choice (breathing
        not reported absent) fits w_c within that fraction of the configured initial_w_c."""
        p = self.params
        if p.engagement == 'initial' or p.hint_w_c_tolerance <= 0.0 or choice.respiratory or choice.absent:
            return False
        if not p.initial_w_r < choice.w_c:
            return False
        return abs(choice.w_c - p.initial_w_c) <= p.hint_w_c_tolerance * p.initial_w_c

    def _set_frequencies(self, choice: FrequencyChoice) -> None:
        """Rebuild S and G for new fundamentals; states carry over. Oscillators left out -- merged
        (coinciding), above ``nyquist_margin`` of the Nyquist frequency, respiratory and coupled
        ones without breathing, all before engagement -- fold into the one they coincide with
        (states added, exact for equal frequencies) or into the constant (position kept)."""
        exo = self.params.exosystem
        w_r = choice.w_r if choice.respiratory else 0.0
        omegas = harmonic_frequencies(w_r, choice.w_c, exo)
        if self.params.has_drift:
            omegas = np.append(omegas, self.params.drift_frequency)
        allowed = np.ones(omegas.shape[0], dtype=bool)
        if not self.harmonics_on:
            allowed[: exo.n_harmonics] = False
        coupled_end = exo.n_base_harmonics
        interval = self.sample_interval
        self._mask_interval = interval
        # a slow sensor leaves a claimed breathing to the drift (breathing_harmonics_min_rate)
        to_drift = choice.respiratory and self._slow_sensor(interval)
        if not choice.respiratory or to_drift:
            allowed[: exo.n_respiratory] = False
            allowed[exo.n_respiratory + exo.n_cardiac : coupled_end] = False
        # the cardiac harmonics of a heart without breathing (the wide model: of any heart whose
        # breathing no harmonic models)
        if not (choice.absent or (self.wide_margin and (not choice.respiratory or to_drift))):
            allowed[coupled_end : exo.n_harmonics] = False
        if to_drift and not self._breathing_left_out:
            assert interval is not None  # _slow_sensor: a measured interval
            self._count(
                'respiratory_exclusions',
                f'sensor at {1.0 / interval:.1f} Hz (below breathing_harmonics_min_rate '
                f'{self.params.breathing_harmonics_min_rate:g} Hz): w_r = {choice.w_r:.4f} rad/s '
                + ('claimed' if self.w_r_from_data else 'configured (initial_w_r)')
                + ', its respiratory and coupled harmonics left out; the drift oscillator '
                'follows the breathing',
            )
        self._breathing_left_out = to_drift
        excluded = np.zeros(omegas.shape[0], dtype=bool)
        if interval is not None:
            excluded = allowed & ~nyquist_mask(omegas, interval, self._nyquist_margin())
            allowed &= ~excluded
        if interval is not None and np.any(excluded != self.excluded) and excluded.any():
            labels = self._labels()
            self._count(
                'nyquist_exclusions',
                f'sensor interval {interval * 1e3:.2f} ms (Nyquist {math.pi / interval:.1f} rad/s): left out '
                + ', '.join(f'{labels[i]} = {omegas[i]:.2f}' for i in np.flatnonzero(excluded)),
            )
        self.excluded = excluded
        active = np.zeros(omegas.shape[0], dtype=bool)
        idx = np.flatnonzero(allowed)
        harmonic = idx[idx < exo.n_harmonics]  # the drift (last, if any) is never merged
        active[harmonic] = active_oscillators(omegas[harmonic], exo.min_separation)
        active[idx[idx >= exo.n_harmonics]] = True
        merged = allowed & ~active
        if merged.any():
            labels = self._labels()
            self._count(
                'merged_oscillators',
                f'w_r={w_r:.4f}, w_c={choice.w_c:.4f} rad/s make oscillators coincide (closer than '
                f'{exo.min_separation} rad/s to another or to 0): merged '
                + ', '.join(f'{labels[i]} = {omegas[i]:.4f}' for i in np.flatnonzero(merged)),
            )
        self._choice = choice
        self._omegas_raw = omegas
        self._apply_active(active)

    def set_wide_margin(self, wide: bool, t_ns: int) -> None:
        """From t_ns on, the wide model (True: the oscillators up to ``wide_nyquist_margin`` of the
        Nyquist frequency; while no respiratory harmonics run, the cardiac harmonics up to
        ``n_cardiac_without_breathing`` too) or the default one (``nyquist_margin``): the choice of
        ``margin_selection``."""
        if wide != self.wide_margin:
            self.wide_margin = wide
            self._reanchor(t_ns)
            self._set_frequencies(self._choice)

    def margins_differ(self) -> bool:
        """True when an oscillator lies between ``nyquist_margin`` and ``wide_nyquist_margin`` of
        the Nyquist frequency (the wide model may then run other oscillators)."""
        interval = self.sample_interval
        if interval is None or not self.harmonics_on:
            return False
        p, omegas = self.params, self._omegas_raw
        wide = nyquist_mask(omegas, interval, p.wide_nyquist_margin)
        return bool(np.any(wide & ~nyquist_mask(omegas, interval, p.nyquist_margin)))

    def _nyquist_margin(self) -> float:
        return self.params.wide_nyquist_margin if self.wide_margin else self.params.nyquist_margin

    def _slow_sensor(self, interval: float | None) -> bool:
        """True when the breathing is left to the drift: a measured sensor interval longer than
        1 / breathing_harmonics_min_rate, with the drift oscillator (``has_drift``)."""
        p = self.params
        return (
            p.has_drift
            and interval is not None
            and p.breathing_harmonics_min_rate > 0.0
            and interval * p.breathing_harmonics_min_rate > 1.0
        )

    def _labels(self) -> list[str]:
        labels = list(self.params.exosystem.labels())
        return [*labels, 'drift'] if self.params.has_drift else labels

    def _drift_bandwidth(self) -> float | None:
        """The drift oscillator's bandwidth [1/s] for the current frequencies (None: no drift)."""
        p = self.params
        if not p.has_drift:
            return None
        if not self.harmonics_on:  # engagement 'observer' before w_c: the drift is the POI follower
            return p.drift_acquisition_decay_rate
        rate = p.drift_breathing_decay_rate if self._choice.respiratory else p.drift_decay_rate
        # A drift much faster than the harmonics takes over what they should learn: the slowest
        # error mode then barely decays (design check fails at decay 0.5 1/s with a 20 1/s drift).
        return min(rate, DRIFT_MAX_RATIO * self._decay)

    def _apply_active(self, active: np.ndarray) -> None:
        """Fold the states of inactive oscillators (module docstring) and design G for ``active``."""
        omegas, sep = self._omegas_raw, self.params.exosystem.min_separation
        for i in np.flatnonzero(~active):
            partner = _partner(omegas, active, i, sep)
            if partner is None:
                self._pos[0] += self._pos[1 + i]
            else:
                self._pos[1 + partner] += self._pos[1 + i]
                self._vel[partner] += self._vel[i]
            self._pos[1 + i] = 0.0
            self._vel[i] = 0.0
            self._corr_pos[1 + i] = 0.0
            self._corr_vel[i] = 0.0
        self._active = active
        self._omegas = np.where(active, omegas, 1.0)  # inactive: zero state, any frequency is exact
        self._flows: dict[float, StackedFlow] = {}  # HarmonicObserver._flow's memo
        self._design_gains()

    def _design_gains(self) -> None:
        """G_0 for the active oscillators, the sensor interval and the decay rate (``observer_design.
        design_gains``: Kalman or modal, checked; failures fall back, counted)."""
        p = self.params
        interval = self.sample_interval
        if interval != self._mask_interval:  # the Nyquist exclusion must be for this interval
            self._set_frequencies(self._choice)
            return
        decay = self._decay
        self.designs += 1
        try:
            design = design_gains(
                p.observer_design,
                self._omegas_raw,
                self._active,
                interval,
                decay,
                p.max_noise_gain,
                p.observer_frequency_exponent,
                self._drift_bandwidth(),
            )
        except DesignError as exc:  # not even the constant: keep the previous gain
            self._count('observer_design_failures', f'observer design failed, previous gain kept: {exc}')
            return
        if design.failures:
            self._count('observer_design_fallbacks', '; '.join(design.failures))
        if design.constant_only and self._active.any():
            self._active = np.zeros_like(self._active)
            self._apply_active(self._active)  # folds the states, designs the constant alone
            return
        self._design_interval = interval
        if p.observer_design == 'kalman' and interval is not None:
            # The design holds each correction for one interval: the next sample re-anchors the
            # state exactly there; until it is processed the correction goes on (no kink in the
            # reference), but at most 1.5 intervals (or max_correction_interval) in a dropout.
            self._hold_ns = seconds_to_ns(max(1.5 * interval, p.max_correction_interval))
            self._start_transient(interval, design.decay_rate)
            if self._colour is not None:
                self._note_design(self._design_args_for(interval, design.decay_rate))
        self._designed_active = self._active.copy()
        self._steady = (design.g_pos, design.g_vel)
        if self._transient is not None:
            self._set_gains(*self._transient_gains())
        else:
            self._set_gains(design.g_pos, design.g_vel)

    def _set_gains(
        self, g_pos: np.ndarray, g_vel: np.ndarray, gain_sums: tuple[np.ndarray, np.ndarray] | None = None
    ) -> None:
        """Use the gain (g_pos, g_vel); ``gain_sums``: its partial sums in ``_gain_order`` when the
        caller has them (``_transient_gains``), else computed here (the exact model only)."""
        self._g_pos, self._g_vel = g_pos, g_vel
        if gain_sums is None:
            gain_sums = self._correction_gain_sums(g_pos, g_vel)
        self._gain_sums = gain_sums if self._exact else None
        self._restack()

    # -- Kalman start ---------------------------------------------------------------------
    def _start_transient(self, interval: float, decay: float) -> None:
        """Oscillators that joined (not in the last design) start from the prior variance; a
        running transient with the same oscillators continues from its covariance."""
        idx = np.flatnonzero(self._active)
        joined = self._active & ~self._designed_active
        running = self._transient
        if running is not None and np.array_equal(self._active, self._designed_active):
            p0 = running.p
        elif joined.any():
            m = idx.size
            p0 = np.zeros(2 * m + 1)
            new = joined[idx]
            if self.params.has_drift and self._active[-1]:
                # the drift held what the joining harmonics will hold: it is uncertain again too
                new[-1] = True
            p0[1 : m + 1][new] = p0[m + 1 :][new] = self.params.observer_prior_variance
            if not self._designed_active.any():  # a fresh start: the constant too
                p0[0] = self.params.observer_prior_variance
        else:
            self._transient = None
            return
        omegas, interval, decay, exponent, drift = self._design_args_for(interval, decay)
        self._transient = self._kalman_start(p0)(omegas, interval, decay, p0, exponent, drift_bandwidth=drift)

    def _design_args_for(self, interval: float, decay: float) -> DesignArgs:
        """What ``_start_transient`` designs for: active frequencies, interval, decay, exponent, drift."""
        drift = self._drift_bandwidth()
        if drift is not None:
            drift = drift * decay / self._decay if self._active[-1] else None
        omegas = self._omegas_raw[np.flatnonzero(self._active)]
        return omegas, interval, decay, self.params.observer_frequency_exponent, drift

    def _transient_gains(self) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """The Kalman start's held gain for the next sample (zero for inactive oscillators) and its
        partial sums in ``_gain_order``, in one compiled call (``_set_gains``' arguments)."""
        assert self._transient is not None
        active, idx = self._active_index
        if active is not self._active:  # ``_active`` is replaced, never changed in place
            idx = np.flatnonzero(self._active)
            self._active_index = (self._active, idx)
        g_pos, g_vel, pos_sums, vel_sums = self._transient.gain_and_sums(
            idx, self._active.size, self._gain_order
        )
        return g_pos, g_vel, (pos_sums, vel_sums)

    def _advance_transient(self) -> None:
        """One Riccati step after a sample; at the steady state the checked design takes over."""
        assert self._transient is not None
        if self._transient.advance():
            self._transient = None
            self._set_gains(*self._steady)
        else:
            self._set_gains(*self._transient_gains())


def _median_ns(ordered: list[int]) -> int:
    """int(np.median(intervals)) [ns] of the intervals in ``ordered`` (sorted), the same number
    without numpy's per-call overhead (asked at every sample once the window is full): the middle
    one, or the mean of the two middle ones in float64 as np.median takes it, truncated."""
    half = len(ordered) // 2
    if len(ordered) % 2:
        return int(float(ordered[half]))
    return int((float(ordered[half - 1]) + float(ordered[half])) / 2.0)


def _partner(omegas: np.ndarray, active: np.ndarray, i: int | np.integer, sep: float) -> int | None:
    for j in np.flatnonzero(active):
        if abs(omegas[i] - omegas[j]) < sep:
            return int(j)
    return None


__all__ = ['DRIFT_MAX_RATIO', 'INTERVAL_TOLERANCE', 'INTERVAL_WINDOW', 'RESTART_JUMP', 'ObserverGains']
