"""Output regulator of section III: observer (eq. 43) + control law (eq. 42) on the PHANToM.

Per control step t_k (``OutputRegulator.step``):

1. Each heart sample y_s newly visible (stamp t_s <= t_k) drives the observer of eq. (43),
   z' = phi(z) + G (p^-1(y_s) - R_1 z). The observer state is kept as w_hat = rho^-1(z) (exact
   internal model) so that the flow of phi -- conjugate to the linear exosystem, eq. (29) -- is
   evaluated in closed form (``exosystem.propagate``), and the correction G e is mapped to w
   coordinates by d rho^-1 / dz. G = Sigma G_0 C_1 as in the proof of the claim; with the per-axis
   G_0 = g_0 (x) I_3 and Sigma = I (x) C_1^-1 this is G = g_0 (x) I_3 (each joint's error feeds its
   own oscillators with the same gains). The error of a sample is held until the next one (at
   most ``max_correction_interval``): the sampled-data form of the continuous observer. With the
   linearised internal model the state is z itself (joint-space oscillators).
2. Frequency estimates newly due rebuild S and G; the oscillator states carry over, so the
   reference stays continuous. Oscillators that coincide (closer than ``min_separation``) are
   merged; unusable or implausible estimates keep the previous frequencies (counted, with a
   message). Before the first estimate the configured initial frequencies are used.
3. The internal model is propagated in closed form from the last sample to t_k (this
   compensates the sample's age, up to one sensor period) and, for the feedforward gamma, to
   t_k + command_lead (half a control period by default: the middle of the interval over which
   the zero-order-held torque acts).
4. Control law, eq. (42): tau = gamma(z) + K_1 (theta - R_1 z) + K_2 (dtheta - R_2 z), with
   K_1 = -omega_n^2 M(0), K_2 = -2 zeta omega_n M(0) (negative definite: the paper's sign
   convention puts the minus sign in the gains). Departure: the velocity and acceleration
   references are the exact time derivatives of R_1 z along the observer trajectory (R_2 z plus
   the held correction R_1 G e), so the robot is asked for a motion consistent with its position
   reference; with R_2 z as printed the innovation makes them inconsistent and the benchmark
   error grows (oracle run, 12 harmonics, omega_n = 150 rad/s: 0.165 -> 0.220 mm). During the soft
   start the reference is blended from the robot's configuration at the first sample to R_1 z with a
   quintic (C^2) ramp, exact derivatives included. The torque is clipped at the peak limits;
   nothing in the regulator integrates the tracking error (the internal model is driven by the
   heart measurement only), so clipping cannot wind up.

Bad inputs never raise out of ``step`` and never produce a non-finite torque: they are counted in
``counters`` and described in ``pop_messages()``; the answer is the safe command (gravity
compensation plus damping at the measured, or last finite, configuration).
"""

from __future__ import annotations

import math

import numpy as np

from robot_sim_pkg.core.kinematics import KinematicsError, inverse_kinematics
from robot_sim_pkg.core.phantom_model import (
    DEFAULT_PARAMS,
    PhantomParams,
    gravity_vector,
    inertia_matrix,
    joint_torques,
)
from tracking_common_pkg.core.types import ControlOutput, FrequencyEstimate, StepInputs

from .batch_kinematics import forward_kinematics_rows
from .exosystem import active_oscillators, harmonic_frequencies, observer_gain, propagate
from .internal_model import observer_correction
from .regulator_params import RegulatorParams
from .scalar_robot import joint_motion

NS = 1e-9
#: During the observer's start-up ramp its gain is redesigned at most this often [s].
RAMP_UPDATE_S = 0.05


