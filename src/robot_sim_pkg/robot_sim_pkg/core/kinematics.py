"""PHANToM 1.5 kinematics (Cavusoglu et al.), l1 = 0.215 m, l2 = 0.170 m, REP-103 base frame.

    x = sin t1 (l1 cos t2 + l2 sin t3)
    y = l2 - l2 cos t3 + l1 sin t2
    z = -l1 + cos t1 (l1 cos t2 + l2 sin t3)

p(0) = 0: the base frame's origin is the tip's home position.  The inverse has a closed form
on the branch used here (r = l1 cos t2 + l2 sin t3 > 0, |t3 - t2| < pi/2); it is singular where
cos(t2 - t3) = 0 or r = 0, and ``inverse_kinematics`` raises ``KinematicsError`` near either.

One implementation of each formula, two kinds of entry point:

* the ``*_terms`` functions hold the formulas. They take the configuration terms of an
  ``ArmTerms`` (sin t1, cos t1, the reach r and its derivatives) and vectors by components, and
  use arithmetic only, so the same code runs on Python floats (``arm_terms``: one configuration,
  no numpy per-call overhead -- the controllers' per-step budget) and on numpy arrays
  (``arm_terms_rows``: the columns of an (n, 3) array of configurations); components may
  broadcast (one vector against many configurations).
* scalar entry points take one configuration theta [rad] as a float triple, list or (3,) array
  (``Vector3``: ``forward_kinematics``,
  ``jacobian``, ``kinematic_hessian``, ``jacobian_derivative``, ``hessian_product``,
  ``inverse_kinematics``, ``joint_motion``); batch entry points (``*_rows``) take rows of an
  (n, 3) array (the internal model's N + 1 partial sums of eq. 35, the metrics).

The matrix forms are built from the same terms (J = [J e_1, J e_2, J e_3], H_ijk = H[e_j, e_k]_i).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Generic, NamedTuple, TypeVar

import numpy as np

from tracking_common_pkg.core.types import FloatTriple, Vector3

from .phantom_model import DEFAULT_PARAMS, PhantomParams
from .robot_kernels import inverse_position as _compiled_inverse
from .robot_kernels import joint_motion as _compiled_joint_motion

#: What the terms are: Python floats (one configuration) or numpy arrays (many).
_Terms = TypeVar('_Terms', float, np.ndarray)
_UNIT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
#: ``joint_motion``'s singularity margin (``inverse_kinematics``' default)
MOTION_MARGIN = 1e-3


class KinematicsError(ValueError):
    """A position outside the workspace, or too close to a kinematic singularity."""


class ArmTerms(NamedTuple, Generic[_Terms]):
    """The configuration terms every formula below is written in: floats (one configuration,
    ``ArmTerms[float]``) or arrays (many, ``ArmTerms[np.ndarray]``).

    s1, c1 = sin t1, cos t1; r = l1 cos t2 + l2 sin t3 (the tip's distance from the t1 axis);
    r2 = dr/dt2 = -l1 sin t2, r3 = dr/dt3 = l2 cos t3; y2 = dy/dt2 = l1 cos t2, y3 = dy/dt3 = l2 sin t3.
    """

    s1: _Terms
    c1: _Terms
    r: _Terms
    r2: _Terms
    r3: _Terms
    y2: _Terms
    y3: _Terms


def _arm_terms(s1, c1, s2, c2, s3, c3, params: PhantomParams) -> ArmTerms:
    l1, l2 = params.l1, params.l2
    y2, y3 = l1 * c2, l2 * s3
    return ArmTerms(s1, c1, y2 + y3, -l1 * s2, l2 * c3, y2, y3)  # r = l1 c2 + l2 s3


def arm_terms(theta: Vector3, params: PhantomParams = DEFAULT_PARAMS) -> ArmTerms[float]:
    """``ArmTerms`` of one configuration (3,) [rad], in Python floats (math.sin / cos)."""
    t1, t2, t3 = theta
    return _arm_terms(
        math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2), math.sin(t3), math.cos(t3), params
    )


def arm_terms_rows(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> ArmTerms[np.ndarray]:
    """``ArmTerms`` of each row of ``theta`` (n, 3) [rad], as (n,) arrays."""
    t1, t2, t3 = theta[:, 0], theta[:, 1], theta[:, 2]
    return _arm_terms(np.sin(t1), np.cos(t1), np.sin(t2), np.cos(t2), np.sin(t3), np.cos(t3), params)


# -- the formulas ---------------------------------------------------------------------------------
def tip_position_terms(arm: ArmTerms, params: PhantomParams) -> tuple:
    """p(theta) of eq. (9) [m], by components: (s1 r, l2 - l2 cos t3 + l1 sin t2, c1 r - l1)."""
    return arm.s1 * arm.r, params.l2 - arm.r3 - arm.r2, arm.c1 * arm.r - params.l1


def jacobian_product_terms(arm: ArmTerms, a) -> tuple:
    """J(theta) a [m/rad times a], by components; J has rows [c1 r, s1 r2, s1 r3], [0, y2, y3],
    [-s1 r, c1 r2, c1 r3]."""
    s1, c1, r, r2, r3, y2, y3 = arm
    a1, a2, a3 = a
    dr = r2 * a2 + r3 * a3
    return c1 * r * a1 + s1 * dr, y2 * a2 + y3 * a3, -s1 * r * a1 + c1 * dr


def jacobian_solve_terms(arm: ArmTerms, v) -> tuple:
    """J(theta)^-1 v, by J's structure: rotating rows 1 and 3 by t1 gives [r, 0, 0] and [0, r2, r3],
    so the first component is (c1 v_x - s1 v_z) / r and the others solve a 2x2 system with
    determinant r2 y3 - r3 y2 = -l1 l2 cos(t2 - t3) (non-zero away from the singularities
    ``inverse_kinematics`` rejects)."""
    s1, c1, r, r2, r3, y2, y3 = arm
    v1, v2, v3 = v
    det = r2 * y3 - r3 * y2
    va = c1 * v1 - s1 * v3
    vb = s1 * v1 + c1 * v3
    return va / r, (vb * y3 - r3 * v2) / det, (r2 * v2 - y2 * vb) / det


def hessian_product_terms(arm: ArmTerms, a, b) -> tuple:
    """H(theta)[a, b] = sum_jk d^2 p / dtheta_j dtheta_k a_j b_k [m], by components (the second
    derivatives of r are d2r/dt2^2 = -y2, d2r/dt3^2 = -y3, of y: d2y/dt2^2 = r2, d2y/dt3^2 = r3).

    With a = b = dtheta this is dJ/dt dtheta, the velocity-product term of the tip acceleration.
    """
    s1, c1, r, r2, r3, y2, y3 = arm
    a1, a2, a3 = a
    b1, b2, b3 = b
    dr_a = r2 * a2 + r3 * a3
    dr_b = r2 * b2 + r3 * b3
    ddr = -y2 * a2 * b2 - y3 * a3 * b3
    cross = a1 * dr_b + b1 * dr_a
    return (
        -s1 * r * a1 * b1 + c1 * cross + s1 * ddr,
        r3 * a3 * b3 + r2 * a2 * b2,
        -c1 * r * a1 * b1 - s1 * cross + c1 * ddr,
    )


_FLOAT_MATH = SimpleNamespace(
    hypot=math.hypot,
    atan2=math.atan2,
    sqrt=math.sqrt,
    asin=math.asin,
    first=lambda bad: 0 if bad else None,
    pick=lambda value, i: value,
)
_ARRAY_MATH = SimpleNamespace(
    hypot=np.hypot,
    atan2=np.arctan2,
    sqrt=np.sqrt,
    asin=np.arcsin,
    first=lambda bad: int(np.argmax(bad)) if bad.any() else None,  # (the method: no dispatch)
    pick=lambda value, i: value[i],
)


def _inverse_kinematics_terms(x, y, z, position, params: PhantomParams, margin: float, xp) -> tuple:
    """The closed-form p^-1 by components (``xp``: math on floats or numpy on arrays)."""
    l1, l2 = params.l1, params.l2
    zc = z + l1
    r = xp.hypot(x, zc)
    i = xp.first(r < margin * l1)
    if i is not None:
        raise KinematicsError(
            f'inverse_kinematics: position {xp.pick(position, i)!r} is at the shoulder singularity '
            f'(l1 cos t2 + l2 sin t3 = {xp.pick(r, i):.3e} m)'
        )
    h = y - l2
    s = (r * r + h * h - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    i = xp.first(abs(s) >= 1.0)
    if i is not None:
        raise KinematicsError(
            f'inverse_kinematics: position {xp.pick(position, i)!r} is outside the workspace '
            f'(sin(t3 - t2) would be {xp.pick(s, i):.6f})'
        )
    cd = xp.sqrt(1.0 - s * s)
    i = xp.first(cd < margin)
    if i is not None:
        raise KinematicsError(
            f'inverse_kinematics: position {xp.pick(position, i)!r} is at the elbow singularity '
            f'(cos(t2 - t3) = {xp.pick(cd, i):.3e})'
        )
    a = l1 + l2 * s
    b = l2 * cd
    t2 = xp.atan2(b * r + a * h, a * r - b * h)
    return xp.atan2(x, zc), t2, t2 + xp.asin(s)


# -- one configuration ----------------------------------------------------------------------------
def forward_kinematics(theta: Vector3, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """Tip position p(theta) [m], eq. (9)."""
    return np.array(tip_position_terms(arm_terms(theta, params), params))


def jacobian(theta: Vector3, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """J(theta) = dp/dtheta [m/rad], shape (3, 3)."""
    arm = arm_terms(theta, params)
    columns = [jacobian_product_terms(arm, e) for e in _UNIT]
    return np.array(columns).T.copy()


def hessian_product(
    theta: Vector3, a: Vector3, b: Vector3, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """H(theta)[a, b] [m] (``hessian_product_terms``); with a = b = dtheta: dJ/dt dtheta."""
    return np.array(hessian_product_terms(arm_terms(theta, params), tuple(a), tuple(b)))


def kinematic_hessian(theta: Vector3, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """Second derivatives H[i, j, k] = d^2 p_i / dtheta_j dtheta_k [m/rad^2], shape (3, 3, 3)."""
    arm = arm_terms(theta, params)
    h = np.array([[hessian_product_terms(arm, ej, ek) for ek in _UNIT] for ej in _UNIT])
    return h.transpose(2, 0, 1).copy()


def jacobian_derivative(
    theta: Vector3, dtheta: Vector3, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """dJ/dt = sum_k dJ/dtheta_k dtheta_k [m/s per rad], shape (3, 3): column k is H[e_k, dtheta]."""
    arm = arm_terms(theta, params)
    w = tuple(float(v) for v in dtheta)
    return np.array([hessian_product_terms(arm, e, w) for e in _UNIT]).T.copy()


def inverse_kinematics(
    position: Vector3, params: PhantomParams = DEFAULT_PARAMS, singularity_margin: float = 1e-3
) -> np.ndarray:
    """Closed-form theta = p^-1(position) [rad] on the branch r > 0, |t3 - t2| < pi/2.

    Raises:
        KinematicsError: the position is non-finite, outside the workspace, or within
            ``singularity_margin`` of a singularity (|cos(t2 - t3)| or r / l1 below it).
    """
    return np.array(_inverse_kinematics_floats(position, params, singularity_margin))


def inverse_kinematics_values(
    x: float, y: float, z: float, params: PhantomParams = DEFAULT_PARAMS, singularity_margin: float = 1e-3
) -> FloatTriple:
    """``inverse_kinematics`` of the position (x, y, z) [m] given as Python floats, as floats
    [rad]: compiled (``robot_kernels.inverse_position``, the regulator's observer at every heart
    sample; to 5e-15 relative, CPython's math.hypot being its own). Raises as it does."""
    t1, t2, t3, ok = _compiled_inverse(x, y, z, params.l1, params.l2, singularity_margin)
    if not ok:
        _inverse_kinematics_floats((x, y, z), params, singularity_margin)  # raises the error that says why
        raise KinematicsError(f'inverse_kinematics: no inverse for {(x, y, z)!r}')
    return t1, t2, t3


def _inverse_kinematics_floats(
    position: Vector3, params: PhantomParams, singularity_margin: float
) -> FloatTriple:
    x, y, z = (float(v) for v in position)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise KinematicsError(f'inverse_kinematics: non-finite position {position!r}')
    return _inverse_kinematics_terms(x, y, z, position, params, singularity_margin, _FLOAT_MATH)


def joint_motion(
    y: Vector3, yd: Vector3, ydd: Vector3, params: PhantomParams
) -> tuple[FloatTriple, FloatTriple, FloatTriple]:
    """Joint position, velocity and acceleration that move the tip along (y, dy/dt, d2y/dt2), in
    Python floats (the control step's path):

    theta = p^-1(y),  dtheta = J^-1 dy/dt,  ddtheta = J^-1 (d2y/dt2 - H[dtheta, dtheta])  (eqs. 38-40).

    Compiled (``robot_kernels.joint_motion``: ``inverse_kinematics``, ``jacobian_solve_terms`` and
    ``hessian_product_terms`` on floats; to 5e-15 relative, CPython's math.hypot being its own).

    Raises:
        KinematicsError: y outside the workspace or near a singularity (``inverse_kinematics``'s
            margin keeps J invertible).
    """
    (y1, y2, y3), (v1, v2, v3), (a1, a2, a3) = y, yd, ydd
    theta, dtheta, ddtheta, ok = _compiled_joint_motion(
        y1, y2, y3, v1, v2, v3, a1, a2, a3, params.l1, params.l2, MOTION_MARGIN
    )
    if not ok:
        _inverse_kinematics_floats(y, params, MOTION_MARGIN)  # raises the error that says why
        raise KinematicsError(f'joint_motion: no inverse kinematics for {y!r}')
    return theta, dtheta, ddtheta


# -- many configurations (rows) -------------------------------------------------------------------
def _columns(rows: np.ndarray) -> tuple:
    return rows[..., 0], rows[..., 1], rows[..., 2]


def forward_kinematics_rows(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """p(theta) for each row of ``theta`` (n, 3) [rad] -> (n, 3) [m], eq. (9)."""
    return np.column_stack(tip_position_terms(arm_terms_rows(theta, params), params))


def jacobian_rows(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """J(theta) for each row -> (n, 3, 3) [m/rad]."""
    arm = ArmTerms(*(v[:, None] for v in arm_terms_rows(theta, params)))
    unit = tuple(np.array(e) for e in _UNIT)  # the components of e_1, e_2, e_3 side by side
    return np.stack(jacobian_product_terms(arm, unit), axis=1)


def jacobian_product_rows(
    theta: np.ndarray, a: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """J(theta_n) a_n for each row (``a`` (n, 3), or (3,) for one vector) -> (n, 3)."""
    return np.column_stack(jacobian_product_terms(arm_terms_rows(theta, params), _columns(a)))


def jacobian_solve_rows(
    theta: np.ndarray, v: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """J(theta_n)^-1 v_n for each row -> (n, 3) (``jacobian_solve_terms``)."""
    return np.column_stack(jacobian_solve_terms(arm_terms_rows(theta, params), _columns(v)))


def hessian_product_rows(
    theta: np.ndarray, a: np.ndarray, b: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """H(theta_n)[a_n, b_n] for each row -> (n, 3) [m]; a = b = dtheta gives dJ/dt dtheta."""
    return np.column_stack(hessian_product_terms(arm_terms_rows(theta, params), _columns(a), _columns(b)))


def inverse_kinematics_rows(
    position: np.ndarray, params: PhantomParams = DEFAULT_PARAMS, singularity_margin: float = 1e-3
) -> np.ndarray:
    """Closed-form p^-1 for each row of ``position`` (n, 3) [m] -> (n, 3) [rad].

    Same branch and checks as ``inverse_kinematics`` (the message names the first bad row).

    Raises:
        KinematicsError: a row is non-finite, outside the workspace or near a singularity.
    """
    if not np.isfinite(position).all():
        raise KinematicsError(f'inverse_kinematics: non-finite position(s) {position!r}')
    x, y, z = _columns(position)
    t1, t2, t3 = _inverse_kinematics_terms(x, y, z, position, params, singularity_margin, _ARRAY_MATH)
    out = np.empty((t1.shape[0], 3))  # = np.column_stack, without its wrapper's cost
    out[:, 0] = t1
    out[:, 1] = t2
    out[:, 2] = t3
    return out


__all__ = [
    'MOTION_MARGIN',
    'ArmTerms',
    'KinematicsError',
    'arm_terms',
    'arm_terms_rows',
    'forward_kinematics',
    'forward_kinematics_rows',
    'hessian_product',
    'hessian_product_rows',
    'hessian_product_terms',
    'inverse_kinematics',
    'inverse_kinematics_rows',
    'inverse_kinematics_values',
    'jacobian',
    'jacobian_derivative',
    'jacobian_product_rows',
    'jacobian_product_terms',
    'jacobian_rows',
    'jacobian_solve_rows',
    'jacobian_solve_terms',
    'joint_motion',
    'kinematic_hessian',
    'tip_position_terms',
]
