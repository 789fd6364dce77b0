"""PHANToM 1.5 kinematics (Cavusoglu et al.), l1 = 0.215 m, l2 = 0.170 m, REP-103 base frame.

    x = sin t1 (l1 cos t2 + l2 sin t3)
    y = l2 - l2 cos t3 + l1 sin t2
    z = -l1 + cos t1 (l1 cos t2 + l2 sin t3)

p(0) = 0: the base frame's origin is the tip's home position.  The inverse has a closed form
on the branch used here (r = l1 cos t2 + l2 sin t3 > 0, |t3 - t2| < pi/2); it is singular where
cos(t2 - t3) = 0 or r = 0, and ``inverse_kinematics`` raises ``KinematicsError`` near either.
"""

from __future__ import annotations

import math

import numpy as np

from .phantom_model import DEFAULT_PARAMS, PhantomParams


class KinematicsError(ValueError):
    """A position outside the workspace, or too close to a kinematic singularity."""


def forward_kinematics(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """Tip position p(theta) [m], eq. (9)."""
    t1, t2, t3 = theta
    l1, l2 = params.l1, params.l2
    r = l1 * math.cos(t2) + l2 * math.sin(t3)
    return np.array([math.sin(t1) * r, l2 - l2 * math.cos(t3) + l1 * math.sin(t2), -l1 + math.cos(t1) * r])


def jacobian(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """J(theta) = dp/dtheta [m/rad], shape (3, 3)."""
    t1, t2, t3 = theta
    l1, l2 = params.l1, params.l2
    s1, c1 = math.sin(t1), math.cos(t1)
    r = l1 * math.cos(t2) + l2 * math.sin(t3)
    r2 = -l1 * math.sin(t2)
    r3 = l2 * math.cos(t3)
    return np.array(
        [[c1 * r, s1 * r2, s1 * r3], [0.0, l1 * math.cos(t2), l2 * math.sin(t3)], [-s1 * r, c1 * r2, c1 * r3]]
    )


def kinematic_hessian(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """Second derivatives H[i, j, k] = d^2 p_i / dtheta_j dtheta_k [m/rad^2], shape (3, 3, 3)."""
    t1, t2, t3 = theta
    l1, l2 = params.l1, params.l2
    s1, c1 = math.sin(t1), math.cos(t1)
    r = l1 * math.cos(t2) + l2 * math.sin(t3)
    r2, r3 = -l1 * math.sin(t2), l2 * math.cos(t3)
    r22, r33 = -l1 * math.cos(t2), -l2 * math.sin(t3)
    h = np.zeros((3, 3, 3))
    h[0] = [[-s1 * r, c1 * r2, c1 * r3], [c1 * r2, s1 * r22, 0.0], [c1 * r3, 0.0, s1 * r33]]
    h[1, 1, 1] = -l1 * math.sin(t2)
    h[1, 2, 2] = l2 * math.cos(t3)
    h[2] = [[-c1 * r, -s1 * r2, -s1 * r3], [-s1 * r2, c1 * r22, 0.0], [-s1 * r3, 0.0, c1 * r33]]
    return h


def jacobian_derivative(
    theta: np.ndarray, dtheta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """dJ/dt = sum_k dJ/dtheta_k dtheta_k [m/s per rad], shape (3, 3)."""
    return np.einsum('ijk,k->ij', kinematic_hessian(theta, params), np.asarray(dtheta, dtype=float))


def inverse_kinematics(
    position: np.ndarray, params: PhantomParams = DEFAULT_PARAMS, singularity_margin: float = 1e-3
) -> np.ndarray:
    """Closed-form theta = p^-1(position) [rad] on the branch r > 0, |t3 - t2| < pi/2.

    Raises:
        KinematicsError: the position is non-finite, outside the workspace, or within
            ``singularity_margin`` of a singularity (|cos(t2 - t3)| or r / l1 below it).
    """
    x, y, z = (float(v) for v in position)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise KinematicsError(f'inverse_kinematics: non-finite position {position!r}')
    l1, l2 = params.l1, params.l2
    zc = z + l1
    r = math.hypot(x, zc)
    if r < singularity_margin * l1:
        raise KinematicsError(
            f'inverse_kinematics: position {position!r} is at the shoulder singularity '
            f'(l1 cos t2 + l2 sin t3 = {r:.3e} m)'
        )
    t1 = math.atan2(x, zc)
    h = y - l2
    s = (r * r + h * h - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if abs(s) >= 1.0:
        raise KinematicsError(
            f'inverse_kinematics: position {position!r} is outside the workspace '
            f'(sin(t3 - t2) would be {s:.6f})'
        )
    cd = math.sqrt(1.0 - s * s)
    if cd < singularity_margin:
        raise KinematicsError(
            f'inverse_kinematics: position {position!r} is at the elbow singularity (cos(t2 - t3) = {cd:.3e})'
        )
    a = l1 + l2 * s
    b = l2 * cd
    den = a * a + b * b
    t2 = math.atan2((b * r + a * h) / den, (a * r - b * h) / den)
    t3 = t2 + math.asin(s)
    return np.array([t1, t2, t3])


__all__ = [
    'KinematicsError',
    'forward_kinematics',
    'inverse_kinematics',
    'jacobian',
    'jacobian_derivative',
    'kinematic_hessian',
]
