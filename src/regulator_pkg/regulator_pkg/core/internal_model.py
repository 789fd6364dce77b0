"""Joint-space internal model of eqs. (34)-(41): z = rho(w), phi(z), gamma(z).

Exact (nonlinear) internal model. With the partial sums (joint angles and joint velocities)

    Z_i = z_0 + ... + z_i                (i = 0..N)
    V_i = z_{N+1} + ... + z_{N+i}        (V_0 = 0)

eq. (35) reads  p(Z_i) = w_0 + ... + w_i  and  J(Z_i) V_i = w_{N+1} + ... + w_{N+i}: Z_i is the joint
configuration that puts the tip on the i-th partial sum of the Cartesian harmonics and V_i the
joint velocity that moves it with their velocity. Hence (eqs. 38-39) R_1 z = Z_N = p^-1(y_ref)
= theta_ref and R_2 z = V_N = dtheta_ref, exactly.

phi(z) of eq. (36) follows by the chain rule (dZ_i/dt = V_i because d/dt p(Z_i) = J(Z_i) V_i):

    dz_0/dt = 0,  dz_i/dt = z_{N+i},
    dV_i/dt = J(Z_i)^-1 (sum_{j<=i} -Omega_j^2 w_j - H(Z_i)[V_i, V_i]),  dz_{N+i}/dt = dV_i/dt - dV_{i-1}/dt,

and Phi(z) = dV_N/dt = ddtheta_ref (eq. 40), gamma(z) = M(R_1 z) Phi(z) + C(R_1 z, R_2 z) R_2 z +
N(R_1 z) (eq. 41).

Linearised alternative: the immersion linearised at w = 0, where Sigma = d rho / dw = I (x) C_1^-1
commutes with S, so z obeys dz/dt = S z (joint-space oscillators at the same Omega_i);
theta_ref = R_1 z, dtheta_ref = R_2 z, ddtheta_ref = -sum Omega_i^2 z_i, and gamma is the full
inverse dynamics on that reference. It agrees with the exact model to first order in the motion.

Arrays: ``positions`` (N+1, 3) and ``velocities`` (N, 3) as in ``exosystem``; z likewise
(``z_pos`` (N+1, 3) [rad], ``z_vel`` (N, 3) [rad/s]).
"""

from __future__ import annotations

import numpy as np

from robot_sim_pkg.core.kinematics import (
    KinematicsError,
    forward_kinematics_rows,
    hessian_product_rows,
    inverse_kinematics_rows,
    jacobian_product_rows,
    jacobian_solve_rows,
    joint_motion,
)
from robot_sim_pkg.core.phantom_model import PhantomParams, joint_torques
from robot_sim_pkg.core.robot_kernels import partial_sum_correction

INTERNAL_MODELS = ('exact', 'linearised')
#: singularity margin of the partial sums' inverse kinematics (``inverse_kinematics_rows``' default)
IK_MARGIN = 1e-3


def _with_zero_row(rows: np.ndarray) -> np.ndarray:
    return np.vstack((np.zeros((1, 3)), rows))


