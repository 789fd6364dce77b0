"""Control law of eq. (42) with feedforward, soft start and the peak-torque limit.

    tau = gamma(z) + K_1 (theta - R_1 z) + K_2 (dtheta - R_2 z),
    K_1 = -omega_n^2 M(0),  K_2 = -2 zeta omega_n M(0)

(negative definite: the paper's sign convention puts the minus sign in the gains). gamma(z) of
eq. (41) is the inverse dynamics ``joint_torques`` on the joint reference at t_k + command_lead
(half a control period by default: the middle of the interval over which the zero-order-held
torque acts); R_1 z and R_2 z at t_k follow from it by Taylor (``shift_back``).

Departure: the velocity and acceleration references are the exact time derivatives of R_1 z
along the observer trajectory (R_2 z plus the held correction R_1 G e, ``HarmonicObserver.sums_at``),
so the robot is asked for a motion consistent with its position reference; with R_2 z as printed
the innovation makes them inconsistent and the benchmark error grows (oracle run, 12 harmonics,
omega_n = 150 rad/s: 0.165 -> 0.220 mm).

Soft start: the reference is blended from the robot's configuration at the first sample to R_1 z
with a quintic (C^2) ramp over ``soft_start_duration``, exact derivatives included. The torque is
clipped at the peak limits; nothing in the regulator integrates the tracking error (the internal
model is driven by the heart measurement only), so clipping cannot wind up.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_vector, inertia_matrix
from robot_sim_pkg.core.phantom_params import kernel_constants
from tracking_common_pkg.core.timing import ns_to_seconds, seconds_to_ns
from tracking_common_pkg.core.types import FloatTriple, Vector3

from . import control_kernels
from .control_kernels import computed_torques
from .quintic_ramp import quintic_ramp
from .regulator_params import RegulatorParams


def shift_back(x: Vector3, dx: Vector3, ddx: Vector3, h: float) -> tuple[FloatTriple, FloatTriple]:
    """(x, dx/dt) a time h earlier by second-order Taylor: x - h dx + h^2/2 ddx, dx - h ddx.

    At h = 0.5 ms the error, h^3/6 and h^2/2 times the reference's jerk, is below 1e-8 rad on the
    benchmark heart."""
    return (
        (
            x[0] - h * dx[0] + 0.5 * h * h * ddx[0],
            x[1] - h * dx[1] + 0.5 * h * h * ddx[1],
            x[2] - h * dx[2] + 0.5 * h * h * ddx[2],
        ),
        (dx[0] - h * ddx[0], dx[1] - h * ddx[1], dx[2] - h * ddx[2]),
    )


class ControlLaw:
    """Eq. (42) on a joint reference, with soft start and peak-torque clipping.

    Args:
        params: the regulator's parameters (feedback, command lead, soft start).
        phantom: the controller's PHANToM model (M(0) for the gains, inverse dynamics, limits).
        count: ``count(name, message=None)`` records a handled condition (``saturated_steps``).
    """

    def __init__(self, params: RegulatorParams, phantom: PhantomParams, count: Callable[..., None]) -> None:
        self.phantom = phantom
        self._count = count
        m0 = inertia_matrix(np.zeros(3), phantom)
        wn, zeta = params.feedback_natural_frequency, params.feedback_damping_ratio
        self.k1 = -wn * wn * m0
        self.k2 = -2.0 * zeta * wn * m0
        #: [K_1 K_2] (3, 6) on the error (theta - R_1 z, dtheta - R_2 z)
        self.gains = np.hstack((self.k1, self.k2))
        control_kernels.warm_up()  # compiled before the first step
        self.lead_ns = seconds_to_ns(params.command_lead)
        self.lead_s = ns_to_seconds(self.lead_ns)
        self._soft_start_s = params.soft_start_duration
        self._peak = tuple(float(v) for v in phantom.torque_peak)
        self._start_ns: int | None = None
        self._theta_start: FloatTriple = (0.0, 0.0, 0.0)

    @property
    def started(self) -> bool:
        return self._start_ns is not None

    def start(self, t_ns: int, theta: Vector3) -> None:
        """Begin the soft start from the robot's configuration ``theta`` at t_ns."""
        self._start_ns = t_ns
        t1, t2, t3 = theta
        self._theta_start = (float(t1), float(t2), float(t3))

    def torque(
        self,
        t_ns: int,
        theta: Vector3,
        dtheta: Vector3,
        reference: tuple[FloatTriple, FloatTriple],
        feedforward_reference: tuple[FloatTriple, FloatTriple, FloatTriple],
    ) -> np.ndarray:
        """tau of eq. (42) [N m], before clipping.

        ``reference`` = (R_1 z, R_2 z) at t_ns; ``feedforward_reference`` = (R_1 z, R_2 z, Phi(z))
        at t_ns + lead, for gamma; both blended by the soft start. Vectors are float triples (the
        per-step path: numpy's per-call overhead would dominate on three numbers)."""
        return np.array(self.torque_values(t_ns, theta, dtheta, reference, feedforward_reference))

    def torque_values(
        self,
        t_ns: int,
        theta: Vector3,
        dtheta: Vector3,
        reference: tuple[FloatTriple, FloatTriple],
        feedforward_reference: tuple[FloatTriple, FloatTriple, FloatTriple],
    ) -> list[float]:
        """``torque`` as Python floats: the soft start here, then gamma and the feedback compiled
        (``control_kernels.computed_torques``)."""
        (r1, r2, r3), (s1, s2, s3), _ = self._soft_start(t_ns, *reference, feedforward_reference[2])
        (p1, p2, p3), (v1, v2, v3), (a1, a2, a3) = self._soft_start(
            t_ns + self.lead_ns, *feedforward_reference
        )
        q1, q2, q3 = theta
        w1, w2, w3 = dtheta
        tau = computed_torques(
            kernel_constants(self.phantom), p1, p2, p3, v1, v2, v3, a1, a2, a3,
            float(q1), float(q2), float(q3), float(w1), float(w2), float(w3),
            r1, r2, r3, s1, s2, s3, self.gains,
        )  # fmt: skip
        return list(tau)

    def soft_start_over(self, t_ns: int) -> bool:
        """True when the soft start no longer blends the reference at t_ns (nor later)."""
        assert self._start_ns is not None, 'ControlLaw.soft_start_over before ControlLaw.start'
        duration = self._soft_start_s
        return duration <= 0.0 or ns_to_seconds(t_ns - self._start_ns) >= duration

    def _soft_start(
        self, t_ns: int, th: FloatTriple, dth: FloatTriple, ddth: FloatTriple
    ) -> tuple[FloatTriple, FloatTriple, FloatTriple]:
        """Blend theta_start -> reference with the quintic ramp sigma, exact derivatives:
        theta_c = theta_0 + sigma d, dtheta_c = sigma dtheta + sigma' d,
        ddtheta_c = sigma ddtheta + 2 sigma' dtheta + sigma'' d, with d = theta_ref - theta_0."""
        # ``torque`` (the only caller) needs ``start`` first: OutputRegulator.step calls it.
        assert self._start_ns is not None, 'ControlLaw.torque before ControlLaw.start'
        duration = self._soft_start_s
        elapsed = ns_to_seconds(t_ns - self._start_ns)
        if duration <= 0.0 or elapsed >= duration:
            return th, dth, ddth
        sig, dsig, ddsig = quintic_ramp(elapsed / duration)
        dsig /= duration
        ddsig /= duration * duration
        a1, a2, a3 = self._theta_start
        d1, d2, d3 = th[0] - a1, th[1] - a2, th[2] - a3
        v1, v2, v3 = dth
        j1, j2, j3 = ddth
        return (
            (a1 + sig * d1, a2 + sig * d2, a3 + sig * d3),
            (sig * v1 + dsig * d1, sig * v2 + dsig * d2, sig * v3 + dsig * d3),
            (
                sig * j1 + 2.0 * dsig * v1 + ddsig * d1,
                sig * j2 + 2.0 * dsig * v2 + ddsig * d2,
                sig * j3 + 2.0 * dsig * v3 + ddsig * d3,
            ),
        )

    def clip(self, tau: np.ndarray) -> np.ndarray:
        """tau clipped at the peak limits (``saturated_steps`` counted when a joint was clipped) [N m]."""
        return np.array(self.clip_values(tau.tolist()))

    def clip_values(self, values: list[float]) -> list[float]:
        """``clip`` on Python floats."""
        (v1, v2, v3), (l1, l2, l3) = values, self._peak
        clipped = [min(max(v1, -l1), l1), min(max(v2, -l2), l2), min(max(v3, -l3), l3)]
        if clipped != values:
            self._count('saturated_steps')
        return clipped

    def hold(self, theta: np.ndarray, dtheta: np.ndarray | None) -> np.ndarray:
        """The safe command: gravity compensation plus damping K_2 dtheta at ``theta`` (zero if
        that is non-finite), clipped [N m]."""
        tau = gravity_vector(theta, self.phantom)
        if dtheta is not None:
            tau = tau + self.k2 @ dtheta
        if not np.all(np.isfinite(tau)):
            tau = np.zeros(3)
        return self.clip(tau)


__all__ = ['ControlLaw', 'shift_back']
