"""Adaptive observer bandwidth (issue 9, beat-to-beat variation): the Kalman observer's process
noise raised while its innovations show motion the model does not follow, relaxed when they are
white again (a mixin of ``HarmonicObserver``, off unless ``adaptive_bandwidth_max`` > 1).

The steady-state observer is designed for one process noise (``observer_decay_rate``): a
compromise between a regular heart (a slow observer passes less sensor noise to the reference and
the torque) and an irregular one (heart-rate variability, an ectopic beat: the model must be fitted
again within a beat). Here the noise follows the data:

* ``InnovationColour``: the observer's one-sample prediction errors e_k (its miss of each sample,
  Cartesian), exponentially weighted over ``adaptive_time_constant``: the total power E|e_k|^2 and
  the lag-one product E[e_k . e_(k-1)]. The innovations of a filter whose model holds are white
  (sensor noise, isolated outliers: no lag-one product); motion the model does not follow (a phase
  that slips, a beat out of time) is smooth from one sample to the next and shows in both.
  ``ratio`` = max(lag-one, 0) / (total - lag-one), correlated over white power: scale-free (no
  noise level to configure) and blind to isolated outliers.
* The bandwidth factor s: its target sqrt(ratio / adaptive_bandwidth_ratio) within [1, s_max] is
  taken at once when it rises, approached over ``adaptive_relax_time`` when it falls.
* ``AdaptiveKalman``: the Kalman start's Riccati recursion (``TransientKalman``) with the process
  noise times s^2 at each step (= the design for decay s d and drift bandwidth sqrt(s) b). For s
  within [1, s_max] the covariance stays between the steady states of s = 1 and s = s_max (the
  Riccati map is monotone in P and in the noise), so every gain is a Kalman gain of a noise model
  within the checked range: the design at s_max is checked (``check_design``; on failure s_max is
  halved in the log, down to 1 = off) once per design, before its first use. Once s is back at 1
  and P at the steady state, the steady checked gain takes over again (as after a Kalman start).
"""

from __future__ import annotations

from collections.abc import Callable
import math

import numpy as np

from tracking_common_pkg.core.timing import ns_to_seconds
from tracking_common_pkg.core.types import Vector3

from .observer_design import (
    DESIGN_ATTEMPTS,
    DesignError,
    TransientKalman,
    check_design,
    kalman_gain,
)
from .regulator_params import RegulatorParams

#: s closer to 1 than this is taken as 1 (the episode may end once P is back at the steady state).
SCALE_TOLERANCE = 0.01


class InnovationColour:
    """Correlated and white power of a vector sequence e_k, exponentially weighted over
    ``time_constant`` [s] (module docstring)."""

    def __init__(self, time_constant: float) -> None:
        self.time_constant = time_constant
        self.total = 0.0
        self.lag_one = 0.0
        self._last: tuple[float, float, float] | None = None
        self.last_ns = 0

    @property
    def started(self) -> bool:
        return self._last is not None

    def add(self, stamp_ns: int, e: Vector3) -> None:
        """The innovation e (3 numbers) of the sample at stamp_ns; its products summed in order,
        as numpy's three-element dot does (Python floats: every sample comes through here)."""
        e1, e2, e3 = e
        last = self._last
        if last is not None and stamp_ns > self.last_ns:
            weight = min(ns_to_seconds(stamp_ns - self.last_ns) / self.time_constant, 1.0)
            l1, l2, l3 = last
            self.total += weight * ((e1 * e1 + e2 * e2 + e3 * e3) - self.total)
            self.lag_one += weight * ((e1 * l1 + e2 * l2 + e3 * l3) - self.lag_one)
        self._last = (e1, e2, e3)
        self.last_ns = stamp_ns

    @property
    def ratio(self) -> float:
        """Correlated over white power (0 for white innovations)."""
        white = self.total - self.lag_one
        if self.lag_one <= 0.0 or white <= 0.0:
            return 0.0
        return self.lag_one / white

    def reset(self) -> None:
        self.total = self.lag_one = 0.0
        self._last = None


