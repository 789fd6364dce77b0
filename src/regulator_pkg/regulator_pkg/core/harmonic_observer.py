"""Harmonic observer of eq. (43), sampled, and the internal model's output (eqs. 38-40).

z' = phi(z) + G (p^-1(y_s) - R_1 z), driven by each heart sample y_s newly visible.

* State. The exact internal model keeps w_hat = rho^-1(z), so the flow of phi -- conjugate to the
  linear exosystem, eq. (29) -- is evaluated in closed form (``exosystem.propagate``) and the
  correction G e is mapped to w coordinates by d rho^-1 / dz (``internal_model.observer_correction``).
  G = Sigma G_0 C_1 as in the proof of the claim; with the per-axis G_0 = g_0 (x) I_3 and
  Sigma = I (x) C_1^-1 this is G = g_0 (x) I_3 (each joint's error feeds its own oscillators with
  the same gains). The linearised internal model keeps z itself (joint-space oscillators).
* Sampled data. The error of a sample is held until the next one (at most
  ``max_correction_interval``): the sampled-data form of the continuous observer.
* Frequencies. Estimates newly due rebuild S and G; the oscillator states carry over, so the
  reference stays continuous. Oscillators that coincide (closer than ``min_separation``) are
  merged; unusable or implausible estimates keep the previous frequencies (counted, with a
  message). Before the first estimate the configured initial frequencies are used.
* Start-up. The decay rate of G's poles ramps from ``observer_initial_decay_rate`` to
  ``observer_decay_rate`` along a quintic over ``observer_settling_time`` (G redesigned every
  ``RAMP_UPDATE_S``).
* Output. ``sums_at(t)`` propagates the state in closed form from the last sample to t (this
  compensates the sample's age); ``joint_reference_at(t)`` maps it to R_1 z, R_2 z, Phi(z).

Conditions are reported through the ``count(name, message)`` callable the owner passes in.
"""

from __future__ import annotations

from collections.abc import Callable
import math

import numpy as np

from robot_sim_pkg.core.kinematics import (
    KinematicsError,
    forward_kinematics,
    inverse_kinematics,
    joint_motion,
)
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.timing import ns_to_seconds, seconds_to_ns
from tracking_common_pkg.core.types import FloatTriple, FrequencyEstimate, HeartSamples

from .exosystem import active_oscillators, harmonic_frequencies, observer_gain, propagate
from .internal_model import observer_correction
from .quintic_ramp import quintic_ramp
from .regulator_params import RegulatorParams

#: During the observer's start-up ramp its gain is redesigned at most this often [s].
RAMP_UPDATE_S = 0.05

Count = Callable[..., None]
#: (position, velocity, acceleration) as float triples.
Motion = tuple[FloatTriple, FloatTriple, FloatTriple]


