"""PHANToM 1.5 kinematics evaluated on many configurations at once (rows of an (n, 3) array).

The same closed forms as ``robot_sim_pkg.core.kinematics`` (which they are tested against),
vectorised because the joint-space internal model of eq. (35) needs the kinematics at the N + 1
partial sums z_0 + ... + z_i every sensor sample.
"""

from __future__ import annotations

import numpy as np

from robot_sim_pkg.core.kinematics import KinematicsError
from robot_sim_pkg.core.phantom_model import PhantomParams


def forward_kinematics_rows(theta: np.ndarray, params: PhantomParams) -> np.ndarray:
    """p(theta) for each row of ``theta`` (n, 3) [rad] -> (n, 3) [m], eq. (9)."""
    t1, t2, t3 = theta[:, 0], theta[:, 1], theta[:, 2]
    r = params.l1 * np.cos(t2) + params.l2 * np.sin(t3)
    out = np.empty_like(theta)
    out[:, 0] = np.sin(t1) * r
    out[:, 1] = params.l2 - params.l2 * np.cos(t3) + params.l1 * np.sin(t2)
    out[:, 2] = np.cos(t1) * r - params.l1
    return out


def jacobian_rows(theta: np.ndarray, params: PhantomParams) -> np.ndarray:
    """J(theta) for each row -> (n, 3, 3) [m/rad]."""
    l1, l2 = params.l1, params.l2
    t1, t2, t3 = theta[:, 0], theta[:, 1], theta[:, 2]
    s1, c1 = np.sin(t1), np.cos(t1)
    s2, c2 = np.sin(t2), np.cos(t2)
    s3, c3 = np.sin(t3), np.cos(t3)
    r = l1 * c2 + l2 * s3
    r2 = -l1 * s2
    r3 = l2 * c3
    out = np.zeros((theta.shape[0], 3, 3))
    out[:, 0, 0] = c1 * r
    out[:, 0, 1] = s1 * r2
    out[:, 0, 2] = s1 * r3
    out[:, 1, 1] = l1 * c2
    out[:, 1, 2] = l2 * s3
    out[:, 2, 0] = -s1 * r
    out[:, 2, 1] = c1 * r2
    out[:, 2, 2] = c1 * r3
    return out


def second_derivative_rows(
    theta: np.ndarray, a: np.ndarray, b: np.ndarray, params: PhantomParams
) -> np.ndarray:
    """sum_jk d^2 p / dtheta_j dtheta_k a_j b_k for each row (the Hessian H[a, b]) -> (n, 3) [m].

    With a = b = dtheta this is dJ/dt dtheta, the velocity-product term of the tip acceleration.
    """
    l1, l2 = params.l1, params.l2
    t1, t2, t3 = theta[:, 0], theta[:, 1], theta[:, 2]
    s1, c1 = np.sin(t1), np.cos(t1)
    s2, c2 = np.sin(t2), np.cos(t2)
    s3, c3 = np.sin(t3), np.cos(t3)
    r = l1 * c2 + l2 * s3
    dr_a = -l1 * s2 * a[:, 1] + l2 * c3 * a[:, 2]
    dr_b = -l1 * s2 * b[:, 1] + l2 * c3 * b[:, 2]
    ddr = -l1 * c2 * a[:, 1] * b[:, 1] - l2 * s3 * a[:, 2] * b[:, 2]
    a1b1 = a[:, 0] * b[:, 0]
    cross = a[:, 0] * dr_b + b[:, 0] * dr_a
    out = np.empty_like(theta)
    out[:, 0] = -s1 * r * a1b1 + c1 * cross + s1 * ddr
    out[:, 1] = l2 * c3 * a[:, 2] * b[:, 2] - l1 * s2 * a[:, 1] * b[:, 1]
    out[:, 2] = -c1 * r * a1b1 - s1 * cross + c1 * ddr
    return out


def inverse_kinematics_rows(
    position: np.ndarray, params: PhantomParams, singularity_margin: float = 1e-3
) -> np.ndarray:
    """Closed-form p^-1 for each row of ``position`` (n, 3) [m] -> (n, 3) [rad].

    Same branch as ``robot_sim_pkg.core.kinematics.inverse_kinematics``.

    Raises:
        KinematicsError: a row is non-finite, outside the workspace or near a singularity.
    """
    l1, l2 = params.l1, params.l2
    x, y, z = position[:, 0], position[:, 1], position[:, 2]
    if not np.all(np.isfinite(position)):
        raise KinematicsError(f'inverse_kinematics: non-finite position(s) {position!r}')
    zc = z + l1
    r = np.hypot(x, zc)
    h = y - l2
    s = (r * r + h * h - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if np.any(r < singularity_margin * l1):
        raise KinematicsError(f'inverse_kinematics: position(s) {position!r} at the shoulder singularity')
    if np.any(np.abs(s) >= 1.0):
        raise KinematicsError(f'inverse_kinematics: position(s) {position!r} outside the workspace')
    cd = np.sqrt(1.0 - s * s)
    if np.any(cd < singularity_margin):
        raise KinematicsError(f'inverse_kinematics: position(s) {position!r} at the elbow singularity')
    a = l1 + l2 * s
    b = l2 * cd
    out = np.empty_like(position)
    out[:, 0] = np.arctan2(x, zc)
    out[:, 1] = np.arctan2(b * r + a * h, a * r - b * h)
    out[:, 2] = out[:, 1] + np.arcsin(s)
    return out


__all__ = ['forward_kinematics_rows', 'inverse_kinematics_rows', 'jacobian_rows', 'second_derivative_rows']