class AdaptiveKalman(TransientKalman):
    """``TransientKalman`` whose process noise is multiplied by ``scale``^2 (>= 1) at each step;
    ``advance`` reports the steady state only once ``scale`` is 1 again.

    A start from a prior (oscillators joining) first settles as the plain Kalman start does: its
    end is when P is within a tolerance of the design's steady state relative to P's largest
    entry, the drift's velocity variance, so until then the drift's noise is not scaled (scaled,
    it held the start open and its prior of 100 noise variances played out: measured, a 0.93 N m
    torque spike when the breathing joined on tachycardia); at that end P is set to the steady
    state (the plain start hands over to the steady gain there) and the scaled recursion goes on."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.scale = 1.0
        p0 = args[3] if len(args) > 3 else kwargs['p0']
        #: False while a prior is settling (a start from oscillators joining)
        self.settled = p0.ndim == 2 or not np.any(p0)
        self._all_states = self._noise_mask
        self._settling_mask = np.ones_like(self._noise)
        if kwargs.get('drift_bandwidth') is not None:
            self._settling_mask[-1] = 0.0  # the drift's velocity (the last state)

    def advance(self) -> bool:
        # the step's process noise: noise (1 + (s^2 - 1) mask), every state once settled
        self._noise_factor = self.scale * self.scale - 1.0
        self._noise_mask = self._all_states if self.settled else self._settling_mask
        steady = super().advance()
        if steady and not self.settled:
            self.settled = True
            self.p = self.p_inf.copy()
            self._ell = self._filter_gain()
        return steady and self.scale == 1.0


#: (active frequencies, interval, decay rate, frequency exponent, drift bandwidth or None)
DesignArgs = tuple[np.ndarray, float, float, float, float | None]


class AdaptiveBandwidth:
    """The adaptive bandwidth of ``HarmonicObserver`` (module docstring)."""

    params: RegulatorParams
    _count: Callable[..., None]
    _transient: TransientKalman | None
    designs: int

    def _init_adaptive(self) -> None:
        p = self.params
        on = p.observer_design == 'kalman' and p.adaptive_bandwidth_max > 1.0
        self._colour = InnovationColour(p.adaptive_time_constant) if on else None
        #: the bandwidth factor s (1 = the steady design)
        self.bandwidth_scale = 1.0
        self._design_args: DesignArgs | None = None
        self._scale_limit: float | None = None  # s_max checked for the current design
        #: ``designs`` when the feed began the current sample (a design since: this sample's)
        self._designs_at_sample = 0

    def _kalman_start(self, p0: np.ndarray) -> type[TransientKalman]:
        """The class of a Kalman start from ``p0``: adaptive when the bandwidth adapts."""
        return TransientKalman if self._colour is None else AdaptiveKalman

    def _note_design(self, args: DesignArgs) -> None:
        """A new steady Kalman design (what an episode from the steady state starts from); none
        for a sensor slower than adaptive_min_rate."""
        self._design_args = args if args[1] * self.params.adaptive_min_rate <= 1.0 else None
        self._scale_limit = None

    def _adapt(self, stamp_ns: int, innovation: Vector3) -> None:
        """After the correction of the sample at stamp_ns (its ``innovation`` y - Q w_hat, as the
        observer computed it): update the colour, the factor s and the Kalman start's noise scale
        (starting one if needed)."""
        colour = self._colour
        assert colour is not None
        dt = ns_to_seconds(stamp_ns - colour.last_ns) if colour.started else 0.0
        colour.add(stamp_ns, innovation)
        p = self.params
        limit = p.adaptive_bandwidth_max
        target = min(max(math.sqrt(colour.ratio / p.adaptive_bandwidth_ratio), 1.0), limit)
        # up to the target at once, down toward it over adaptive_relax_time
        s = target + max(self.bandwidth_scale - target, 0.0) * math.exp(-dt / p.adaptive_relax_time)
        if s - 1.0 < SCALE_TOLERANCE:
            s = 1.0
        self.bandwidth_scale = s
        if self.designs != self._designs_at_sample and self._scale_limit is None:
            # One design per sample: s_max's check (a design, 5-7 ms) waits for the next sample
            # when this one brought a design (the first design for the measured interval: the
            # two had made a 15-17 ms step, which a wall-clock robot spends on the held torque).
            return
        transient = self._transient
        if transient is None:
            if s == 1.0 or self._design_args is None:
                return
            s_max = self._checked_limit()
            if s_max <= 1.0:
                return
            omegas, interval, decay, exponent, drift = self._design_args
            transient = AdaptiveKalman(
                omegas, interval, decay, np.zeros(2 * omegas.shape[0] + 1), exponent, drift_bandwidth=drift
            )
            self._transient = transient
            self._count('adaptive_bandwidth_episodes')
        if isinstance(transient, AdaptiveKalman):
            transient.scale = min(s, self._checked_limit())

    def _checked_limit(self) -> float:
        """s_max for the current design: adaptive_bandwidth_max, or less where the design at
        s_max fails its check (halved in the log, DESIGN_ATTEMPTS times; 1 = no adaptation)."""
        if self._scale_limit is not None:
            return self._scale_limit
        args = self._design_args
        p = self.params
        limit = 1.0
        if args is not None and args[0].shape[0]:
            self.designs += 1
            omegas, interval, decay, exponent, drift = args
            s = p.adaptive_bandwidth_max
            for _ in range(DESIGN_ATTEMPTS):
                try:
                    scaled_drift = None if drift is None else drift * math.sqrt(s)
                    g_pos, g_vel = kalman_gain(omegas, interval, decay * s, exponent, scaled_drift)
                    check_design(
                        omegas, g_pos, g_vel, interval, p.max_noise_gain, estimate_constant=drift is None
                    )
                    limit = s
                    break
                except DesignError as exc:
                    self._count(
                        'observer_design_fallbacks', f'adaptive bandwidth x{s:.3g} failed its check: {exc}'
                    )
                    s = math.sqrt(s)
        self._scale_limit = limit
        return limit


__all__ = ['SCALE_TOLERANCE', 'AdaptiveBandwidth', 'AdaptiveKalman', 'InnovationColour']