def partial_sums(positions: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian partial sums Y_i = w_0 + .. + w_i and Yd_i = w_{N+1} + .. + w_{N+i} (Yd_0 = 0)."""
    return np.cumsum(positions, axis=0), _with_zero_row(np.cumsum(velocities, axis=0))


def rho(
    positions: np.ndarray, velocities: np.ndarray, params: PhantomParams
) -> tuple[np.ndarray, np.ndarray]:
    """z = rho(w), the inverse of eq. (35). Raises ``KinematicsError`` outside the workspace."""
    y_sum, yd_sum = partial_sums(positions, velocities)
    z_sum = inverse_kinematics_rows(y_sum, params)
    v_sum = _with_zero_row(jacobian_solve_rows(z_sum[1:], yd_sum[1:], params))
    return np.diff(z_sum, axis=0, prepend=0.0), np.diff(v_sum, axis=0)


def rho_inverse(z_pos: np.ndarray, z_vel: np.ndarray, params: PhantomParams) -> tuple[np.ndarray, np.ndarray]:
    """w = rho^-1(z), eq. (35)."""
    z_sum = np.cumsum(z_pos, axis=0)
    v_sum = _with_zero_row(np.cumsum(z_vel, axis=0))
    y_sum = forward_kinematics_rows(z_sum, params)
    yd_sum = jacobian_product_rows(z_sum, v_sum, params)
    return np.diff(y_sum, axis=0, prepend=0.0), np.diff(yd_sum, axis=0)


def rho_inverse_differential(
    z_pos: np.ndarray, z_vel: np.ndarray, dz_pos: np.ndarray, dz_vel: np.ndarray, params: PhantomParams
) -> tuple[np.ndarray, np.ndarray]:
    """(d rho^-1 / dz)(z) applied to the increment dz: maps a joint-space correction of eq. (43)
    to the Cartesian exosystem coordinates w (first order, exact derivative)."""
    z_sum = np.cumsum(z_pos, axis=0)
    v_sum = _with_zero_row(np.cumsum(z_vel, axis=0))
    dz_sum = np.cumsum(dz_pos, axis=0)
    dv_sum = _with_zero_row(np.cumsum(dz_vel, axis=0))
    dy_sum = jacobian_product_rows(z_sum, dz_sum, params)
    dyd_sum = jacobian_product_rows(z_sum, dv_sum, params) + hessian_product_rows(
        z_sum, dz_sum, v_sum, params
    )
    return np.diff(dy_sum, axis=0, prepend=0.0), np.diff(dyd_sum, axis=0)


def observer_correction(
    positions: np.ndarray,
    velocities: np.ndarray,
    theta_measured: np.ndarray,
    gain_pos_sums: np.ndarray,
    gain_vel_sums: np.ndarray,
    params: PhantomParams,
    order: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(d rho^-1 / dz) G (theta_measured - R_1 z) at z = rho(w): the correction of eq. (43) in w
    coordinates, for G = g_0 (x) I_3, in one pass (same result as ``rho`` followed by
    ``rho_inverse_differential``; the per-sample cost of the exact internal model).

    ``gain_pos_sums`` = cumsum(g_pos) (N+1,), ``gain_vel_sums`` = [0, cumsum(g_vel)] (N+1,): the
    increments of the partial sums Z_i and V_i are these times the joint error e. ``order`` (N,)
    (default: as stored): the oscillators' order in the partial sums (the gains' sums in that
    order too); the corrections come back in the stored rows.

    Raises ``KinematicsError`` if a partial sum of w is outside the workspace.
    """
    t1, t2, t3 = theta_measured.tolist()
    if order is None:
        order = np.arange(velocities.shape[0])
    # Z_i = p^-1(Y_i), V_i = J(Z_i)^-1 Yd_i, e = theta - Z_N; G_i J(Z_i) e and Gv_i J e + G_i H(Z_i)[e, V_i],
    # differenced: compiled (robot_kernels.partial_sum_correction)
    d_pos, d_vel, bad = partial_sum_correction(
        positions,
        velocities,
        order,
        t1,
        t2,
        t3,
        gain_pos_sums,
        gain_vel_sums,
        params.l1,
        params.l2,
        IK_MARGIN,
    )
    if bad >= 0:
        y_sum = positions[np.r_[0, 1 + order]].cumsum(axis=0)
        inverse_kinematics_rows(y_sum, params, IK_MARGIN)  # raises the error that names the row
        raise KinematicsError(f'inverse_kinematics: partial sum {bad} {y_sum[bad]!r} has no inverse')
    return d_pos, d_vel


def phi(
    z_pos: np.ndarray, z_vel: np.ndarray, omegas: np.ndarray, params: PhantomParams
) -> tuple[np.ndarray, np.ndarray]:
    """dz/dt = phi(z) of eq. (36) for the exact internal model (see module docstring)."""
    z_sum = np.cumsum(z_pos, axis=0)
    v_sum = _with_zero_row(np.cumsum(z_vel, axis=0))
    positions, _ = rho_inverse(z_pos, z_vel, params)
    ydd_sum = _with_zero_row(np.cumsum(-(omegas**2)[:, None] * positions[1:], axis=0))
    rhs = ydd_sum - hessian_product_rows(z_sum, v_sum, v_sum, params)
    dv_sum = _with_zero_row(jacobian_solve_rows(z_sum[1:], rhs[1:], params))
    dz_pos = np.vstack((np.zeros((1, 3)), z_vel))
    return dz_pos, np.diff(dv_sum, axis=0)


def joint_reference(
    positions: np.ndarray, velocities: np.ndarray, omegas: np.ndarray, params: PhantomParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R_1 z, R_2 z, Phi(z)) of eqs. (38)-(40) for z = rho(w), computed from w directly:
    theta_ref = p^-1(Q w), dtheta_ref = J^-1 dy_ref/dt, ddtheta_ref = J^-1 (d2y_ref/dt2 - H[dtheta, dtheta]).

    Raises ``KinematicsError`` if Q w is outside the workspace.
    """
    y = positions.sum(axis=0)
    yd = velocities.sum(axis=0)
    ydd = -(omegas**2) @ positions[1:]
    theta, dtheta, ddtheta = joint_motion(tuple(y.tolist()), tuple(yd.tolist()), tuple(ydd.tolist()), params)
    return np.array(theta), np.array(dtheta), np.array(ddtheta)


def linearised_joint_reference(
    z_pos: np.ndarray, z_vel: np.ndarray, omegas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R_1 z, R_2 z, ddtheta_ref) of the linearised internal model dz/dt = S z."""
    return z_pos.sum(axis=0), z_vel.sum(axis=0), -(omegas**2) @ z_pos[1:]


def gamma(z_pos: np.ndarray, z_vel: np.ndarray, omegas: np.ndarray, params: PhantomParams) -> np.ndarray:
    """gamma(z) of eq. (41) [N m] for the exact internal model: the torque that keeps the robot on
    theta_ref = R_1 z (the c(w) of eq. 33 at w = rho^-1(z))."""
    _, dz_vel = phi(z_pos, z_vel, omegas, params)
    theta = z_pos.sum(axis=0)
    dtheta = z_vel.sum(axis=0)
    return np.array(joint_torques(theta, dtheta, dz_vel.sum(axis=0), params))


__all__ = [
    'INTERNAL_MODELS',
    'gamma',
    'joint_reference',
    'linearised_joint_reference',
    'partial_sums',
    'phi',
    'rho',
    'rho_inverse',
    'rho_inverse_differential',
]
