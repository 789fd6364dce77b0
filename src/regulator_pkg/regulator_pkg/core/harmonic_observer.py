"""Harmonic observer of eq. (43), sampled, and the internal model's output (eqs. 38-40).

z' = phi(z) + G (p^-1(y_s) - R_1 z), driven by each heart sample y_s newly visible.

* State. The exact internal model keeps w_hat = rho^-1(z), so the flow of phi -- conjugate to the
  linear exosystem, eq. (29) -- is evaluated in closed form (``exosystem.propagate``) and the
  correction G e is mapped to w coordinates by d rho^-1 / dz (``internal_model.observer_correction``).
  G = Sigma G_0 C_1 as in the proof of the claim; with the per-axis G_0 = g_0 (x) I_3 and
  Sigma = I (x) C_1^-1 this is G = g_0 (x) I_3 (each joint's error feeds its own oscillators with
  the same gains). The linearised internal model keeps z itself (joint-space oscillators).
* Sampled data. The error of a sample is held until the next one (at most
  ``max_correction_interval``; Kalman design: at least 1.5 sensor intervals), and the next sample
  re-anchors the state at its stamp: with the Kalman gain g = F^-1 A L this is exactly the
  discrete-time filter at the samples, and the internal model runs on in closed form between them.
* Frequencies, sensor interval, gain design, Kalman start: ``observer_gains.ObserverGains``.
* Start-up ramp (modal design): the decay rate of G's poles ramps from
  ``observer_initial_decay_rate`` to ``observer_decay_rate`` along a quintic over
  ``observer_settling_time`` (G redesigned every ``RAMP_UPDATE_S``).
* Output. ``sums_at(t)`` propagates the state in closed form from the last sample to t (this
  compensates the sample's age); ``joint_reference_at(t)`` maps it to R_1 z, R_2 z, Phi(z).

Conditions are reported through the ``count(name, message)`` callable the owner passes in.
"""

from __future__ import annotations

from collections.abc import Callable
import math

import numpy as np

from robot_sim_pkg.core import robot_kernels
from robot_sim_pkg.core.kinematics import (
    KinematicsError,
    forward_kinematics,
    inverse_kinematics_values,
    joint_motion,
)
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.timing import ns_to_seconds, seconds_to_ns
from tracking_common_pkg.core.types import FloatTriple, HeartSamples

from . import harmonic_kernels
from .adaptive_bandwidth import AdaptiveBandwidth
from .engagement import SCORE_TIME_CONSTANT, PredictionScore
from .exosystem import StackedFlow, propagate_stacked, stacked_flow
from .harmonic_kernels import gain_partial_sums, harmonic_sums, position_sum, stack_state
from .internal_model import observer_correction
from .observer_gains import ObserverGains
from .quintic_ramp import quintic_ramp
from .regulator_params import RegulatorParams

#: During the observer's start-up ramp its gain is redesigned at most this often [s] (modal; the
#: Kalman design costs milliseconds, so it is redesigned every KALMAN_RAMP_UPDATE_S).
RAMP_UPDATE_S = 0.05
KALMAN_RAMP_UPDATE_S = 0.5
#: At most this many memoized flows (``HarmonicObserver._flow``; cleared when the frequencies change).
MAX_FLOWS = 16
Count = Callable[..., None]
#: (position, velocity, acceleration) as float triples.
Motion = tuple[FloatTriple, FloatTriple, FloatTriple]