class HarmonicObserver:
    """The observer state, its gains and the internal model's output at any time after the first sample.

    Args:
        params: the regulator's parameters (exosystem, internal model, observer fields).
        phantom: the controller's PHANToM model.
        count: ``count(name, message=None)`` records a handled condition (the regulator's counters).
    """

    def __init__(self, params: RegulatorParams, phantom: PhantomParams, count: Count) -> None:
        self.params = params
        self.phantom = phantom
        self._count = count
        self._exact = params.internal_model == 'exact'
        n = params.exosystem.n_harmonics
        # State at the anchor time (exact model: w_hat [m, m/s]; linearised: z [rad, rad/s]).
        self._pos = np.zeros((n + 1, 3))
        self._vel = np.zeros((n, 3))
        self.anchor_ns: int | None = None
        self._last_sample_ns = 0
        self._corr_pos = np.zeros((n + 1, 3))
        self._corr_vel = np.zeros((n, 3))
        self._hold_until_ns = 0
        self._hold_ns = seconds_to_ns(params.max_correction_interval)
        self._stacked = np.zeros((3 * n, 3))
        blocks = np.array(
            [[0, 1, 2], [3, 0, 1], [4, 3, 0]]
        )  # which basis row each block of ``sums_at`` takes
        self._coeff_index = (blocks[:, :, None] * n + np.arange(n)).reshape(3, 3 * n)
        self._decay = (
            params.observer_initial_decay_rate
            if params.observer_settling_time > 0.0
            else params.observer_decay_rate
        )
        self._ramp_start_ns: int | None = None
        self._ramp_next_update_s = 0.0
        self.w_r = params.initial_w_r
        self.w_c = params.initial_w_c
        self._set_frequencies(self.w_r, self.w_c)

    @property
    def started(self) -> bool:
        """True once a heart sample has initialised the state."""
        return self.anchor_ns is not None

    @property
    def omegas(self) -> np.ndarray:
        """Oscillator frequencies in use [rad/s] (merged ones listed but inactive)."""
        return self._omegas_raw.copy()

    @property
    def active(self) -> np.ndarray:
        return self._active.copy()

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """g_0 of G = g_0 (x) I_3: (position rows (N+1,), velocity rows (N,))."""
        return self._g_pos.copy(), self._g_vel.copy()

    # -- samples --------------------------------------------------------------------------
    def feed(self, heart: HeartSamples) -> None:
        """Correct the state with each usable sample (eq. 43); bad ones are counted and skipped."""
        for stamp_ns, y in zip(heart.stamps_ns.tolist(), heart.positions):
            if not all(math.isfinite(v) for v in y.tolist()):
                self._count('non_finite_heart_samples', f'heart sample t={stamp_ns} ns is non-finite: {y}')
                continue
            if self.anchor_ns is not None and stamp_ns <= self._last_sample_ns:
                self._count(
                    'stale_heart_samples',
                    f'heart sample t={stamp_ns} ns is not newer than the last one ({self._last_sample_ns} ns)',
                )
                continue
            try:
                theta_meas = inverse_kinematics(y, self.phantom)
            except KinematicsError as exc:
                self._count(
                    'ik_failures', f'heart sample t={stamp_ns} ns outside the workspace, ignored ({exc})'
                )
                continue
            if self.anchor_ns is None:
                self._initialise(stamp_ns, y, theta_meas)
                self._count('heart_samples_used')
                continue
            self._reanchor(stamp_ns)
            self._last_sample_ns = stamp_ns
            if self._ramp_start_ns is not None:
                self._ramp_decay(ns_to_seconds(stamp_ns - self._ramp_start_ns))
            try:
                corr_pos, corr_vel = self._correction(theta_meas)
            except (KinematicsError, np.linalg.LinAlgError) as exc:
                self._count(
                    'internal_model_failures',
                    f'heart sample t={stamp_ns} ns: observer state outside the workspace ({exc})',
                )
                continue
            self._corr_pos, self._corr_vel = corr_pos, corr_vel
            self._hold_until_ns = stamp_ns + self._hold_ns
            self._restack()
            self._count('heart_samples_used')

    def _initialise(self, stamp_ns: int, y: np.ndarray, theta_meas: np.ndarray) -> None:
        """First sample: the constant w_0 starts at it, every oscillator at rest."""
        self._pos[:] = 0.0
        self._vel[:] = 0.0
        self._pos[0] = y if self._exact else theta_meas
        self.anchor_ns = stamp_ns
        self._last_sample_ns = stamp_ns
        self._hold_until_ns = stamp_ns
        self._restack()
        if self.params.observer_settling_time > 0.0:
            self._ramp_start_ns = stamp_ns

    def _correction(self, theta_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """G (p^-1(y_s) - R_1 z) of eq. (43), G = g_0 (x) I_3, in the state's coordinates
        (exact model: mapped to w by d rho^-1 / dz at the current z)."""
        if self._exact:
            return observer_correction(
                self._pos, self._vel, theta_meas, self._g_pos_sums, self._g_vel_sums, self.phantom
            )
        e_theta = theta_meas - self._pos.sum(axis=0)
        return self._g_pos[:, None] * e_theta, self._g_vel[:, None] * e_theta

    def _ramp_decay(self, elapsed: float) -> None:
        """Start-up, ``elapsed`` [s] after the ramp began: decay rate from observer_initial_decay_rate
        to observer_decay_rate along a quintic ramp over observer_settling_time; G is redesigned
        every RAMP_UPDATE_S."""
        p = self.params
        if elapsed < self._ramp_next_update_s:
            return
        self._ramp_next_update_s = elapsed + RAMP_UPDATE_S
        progress = elapsed / p.observer_settling_time
        if progress >= 1.0:
            self._ramp_start_ns = None
        sig = quintic_ramp(progress)[0]
        self._decay = p.observer_initial_decay_rate + sig * (
            p.observer_decay_rate - p.observer_initial_decay_rate
        )
        self._design_gains()

    # -- propagation ----------------------------------------------------------------------
    def _hold_s(self, t_ns: int, anchor_ns: int) -> float:
        """How long [s] after the anchor the held correction acts, up to t_ns."""
        return min(
            max(ns_to_seconds(self._hold_until_ns - anchor_ns), 0.0),
            ns_to_seconds(t_ns - anchor_ns),
        )

    def _propagated(self, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """State at t_ns >= anchor: eq. (43) with the correction G e of the last sample held
        (until ``max_correction_interval`` after it), then the free flow of the internal model."""
        anchor_ns = self.anchor_ns
        # Callers: _reanchor (checks the anchor) and sums_at (asked only once ``started``).
        assert anchor_ns is not None, 'observer state before the first heart sample'
        dt = ns_to_seconds(t_ns - anchor_ns)
        hold = self._hold_s(t_ns, anchor_ns)
        pos, vel = self._pos, self._vel
        if hold > 0.0:
            pos, vel = propagate(pos, vel, self._omegas, hold, self._corr_pos, self._corr_vel)
        if dt > hold:
            pos, vel = propagate(pos, vel, self._omegas, dt - hold)
        return pos, vel

    def _reanchor(self, t_ns: int) -> None:
        if self.anchor_ns is not None and t_ns > self.anchor_ns:
            self._pos, self._vel = self._propagated(t_ns)
            self.anchor_ns = t_ns
            self._restack()

    def _restack(self) -> None:
        """Cache [w_1..w_N; w_{N+1..2N} + u_w; u_v] for the closed-form sums (``sums_at``)."""
        self._stacked = np.vstack((self._pos[1:], self._vel + self._corr_pos[1:], self._corr_vel))

    # -- frequencies ----------------------------------------------------------------------
    def apply_estimate(self, estimate: FrequencyEstimate, t_ns: int) -> None:
        """New fundamentals from a usable, plausible estimate (else counted and ignored)."""
        if not estimate.usable:
            self._count(
                'unusable_estimates',
                f'estimate t_b={estimate.stamp_ns} ns unusable (status {estimate.status!r}, '
                f'w_r={estimate.w_r!r}, w_c={estimate.w_c!r}); keeping w_r={self.w_r:.4f}, '
                f'w_c={self.w_c:.4f} rad/s',
            )
            return
        if not self.params.frequencies_plausible(estimate.w_r, estimate.w_c):
            self._count(
                'implausible_estimates',
                f'estimate t_b={estimate.stamp_ns} ns implausible (w_r={estimate.w_r!r}, '
                f'w_c={estimate.w_c!r} outside {self.params.w_r_range} / {self.params.w_c_range} or '
                f'w_c <= w_r); keeping w_r={self.w_r:.4f}, w_c={self.w_c:.4f} rad/s',
            )
            return
        self._reanchor(t_ns)
        self._set_frequencies(float(estimate.w_r), float(estimate.w_c))
        self._count('estimates_applied')

    def _set_frequencies(self, w_r: float, w_c: float) -> None:
        """Rebuild S and G for new fundamentals; states carry over, merged oscillators fold into
        the one they coincide with (exact when the frequencies are equal)."""
        exo = self.params.exosystem
        omegas = harmonic_frequencies(w_r, w_c, exo)
        active = active_oscillators(omegas, exo.min_separation)
        if not np.all(active):
            labels = exo.labels()
            merged = [f'{labels[i]} = {omegas[i]:.4f}' for i in np.flatnonzero(~active)]
            self._count(
                'merged_oscillators',
                f'w_r={w_r:.4f}, w_c={w_c:.4f} rad/s make oscillators coincide (closer than '
                f'{exo.min_separation} rad/s to another or to 0): merged {", ".join(merged)}',
            )
            for i in np.flatnonzero(~active):
                partner = _partner(omegas, active, i, exo.min_separation)
                if partner is None:
                    self._pos[0] += self._pos[1 + i]
                else:
                    self._pos[1 + partner] += self._pos[1 + i]
                    self._vel[partner] += self._vel[i]
                self._pos[1 + i] = 0.0
                self._vel[i] = 0.0
                self._corr_pos[1 + i] = 0.0
                self._corr_vel[i] = 0.0
        self.w_r, self.w_c = w_r, w_c
        self._omegas_raw = omegas
        self._active = active
        self._omegas = np.where(active, omegas, 1.0)  # inactive: zero state, any frequency is exact
        om_sq = self._omegas * self._omegas
        self._omega_powers = (om_sq, -self._omegas, -om_sq)
        self._design_gains()

    def _design_gains(self) -> None:
        """G_0 for the current frequencies and decay rate (modal formula, ``observer_gain``)."""
        self._g_pos, self._g_vel = observer_gain(self._omegas_raw, self._decay, self._active)
        self._g_pos_sums = np.cumsum(self._g_pos)
        self._g_vel_sums = np.concatenate(([0.0], np.cumsum(self._g_vel)))
        self._restack()

    # -- output ---------------------------------------------------------------------------
    def sums_at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The internal model's output and its exact time derivatives along the observer
        trajectory at t_ns: exact model (y_ref, dy_ref/dt, d2y_ref/dt2) [m, m/s, m/s^2] with
        y_ref = Q w_hat; linearised (R_1 z and its derivatives) [rad, rad/s, rad/s^2].

        Along eq. (43) d/dt(R_1 z) = R_2 z + R_1 G e: the held correction is part of the
        derivative, so the robot is asked for a motion consistent with its position reference.
        Closed form from the anchor state (w, v) and held correction (u_w, u_v), per oscillator
        with c = cos(Omega dt), s = sin(Omega dt):
            sum w(t)   = w_0 + dt u_w0 + sum [c w + s/Omega (v + u_w) + (1 - c)/Omega^2 u_v]
            d/dt       = u_w0 + sum [-Omega s w + c (v + u_w) + s/Omega u_v]
            d2/dt2     = sum [-Omega^2 c w - Omega s (v + u_w) + c u_v]
        """
        om = self._omegas
        if t_ns > self._hold_until_ns:
            pos, vel = self._propagated(t_ns)  # sensor gap: correction over, free flow (rare)
            return pos.sum(axis=0), vel.sum(axis=0), -(om * om) @ pos[1:]
        anchor_ns = self.anchor_ns
        # The first sample sets the anchor; the owner asks for output only once ``started``.
        assert anchor_ns is not None, 'observer output before the first heart sample'
        dt = ns_to_seconds(t_ns - anchor_ns)
        c = np.cos(om * dt)
        s = np.sin(om * dt)
        om_sq, minus_om, minus_om_sq = self._omega_powers
        basis = np.concatenate((c, s / om, (1.0 - c) / om_sq, minus_om * s, minus_om_sq * c))
        coeff = basis[self._coeff_index]  # rows [c, s/Om, (1-c)/Om^2], [-Om s, c, s/Om], [-Om^2 c, -Om s, c]
        sums = coeff @ self._stacked
        sums[0] += self._pos[0] + dt * self._corr_pos[0]
        sums[1] += self._corr_pos[0]
        return sums[0], sums[1], sums[2]

    def joint_reference_at(self, t_ns: int) -> tuple[Motion, Motion | None]:
        """((theta_ref, dtheta_ref, ddtheta_ref), (y, dy/dt, d2y/dt2)) at t_ns: R_1 z, R_2 z,
        Phi(z) of eqs. (38)-(40), and (exact model only, else None) the POI estimate Q w_hat with
        its derivatives, as float triples.

        Raises ``KinematicsError`` if the exact model's Q w_hat is outside the workspace."""
        position, velocity, acceleration = self.sums_at(t_ns)
        sums = (tuple(position.tolist()), tuple(velocity.tolist()), tuple(acceleration.tolist()))
        if self._exact:
            return joint_motion(*sums, self.phantom), sums
        return sums, None

    def reference_at(self, t_ns: int) -> np.ndarray:
        """The controller's estimate of the POI at t_ns [m] (Q w_hat, or p(R_1 z) when linearised)."""
        position_sum = self.sums_at(t_ns)[0]
        if self._exact:
            return position_sum.copy()
        return forward_kinematics(position_sum, self.phantom)


def _partner(omegas: np.ndarray, active: np.ndarray, i: int | np.integer, sep: float) -> int | None:
    for j in np.flatnonzero(active):
        if abs(omegas[i] - omegas[j]) < sep:
            return int(j)
    return None


__all__ = ['RAMP_UPDATE_S', 'HarmonicObserver']
