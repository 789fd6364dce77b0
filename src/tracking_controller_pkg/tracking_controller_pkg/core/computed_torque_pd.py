"""Computed-torque PD on the latest measured POI: the simplest complete controller (a baseline).

No heart model, no prediction beyond one sample interval, no use of the frequency estimates:

1. POI tracker (an alpha-beta filter, i.e. a constant-velocity observer) on the measured samples.
   At each sample y_i (stamp t_i, interval T since the previous one)::

       y_pred = y_hat + v_hat T,   r = y_i - y_pred,
       y_hat  = y_pred + alpha r,  v_hat = v_hat + (beta / T) r,
       alpha  = 1 - p^2,  beta = (1 - p)^2,  p = exp(-omega_f T)

   so both poles of the estimation error sit at p (continuous-time -omega_f). It follows a ramp
   without lag; a sinusoid at w is tracked with an error of about (w / omega_f)^2 of its amplitude.
2. Reference at t_k: y_ref = y_hat + v_hat h, h = t_k - t_i (capped at ``max_extrapolation``);
   theta_ref = p^-1(y_ref) (closed-form inverse kinematics), dtheta_ref = J^-1 v_hat,
   ddtheta_ref = -J^-1 (dJ/dt) dtheta_ref (the Cartesian reference acceleration is taken as 0:
   the tracker estimates none).
3. Computed torque (eq. 6 inverted): tau = M(theta) (ddtheta_ref + K_p e + K_d de) + C(theta,
   dtheta) dtheta + N(theta), e = theta_ref - theta, de = dtheta_ref - dtheta, K_p = omega_n^2,
   K_d = 2 zeta omega_n (the joints become decoupled unit-mass second-order systems), clipped to
   the peak torque limits.

What it cannot do, by construction: anticipate the heart. Its error is the tracker's lag plus the
PD loop's (e / y ~ (w / omega_n)^2 at heart frequency w) plus the noise it passes; the output
regulator and the MPC use a model of the heart motion to remove that lag.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from robot_sim_pkg.core.kinematics import KinematicsError, inverse_kinematics, joint_motion
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque, joint_torques
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.core.types import ControlOutput, StepInputs

#: Messages kept for ``pop_messages`` at most (the rest are counted only).
_MAX_MESSAGES = 100


#: A zero velocity or acceleration triple [m/s, m/s^2 or rad/s, rad/s^2].
_ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ComputedTorquePdParams:
    """Parameters of the computed-torque PD baseline (module docstring for the symbols)."""

    feedback_natural_frequency: float = parameter(
        150.0,
        'omega_n of K_p = omega_n^2 (joint space, through M(theta))',
        units='rad/s',
        low=1.0,
        high=2000.0,
    )
    feedback_damping_ratio: float = parameter(1.0, 'zeta of K_d = 2 zeta omega_n.', low=0.05, high=10.0)
    tracker_bandwidth: float = parameter(
        150.0,
        'omega_f: both poles of the POI tracker (alpha-beta filter)',
        units='rad/s',
        low=0.1,
        high=5000.0,
    )
    velocity_feedforward: bool = parameter(True, 'Feed the tracked POI velocity forward (J^-1 v_hat).')
    max_extrapolation: float = parameter(
        0.02, 'Longest extrapolation of the tracked POI past its latest sample', units='s', low=0.0, high=1.0
    )
    max_sample_jump: float = parameter(
        0.01,
        "A sample this far from the tracker's prediction is skipped as an outlier, a second in a "
        'row kept (0 = off)',
        units='m',
        low=0.0,
        high=1.0,
    )
    control_rate: float = 1000.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_rate) and self.control_rate > 0.0):
            raise ValueError(
                f'ComputedTorquePdParams.control_rate must be positive Hz, got {self.control_rate!r}'
            )
        check_parameters(self)

    @property
    def gains(self) -> tuple[float, float]:
        """(K_p [1/s^2], K_d [1/s])."""
        w, zeta = self.feedback_natural_frequency, self.feedback_damping_ratio
        return w * w, 2.0 * zeta * w


class ComputedTorquePd:
    """The controller core (``TrackingController`` protocol): ``step(inputs) -> ControlOutput``.

    Counters: ``steps``, ``heart_samples_used``, ``non_finite_heart_samples``,
    ``unreachable_heart_samples`` (outside the workspace: ignored), ``outlier_heart_samples``
    (more than ``max_sample_jump`` from the tracked POI: skipped once, the second in a row kept),
    ``ik_failures`` (the
    extrapolated reference was not reachable: the last joint reference is held),
    ``waiting_for_heart_steps`` (gravity hold before the first sample), ``non_finite_joint_states``
    and ``safe_commands``, ``saturated_steps``.
    """

    def __init__(self, params: ComputedTorquePdParams, phantom: PhantomParams) -> None:
        self.params = params
        self.phantom = phantom
        self._kp, self._kd = params.gains
        self._peak = tuple(float(v) for v in phantom.torque_peak)
        self._y = np.zeros(3)  # y_hat [m]
        self._v = np.zeros(3)  # v_hat [m/s]
        self._t_ns: int | None = None  # stamp of the latest sample used
        self._theta_ref: tuple[float, float, float] | None = None
        self._last_theta = np.zeros(3)
        self._outlier_before = False  # the last sample was skipped as an outlier
        self._messages: list[str] = []
        self.counters = dict.fromkeys(
            (
                'steps',
                'heart_samples_used',
                'non_finite_heart_samples',
                'unreachable_heart_samples',
                'outlier_heart_samples',
                'ik_failures',
                'waiting_for_heart_steps',
                'non_finite_joint_states',
                'safe_commands',
                'saturated_steps',
            ),
            0,
        )

    def pop_messages(self) -> list[str]:
        """Messages about rejected inputs since the last call."""
        out, self._messages = self._messages, []
        return out

    def _message(self, text: str) -> None:
        if len(self._messages) < _MAX_MESSAGES:
            self._messages.append(text)

    def _track(self, stamp_ns: int, y: np.ndarray) -> None:
        """One alpha-beta update with the sample ``y`` [m] at ``stamp_ns``."""
        if not np.all(np.isfinite(y)):
            self.counters['non_finite_heart_samples'] += 1
            return
        try:
            inverse_kinematics(y, self.phantom)
        except KinematicsError as exc:
            self.counters['unreachable_heart_samples'] += 1
            self._message(f'heart sample at t={stamp_ns} ns ignored: {exc}')
            return
        if self._t_ns is None:
            self.counters['heart_samples_used'] += 1
            self._y, self._v, self._t_ns = y.copy(), np.zeros(3), stamp_ns
            return
        dt = (stamp_ns - self._t_ns) * 1e-9
        predicted = self._y + self._v * dt
        residual = y - predicted
        jump = self.params.max_sample_jump
        miss = math.sqrt(residual.dot(residual)) if jump > 0.0 and not self._outlier_before else 0.0
        if miss > jump:
            self._outlier_before = True
            self.counters['outlier_heart_samples'] += 1
            self._message(
                f'heart sample at t={stamp_ns} ns is {miss * 1e3:.1f} mm from the tracked POI: '
                'skipped as an outlier (a second one in a row is kept)'
            )
            return
        self._outlier_before = False
        self.counters['heart_samples_used'] += 1
        p = math.exp(-self.params.tracker_bandwidth * dt)
        alpha, beta = 1.0 - p * p, (1.0 - p) ** 2
        self._y = predicted + alpha * residual
        self._v = self._v + (beta / dt) * residual
        self._t_ns = stamp_ns

    def step(self, inputs: StepInputs) -> ControlOutput:
        self.counters['steps'] += 1
        for stamp_ns, y in zip(inputs.heart.stamps_ns.tolist(), inputs.heart.positions, strict=True):
            self._track(stamp_ns, y)
        theta = np.asarray(inputs.theta, dtype=float)
        dtheta = np.asarray(inputs.dtheta, dtype=float)
        q, dq = theta.tolist(), dtheta.tolist()
        if not all(map(math.isfinite, q + dq)):
            self.counters['non_finite_joint_states'] += 1
            self.counters['safe_commands'] += 1
            self._message(f'non-finite joint state at t={inputs.stamp_ns} ns: gravity hold')
            return ControlOutput(gravity_hold_torque(self._last_theta, self.phantom), np.full(3, math.nan))
        self._last_theta = theta
        if self._t_ns is None:
            self.counters['waiting_for_heart_steps'] += 1
            return ControlOutput(gravity_hold_torque(theta, self.phantom), np.full(3, math.nan))
        h = min(max((inputs.stamp_ns - self._t_ns) * 1e-9, 0.0), self.params.max_extrapolation)
        reference = self._y + self._v * h
        velocity = self._v.tolist() if self.params.velocity_feedforward else _ZERO
        # theta_ref = p^-1(y), dtheta_ref = J^-1 v, ddtheta_ref = -J^-1 Jdot dtheta_ref (the
        # reference's own acceleration taken as zero), by the scalar kernels of eqs. 38-40
        try:
            theta_ref, dtheta_ref, ddtheta_ref = joint_motion(
                reference.tolist(), velocity, _ZERO, self.phantom
            )
            self._theta_ref = theta_ref
        except KinematicsError as exc:
            self.counters['ik_failures'] += 1
            self._message(f'reference at t={inputs.stamp_ns} ns: {exc}; holding the last joint reference')
            if self._theta_ref is None:
                return ControlOutput(gravity_hold_torque(theta, self.phantom), reference)
            theta_ref, dtheta_ref, ddtheta_ref = self._theta_ref, _ZERO, _ZERO  # held, at rest
        kp, kd = self._kp, self._kd
        acceleration = [
            ddtheta_ref[i] + kp * (theta_ref[i] - q[i]) + kd * (dtheta_ref[i] - dq[i]) for i in range(3)
        ]
        tau = joint_torques(q, dq, acceleration, self.phantom)  # M a + C dtheta + N (eq. 6)
        clipped = [min(max(value, -peak), peak) for value, peak in zip(tau, self._peak, strict=True)]
        if clipped != list(tau):
            self.counters['saturated_steps'] += 1
        return ControlOutput(np.array(clipped), reference)


__all__ = ['ComputedTorquePd', 'ComputedTorquePdParams']