class HarmonicObserver(ObserverGains, AdaptiveBandwidth):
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
        robot_kernels.warm_up()  # the compiled kernels are ready before the first step
        harmonic_kernels.warm_up()
        self._exact = params.internal_model == 'exact'
        n = params.n_oscillators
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
        # the oscillators' order in the exact model's partial sums (``_correction``): the drift
        # (stored last) first
        self._gain_order = np.r_[n - 1, 0 : n - 1] if params.has_drift else np.arange(n)
        self._decay = (
            params.observer_initial_decay_rate
            if params.observer_settling_time > 0.0
            else params.observer_decay_rate
        )
        self._ramp_start_ns: int | None = None
        self._ramp_from = params.observer_initial_decay_rate
        self._ramp_to = params.observer_decay_rate
        self._ramp_length_s = params.observer_settling_time
        self._ramp_next_update_s = 0.0
        self._ramp_update_s = KALMAN_RAMP_UPDATE_S if params.observer_design == 'kalman' else RAMP_UPDATE_S
        #: designs so far (gains and the adaptive bandwidth's checks, 3-7 ms each): a replay
        #: feeds no more samples in a control step after one that needed a design
        self.designs = 0
        self._init_adaptive()
        self._init_gains(n)
        self.resets = 0  # observer restarts (``_reset``); the owner disengages on a new one
        self._outlier_before = False  # the last sample was skipped as an outlier
        #: how well the observer predicted each sample (the owner's confirmation of the hint)
        self.score = PredictionScore(SCORE_TIME_CONSTANT)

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
    def feed(
        self, heart: HeartSamples, on_sample: Callable[[int, np.ndarray, int], None] | None = None
    ) -> None:
        """Correct the state with each usable sample (eq. 43); bad ones are counted and skipped.
        ``on_sample(stamp_ns, y, hold_ns)`` is called for each usable one (the hold follower)."""
        isfinite = math.isfinite
        for stamp_ns, y in zip(heart.stamps_ns.tolist(), heart.positions):
            self._designs_at_sample = self.designs
            self._note_interval(stamp_ns)
            y1, y2, y3 = y.tolist()
            if not (isfinite(y1) and isfinite(y2) and isfinite(y3)):
                self._count('non_finite_heart_samples', f'heart sample t={stamp_ns} ns is non-finite: {y}')
                continue
            if self.anchor_ns is not None and stamp_ns <= self._last_sample_ns:
                self._count(
                    'stale_heart_samples',
                    f'heart sample t={stamp_ns} ns is not newer than the last one ({self._last_sample_ns} ns)',
                )
                continue
            try:
                theta_meas = np.array(inverse_kinematics_values(y1, y2, y3, self.phantom))
            except KinematicsError as exc:
                self._count(
                    'ik_failures', f'heart sample t={stamp_ns} ns outside the workspace, ignored ({exc})'
                )
                continue
            if self.anchor_ns is None:
                if on_sample is not None:
                    on_sample(stamp_ns, y, self._hold_ns)
                self._initialise(stamp_ns, y, theta_meas)
                self._count('heart_samples_used')
                continue
            self._reanchor(stamp_ns, restack=False)  # every path below restacks
            self._last_sample_ns = stamp_ns
            if self._ramp_start_ns is not None:
                self._ramp_decay(ns_to_seconds(stamp_ns - self._ramp_start_ns))
            try:
                corr_pos, corr_vel = self._correction(theta_meas)
                o1, o2, o3 = self._output_values()
                m1, m2, m3 = o1 - y1, o2 - y2, o3 - y3
                miss = math.sqrt(m1 * m1 + m2 * m2 + m3 * m3)  # = np.linalg.norm, summed in order
            except (KinematicsError, np.linalg.LinAlgError) as exc:
                self._count(
                    'internal_model_failures',
                    f'heart sample t={stamp_ns} ns: observer state outside the workspace ({exc})',
                )
                miss = math.inf
            if miss > self.params.max_innovation and math.isfinite(miss) and not self._outlier_before:
                # One sample this far is a tracking glitch until the next one is as far (then the
                # model lost the heart): skipped, the follower never sees it, the state flows on.
                self._outlier_before = True
                self._restack()
                self._count(
                    'outlier_samples',
                    f'heart sample t={stamp_ns} ns is {miss * 1e3:.1f} mm from the observer (more than '
                    f'max_innovation = {self.params.max_innovation * 1e3:g} mm): skipped as an outlier '
                    '(the observer restarts if the next sample is as far)',
                )
                continue
            self._outlier_before = False
            if on_sample is not None:
                on_sample(stamp_ns, y, self._hold_ns)
            self.score.add(stamp_ns, miss)
            if miss > self.params.max_innovation:
                self._reset(stamp_ns, y, theta_meas, miss)
                continue
            self._corr_pos, self._corr_vel = corr_pos, corr_vel
            self._hold_until_ns = stamp_ns + self._hold_ns
            if self._colour is not None:
                self._adapt(stamp_ns, (-m1, -m2, -m3))  # the innovation y - Q w_hat
            if self._transient is not None:
                self._advance_transient()  # new gains: restacks
            else:
                self._restack()
            self._count('heart_samples_used')

    def _output_values(self) -> FloatTriple:
        """The POI estimate at the anchor [m]: Q w_hat (exact model) or p(R_1 z) (linearised)."""
        total = position_sum(self._pos)  # compiled: = self._pos.sum(axis=0)
        if self._exact:
            return total
        t1, t2, t3 = forward_kinematics(np.array(total), self.phantom).tolist()
        return t1, t2, t3

    def _reset(self, stamp_ns: int, y: np.ndarray, theta_meas: np.ndarray, miss: float) -> None:
        """The model lost the heart (its estimate is ``max_innovation`` away from this sample and
        the one before, or outside the workspace, where no correction can bring it back): start again from this sample
        (oscillators at rest, every state from the prior again), counted; the owner disengages."""
        self._count(
            'observer_resets',
            f'heart sample t={stamp_ns} ns: the observer is {miss * 1e3:.1f} mm from it (more than '
            f'max_innovation = {self.params.max_innovation * 1e3:g} mm): restarted from the sample',
        )
        self.resets += 1
        self._corr_pos[:] = 0.0
        self._corr_vel[:] = 0.0
        self._initialise(stamp_ns, y, theta_meas)
        self._designed_active[:] = False
        self._design_gains()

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
        (exact model: mapped to w by d rho^-1 / dz at the current z).

        With the drift oscillator (stored last) the exact model takes it as the first oscillator
        (``_gain_order``): the partial sums of eq. (35) then start at the slowly moving POI
        (constant + drift) and the harmonics ride on it, so every partial sum stays near the heart.
        (With the drift last, the partial sums without it sit millimetres off and the differences
        of their Jacobians, times a 40-harmonic gain sum, fed the drift spurious corrections.)"""
        if self._exact:
            assert self._gain_sums is not None  # set with every exact-model gain
            gain_pos_sums, gain_vel_sums = self._gain_sums
            return observer_correction(
                self._pos, self._vel, theta_meas, gain_pos_sums, gain_vel_sums, self.phantom, self._gain_order
            )
        e_theta = theta_meas - self._pos.sum(axis=0)
        return self._g_pos[:, None] * e_theta, self._g_vel[:, None] * e_theta

    def _correction_gain_sums(
        self, g_pos: np.ndarray, g_vel: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The exact model's partial sums of the gains (``observer_correction``'s arguments, in
        ``_gain_order``), once per new gain; None when linearised."""
        if not self._exact:
            return None
        return gain_partial_sums(g_pos, g_vel, self._gain_order)  # compiled

    def _ramp_decay(self, elapsed: float) -> None:
        """Start-up, ``elapsed`` [s] after the ramp began: decay rate from observer_initial_decay_rate
        to observer_decay_rate along a quintic ramp over observer_settling_time; G is redesigned
        every RAMP_UPDATE_S."""
        if elapsed < self._ramp_next_update_s:
            return
        self._ramp_next_update_s = elapsed + self._ramp_update_s
        progress = elapsed / self._ramp_length_s
        if progress >= 1.0:
            self._ramp_start_ns = None
        sig = quintic_ramp(progress)[0]
        self._decay = self._ramp_from + sig * (self._ramp_to - self._ramp_from)
        self._design_gains()

    def _start_ramp(self, t_ns: int, target: float, length_s: float) -> None:
        """A ramp of the decay rate from the current one to ``target`` [1/s] over ``length_s``
        [s] from t_ns (the confirmed hint: ``hint_decay_rate``)."""
        self._ramp_from, self._ramp_to, self._ramp_length_s = self._decay, target, length_s
        self._ramp_start_ns = t_ns
        self._ramp_next_update_s = 0.0

    # -- propagation ----------------------------------------------------------------------
    def _propagated(self, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """State at t_ns >= anchor: eq. (43) with the correction G e of the last sample held
        (until ``max_correction_interval`` after it), then the free flow of the internal model."""
        anchor_ns = self.anchor_ns
        # Callers: _reanchor (checks the anchor) and sums_at (asked only once ``started``).
        assert anchor_ns is not None, 'observer state before the first heart sample'
        dt = ns_to_seconds(t_ns - anchor_ns)
        hold = min(max(ns_to_seconds(self._hold_until_ns - anchor_ns), 0.0), dt)  # the correction's part
        pos, vel = self._pos, self._vel
        if hold > 0.0:
            pos, vel = propagate_stacked(pos, vel, self._flow(hold), hold, self._corr_pos, self._corr_vel)
        if dt > hold:
            pos, vel = propagate_stacked(pos, vel, self._flow(dt - hold), dt - hold)
        return pos, vel

    def _flow(self, dt: float) -> StackedFlow:
        """``exosystem.stacked_flow(omegas, dt)``, memoized per dt while the frequencies stay (the
        re-anchoring propagates over the sensor interval: a few distinct dt per design)."""
        flow = self._flows.get(dt)
        if flow is None:
            if len(self._flows) >= MAX_FLOWS:
                self._flows.clear()
            flow = self._flows[dt] = stacked_flow(self._omegas, dt)
        return flow

    def _reanchor(self, t_ns: int, restack: bool = True) -> None:
        """Move the anchor to t_ns (state propagated); ``restack`` False: the caller restacks."""
        if self.anchor_ns is not None and t_ns > self.anchor_ns:
            self._pos, self._vel = self._propagated(t_ns)
            self.anchor_ns = t_ns
            if restack:
                self._restack()

    def _restack(self) -> None:
        """Cache [w_1..w_N; w_{N+1..2N} + u_w; u_v] for the closed-form sums (``sums_at``)."""
        self._stacked = stack_state(self._pos, self._vel, self._corr_pos, self._corr_vel)  # compiled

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
        sums = harmonic_sums(om, self._stacked, self._pos, self._corr_pos, dt)  # compiled
        return sums[0], sums[1], sums[2]

    def held_output_state(
        self, t_ns: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
        """``harmonic_sums``' arguments (omegas, stacked state, anchor positions, held correction,
        dt [s]) for the output at t_ns, where ``sums_at`` evaluates it in closed form from the anchor
        (the exact model, the correction still held); None elsewhere. (``control_kernels.
        engaged_command``: the whole engaged step in one compiled call.)"""
        if not self._exact or t_ns > self._hold_until_ns or self.anchor_ns is None:
            return None
        return self._omegas, self._stacked, self._pos, self._corr_pos, ns_to_seconds(t_ns - self.anchor_ns)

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


__all__ = ['RAMP_UPDATE_S', 'HarmonicObserver']