def _quintic_ramp(s: float) -> tuple[float, float, float]:
    """sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] and its first two derivatives in s."""
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    s2 = s * s
    return (
        s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        30.0 * s2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


COUNTER_NAMES = (
    'steps',
    'heart_samples_used',
    'estimates_applied',
    'non_finite_joint_states',
    'non_finite_heart_samples',
    'stale_heart_samples',
    'ik_failures',
    'unusable_estimates',
    'implausible_estimates',
    'merged_oscillators',
    'internal_model_failures',
    'non_finite_torques',
    'safe_commands',
    'waiting_for_heart_steps',
    'saturated_steps',
)


class OutputRegulator:
    """The controller core (``TrackingController`` protocol): ``step(inputs) -> ControlOutput``."""

    def __init__(
        self, params: RegulatorParams | None = None, phantom: PhantomParams = DEFAULT_PARAMS
    ) -> None:
        params = RegulatorParams() if params is None else params
        self.params = params
        self.phantom = phantom
        n = params.exosystem.n_harmonics
        self._n = n
        m0 = inertia_matrix(np.zeros(3), phantom)
        wn, zeta = params.feedback_natural_frequency, params.feedback_damping_ratio
        self.k1 = -wn * wn * m0
        self.k2 = -2.0 * zeta * wn * m0
        self._k1_rows = self.k1.tolist()
        self._k2_rows = self.k2.tolist()
        self._lead_ns = int(round(params.command_lead * 1e9))
        self._tau_peak_list = [float(v) for v in phantom.torque_peak]
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        self._messages: list[str] = []
        # Observer state at the anchor time (exact model: w_hat [m, m/s]; linearised: z [rad, rad/s]).
        self._pos = np.zeros((n + 1, 3))
        self._vel = np.zeros((n, 3))
        self._anchor_ns: int | None = None
        self._last_sample_ns = 0
        self._corr_pos = np.zeros((n + 1, 3))
        self._corr_vel = np.zeros((n, 3))
        self._hold_until_ns = 0
        self._hold_ns = int(round(params.max_correction_interval * 1e9))
        self._start_ns: int | None = None
        self._theta_start = (0.0, 0.0, 0.0)
        self._stacked = np.zeros((3 * n, 3))
        self._coeff = np.zeros((3, 3 * n))
        self._last_theta = np.zeros(3)
        self._decay = (
            params.observer_initial_decay_rate
            if params.observer_settling_time > 0.0
            else (params.observer_decay_rate)
        )
        self._ramp_start_ns: int | None = None
        self._ramp_next_update_s = 0.0
        self.w_r = params.initial_w_r
        self.w_c = params.initial_w_c
        self._set_frequencies(self.w_r, self.w_c)

    # -- public ---------------------------------------------------------------------------
    @property
    def omegas(self) -> np.ndarray:
        """Oscillator frequencies in use [rad/s] (merged ones listed but inactive)."""
        return self._omegas_raw.copy()

    @property
    def active(self) -> np.ndarray:
        return self._active.copy()

    @property
    def observer_gains(self) -> tuple[np.ndarray, np.ndarray]:
        return self._g_pos.copy(), self._g_vel.copy()

    def pop_messages(self) -> list[str]:
        """Messages about rejected or adjusted inputs since the last call (for the node's log)."""
        out, self._messages = self._messages, []
        return out

    def step(self, inputs: StepInputs) -> ControlOutput:
        self.counters['steps'] += 1
        t_ns = int(inputs.stamp_ns)
        theta = np.asarray(inputs.theta, dtype=float).reshape(3)
        dtheta = np.asarray(inputs.dtheta, dtype=float).reshape(3)
        q = theta.tolist()
        dq = dtheta.tolist()
        joints_ok = all(math.isfinite(v) for v in q + dq)
        if joints_ok:
            self._last_theta = theta.copy()
        else:
            self._count('non_finite_joint_states', f't={t_ns} ns: non-finite joint state {theta}, {dtheta}')
        if len(inputs.heart):
            self._feed_samples(inputs)
        for estimate in inputs.estimates:
            self._apply_estimate(estimate, t_ns)
        if self._anchor_ns is None:
            self.counters['waiting_for_heart_steps'] += 1
            return self._safe(
                theta if joints_ok else self._last_theta, dtheta if joints_ok else None, None, count=False
            )
        if not joints_ok:
            return self._safe(self._last_theta, None, self._reference_at(t_ns))
        if self._start_ns is None:
            self._start_ns = t_ns
            self._theta_start = tuple(q)
        try:
            t_ff_ns = t_ns + self._lead_ns
            ff_ref, reference = self._joint_reference_at(t_ff_ns)
        except (KinematicsError, np.linalg.LinAlgError) as exc:
            self._count(
                'internal_model_failures', f't={t_ns} ns: internal model outside the workspace ({exc})'
            )
            return self._safe(theta, dtheta, None)
        # R_1 z, R_2 z at t_k by Taylor from t_k + h (h = command lead): the error, h^3/6 and h^2/2
        # times the reference's jerk, is below 1e-8 rad at h = 0.5 ms on the benchmark heart.
        h = -self._lead_ns * NS
        th_f, dth_f, ddth_f = ff_ref
        th_r = tuple(th_f[i] + h * dth_f[i] + 0.5 * h * h * ddth_f[i] for i in range(3))
        dth_r = tuple(dth_f[i] + h * ddth_f[i] for i in range(3))
        if reference is None:  # linearised: the POI estimate is p(R_1 z)
            reference = forward_kinematics_rows(np.array([th_r]), self.phantom)[0]
        else:
            reference = reference[0] + h * reference[1] + 0.5 * h * h * reference[2]
        th_c, dth_c, _ = self._soft_start(t_ns, th_r, dth_r, ddth_f)
        ff = joint_torques(*self._soft_start(t_ff_ns, *ff_ref), self.phantom)
        e = [q[i] - th_c[i] for i in range(3)]
        de = [dq[i] - dth_c[i] for i in range(3)]
        k1, k2 = self._k1_rows, self._k2_rows
        tau = [
            ff[i]
            + k1[i][0] * e[0]
            + k1[i][1] * e[1]
            + k1[i][2] * e[2]
            + k2[i][0] * de[0]
            + k2[i][1] * de[1]
            + k2[i][2] * de[2]
            for i in range(3)
        ]
        if not all(math.isfinite(v) for v in tau) or not all(math.isfinite(v) for v in reference.tolist()):
            self._count('non_finite_torques', f't={t_ns} ns: control law gave non-finite torque {tau}')
            return self._safe(theta, dtheta, None)
        return ControlOutput(tau=self._clip(tau), reference=reference)

    # -- observer -------------------------------------------------------------------------
    def _hold_s(self, t_ns: int) -> float:
        """How long [s] after the anchor the held correction acts, up to t_ns."""
        return min(max((self._hold_until_ns - self._anchor_ns) * NS, 0.0), (t_ns - self._anchor_ns) * NS)

    def _propagated(self, t_ns: int) -> tuple[np.ndarray, np.ndarray]:
        """Observer state at t_ns >= anchor: eq. (43) with the correction G e of the last sample held
        (until ``max_correction_interval`` after it), then the free flow of the internal model."""
        dt = (t_ns - self._anchor_ns) * NS
        hold = self._hold_s(t_ns)
        pos, vel = self._pos, self._vel
        if hold > 0.0:
            pos, vel = propagate(pos, vel, self._omegas, hold, self._corr_pos, self._corr_vel)
        if dt > hold:
            pos, vel = propagate(pos, vel, self._omegas, dt - hold)
        return pos, vel

    def _reanchor(self, t_ns: int) -> None:
        if self._anchor_ns is not None and t_ns > self._anchor_ns:
            self._pos, self._vel = self._propagated(t_ns)
            self._anchor_ns = t_ns
            self._restack()

    def _restack(self) -> None:
        """Cache [w_1..w_N; w_{N+1..2N} + u_w; u_v] for the closed-form sums (``_sums_at``)."""
        self._stacked = np.vstack((self._pos[1:], self._vel + self._corr_pos[1:], self._corr_vel))

    def _feed_samples(self, inputs: StepInputs) -> None:
        heart = inputs.heart
        for stamp_ns, y in zip(heart.stamps_ns.tolist(), heart.positions):
            if not all(math.isfinite(v) for v in y.tolist()):
                self._count('non_finite_heart_samples', f'heart sample t={stamp_ns} ns is non-finite: {y}')
                continue
            if self._anchor_ns is not None and stamp_ns <= self._last_sample_ns:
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
            if self._anchor_ns is None:
                self._initialise(stamp_ns, y, theta_meas)
                self.counters['heart_samples_used'] += 1
                continue
            self._reanchor(stamp_ns)
            self._last_sample_ns = stamp_ns
            if self._ramp_start_ns is not None:
                self._ramp_decay(stamp_ns)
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
            self.counters['heart_samples_used'] += 1

    def _initialise(self, stamp_ns: int, y: np.ndarray, theta_meas: np.ndarray) -> None:
        """First sample: the constant w_0 starts at it, every oscillator at rest."""
        self._pos[:] = 0.0
        self._vel[:] = 0.0
        self._pos[0] = y if self.params.internal_model == 'exact' else theta_meas
        self._anchor_ns = stamp_ns
        self._last_sample_ns = stamp_ns
        self._hold_until_ns = stamp_ns
        self._restack()
        if self.params.observer_settling_time > 0.0:
            self._ramp_start_ns = stamp_ns

    def _ramp_decay(self, stamp_ns: int) -> None:
        """Start-up: decay rate from observer_initial_decay_rate to observer_decay_rate along a
        quintic ramp over observer_settling_time; G is redesigned every RAMP_UPDATE_S."""
        p = self.params
        elapsed = (stamp_ns - self._ramp_start_ns) * NS
        if elapsed < self._ramp_next_update_s:
            return
        self._ramp_next_update_s = elapsed + RAMP_UPDATE_S
        progress = elapsed / p.observer_settling_time
        if progress >= 1.0:
            self._ramp_start_ns = None
        sig = _quintic_ramp(progress)[0]
        self._decay = p.observer_initial_decay_rate + sig * (
            p.observer_decay_rate - p.observer_initial_decay_rate
        )
        self._design_gains()

    def _correction(self, theta_meas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """G (p^-1(y_s) - R_1 z) of eq. (43), G = g_0 (x) I_3, in the state's coordinates
        (exact model: mapped to w by d rho^-1 / dz at the current z)."""
        if self.params.internal_model == 'exact':
            return observer_correction(
                self._pos, self._vel, theta_meas, self._g_pos_sums, self._g_vel_sums, self.phantom
            )
        e_theta = theta_meas - self._pos.sum(axis=0)
        return self._g_pos[:, None] * e_theta, self._g_vel[:, None] * e_theta

    # -- frequencies ----------------------------------------------------------------------
    def _apply_estimate(self, estimate: FrequencyEstimate, t_ns: int) -> None:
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
        self.counters['estimates_applied'] += 1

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
                partner = self._partner(omegas, active, i, exo.min_separation)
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
        self._design_gains()

    def _design_gains(self) -> None:
        """G_0 for the current frequencies and decay rate (modal formula, ``observer_gain``)."""
        self._g_pos, self._g_vel = observer_gain(self._omegas_raw, self._decay, self._active)
        self._g_pos_sums = np.cumsum(self._g_pos)
        self._g_vel_sums = np.concatenate(([0.0], np.cumsum(self._g_vel)))
        self._restack()

    @staticmethod
    def _partner(omegas: np.ndarray, active: np.ndarray, i: int, sep: float) -> int | None:
        for j in np.flatnonzero(active):
            if abs(omegas[i] - omegas[j]) < sep:
                return int(j)
        return None

    # -- reference and control --------------------------------------------------------------
    def _sums_at(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
        if t_ns > self._hold_until_ns:
            pos, vel = self._propagated(t_ns)  # sensor gap: correction over, free flow (rare)
            om = self._omegas
            return pos.sum(axis=0), vel.sum(axis=0), -(om * om) @ pos[1:]
        dt = (t_ns - self._anchor_ns) * NS
        om = self._omegas
        n = om.shape[0]
        c = np.cos(om * dt)
        s = np.sin(om * dt)
        om_s = om * s
        coeff = self._coeff
        coeff[0, :n] = c
        coeff[0, n : 2 * n] = s / om
        coeff[0, 2 * n :] = (1.0 - c) / (om * om)
        coeff[1, :n] = -om_s
        coeff[1, n : 2 * n] = c
        coeff[1, 2 * n :] = coeff[0, n : 2 * n]
        coeff[2, :n] = -(om * om) * c
        coeff[2, n : 2 * n] = -om_s
        coeff[2, 2 * n :] = c
        sums = coeff @ self._stacked
        sums[0] += self._pos[0] + dt * self._corr_pos[0]
        sums[1] += self._corr_pos[0]
        return sums[0], sums[1], sums[2]

    def _reference_from_sums(self, pos_sum: np.ndarray) -> np.ndarray:
        """The controller's estimate of the POI [m] (Q w, or p(R_1 z) when linearised)."""
        if self.params.internal_model == 'exact':
            return pos_sum.copy()
        return forward_kinematics_rows(pos_sum[None, :], self.phantom)[0]

    def _reference_at(self, t_ns: int) -> np.ndarray:
        return self._reference_from_sums(self._sums_at(t_ns)[0])

    def _joint_reference_at(self, t_ns: int) -> tuple[tuple, tuple]:
        """((theta_ref, dtheta_ref, ddtheta_ref), (y, dy/dt, d2y/dt2)) at t_ns: R_1 z, R_2 z,
        Phi(z) of eqs. (38)-(40), and (exact model only, else None) the POI estimate Q w_hat with
        its derivatives."""
        p, v, a = self._sums_at(t_ns)
        if self.params.internal_model == 'exact':
            joint = joint_motion(tuple(p.tolist()), tuple(v.tolist()), tuple(a.tolist()), self.phantom)
            return joint, (p, v, a)
        return (tuple(p.tolist()), tuple(v.tolist()), tuple(a.tolist())), None

    def _soft_start(self, t_ns: int, th: tuple, dth: tuple, ddth: tuple) -> tuple[tuple, tuple, tuple]:
        """Blend theta_start -> reference with the quintic ramp sigma, exact derivatives:
        theta_c = theta_0 + sigma d, dtheta_c = sigma dtheta + sigma' d,
        ddtheta_c = sigma ddtheta + 2 sigma' dtheta + sigma'' d, with d = theta_ref - theta_0."""
        duration = self.params.soft_start_duration
        elapsed = (t_ns - self._start_ns) * NS
        if duration <= 0.0 or elapsed >= duration:
            return th, dth, ddth
        sig, dsig, ddsig = _quintic_ramp(elapsed / duration)
        dsig /= duration
        ddsig /= duration * duration
        th0 = self._theta_start
        d = [th[i] - th0[i] for i in range(3)]
        return (
            tuple(th0[i] + sig * d[i] for i in range(3)),
            tuple(sig * dth[i] + dsig * d[i] for i in range(3)),
            tuple(sig * ddth[i] + 2.0 * dsig * dth[i] + ddsig * d[i] for i in range(3)),
        )

    def _clip(self, tau) -> np.ndarray:
        """tau clipped at the peak limits (counted when a joint was clipped) [N m]."""
        values = [float(v) for v in tau]
        clipped = [min(max(v, -lim), lim) for v, lim in zip(values, self._tau_peak_list)]
        if clipped != values:
            self.counters['saturated_steps'] += 1
        return np.array(clipped)

    def _safe(
        self, theta: np.ndarray, dtheta: np.ndarray | None, reference: np.ndarray | None, count: bool = True
    ) -> ControlOutput:
        """Gravity compensation plus damping at ``theta``: holds the robot where it is."""
        if count:
            self.counters['safe_commands'] += 1
        tau = gravity_vector(theta, self.phantom)
        if dtheta is not None:
            tau = tau + self.k2 @ dtheta
        if not np.all(np.isfinite(tau)):
            tau = np.zeros(3)
        if reference is None or not np.all(np.isfinite(reference)):
            reference = forward_kinematics_rows(np.asarray(theta, dtype=float)[None, :], self.phantom)[0]
            if not np.all(np.isfinite(reference)):
                reference = np.zeros(3)
        return ControlOutput(tau=self._clip(tau), reference=reference)

    def _count(self, name: str, message: str) -> None:
        self.counters[name] += 1
        if len(self._messages) < 100:
            self._messages.append(message)


__all__ = [
    'COUNTER_NAMES',
    'OutputRegulator',
]
