"""PHANToM 1.5 rigid-body model of eq. (6): M(theta) ddtheta + C(theta, dtheta) dtheta + N(theta) = tau.

Inertia terms follow Table 1 / Table 2 of the source paper (which match Cavusoglu et al. with
I3 = A4/2).  The Coriolis matrix is *derived* from M by Christoffel symbols of the first kind, so
the Coriolis terms the paper leaves undefined (J0, J1) are

    J0 = I1 sin 2t2 + I3 sin t2 sin t3,     J1 = I2 sin 2t3 - I3 cos t2 cos t3,

and Table 1's sign error in C32 is not reproduced: C32 = -I3 cos(t2 - t3) dt2, which keeps
Mdot - 2C skew-symmetric.

Gravity has two documented forms (``PhantomParams.gravity_form``):

* ``'kinematic'`` (default): N2 = T0 cos t2, N3 = T1 sin t3 -- the form consistent with the y-up
  forward kinematics (link 2 hangs along -y at t3 = 0, so its gravity torque vanishes there),
  as in Cavusoglu's original model.
* ``'paper_table'``: N2 = T0 cos t2, N3 = T1 cos t3, exactly as printed in Table 1.

The signs and magnitudes of T0, T1 are configuration values (Table 2 gives +162.30e-4 and
+734.47e-4 N m; Cavusoglu identified both negative, i.e. over-counterbalanced links).

All functions are pure: arrays in, arrays out, SI units (rad, rad/s, N m, kg m^2).
"""

from __future__ import annotations

from collections.abc import Callable
import math
from math import cos, sin

import numpy as np

from tracking_common_pkg.core.types import FloatTriple, Vector3

# PhantomParams lives in phantom_params; imported from here as before
from .phantom_params import GRAVITY_FORMS as GRAVITY_FORMS
from .phantom_params import PhantomParams, _constants, kernel_constants
from .robot_kernels import accelerations as _compiled_accelerations
from .robot_kernels import torques_and_inertia as _compiled_torques_and_inertia

DEFAULT_PARAMS = PhantomParams()


def _dynamics_terms(t2, t3, w1, w2, w3, params: PhantomParams, xp=math) -> tuple:
    """The configuration-dependent terms of eq. (6) (theta1 does not enter), by components:

        M11 = I0 + I1 cos 2t2 + I2 cos 2t3 + 2 I3 cos t2 sin t3,   M23 = -I3 sin(t2 - t3),
        a = dM11/dt2 = -2 I1 sin 2t2 - 2 I3 sin t2 sin t3,  b = dM11/dt3 = -2 I2 sin 2t3 + 2 I3 cos t2 cos t3,
        dM23/dt3 = -dM23/dt2 = I3 cos(t2 - t3),  N2 = T0 cos t2,  N3 = T1 sin t3 (or cos t3),

    and C(theta, dtheta) dtheta = (h1, h2, h3) expanded from the Christoffel symbols of M:

        h1 = (a dt2 + b dt3) dt1,  h2 = I3 cos(t2 - t3) dt3^2 - a dt1^2 / 2,  h3 = -I3 cos(t2 - t3) dt2^2 - b dt1^2 / 2.

    Returns (M11, M23, a, b, I3 cos(t2 - t3), h1, h2, h3, N2, N3) as floats (``xp = math``: one
    configuration, no numpy per-call overhead) or arrays (``xp = numpy``: many); M22 = I4 and
    M33 = I5 are constants.
    """
    i0, i1, i2, i3, _, _ = params.inertia
    g0, g1 = params.gravity
    s2, c2 = xp.sin(t2), xp.cos(t2)
    s3, c3 = xp.sin(t3), xp.cos(t3)
    m11 = i0 + i1 * xp.cos(2.0 * t2) + i2 * xp.cos(2.0 * t3) + 2.0 * i3 * c2 * s3
    m23 = -i3 * xp.sin(t2 - t3)
    a = -2.0 * i1 * xp.sin(2.0 * t2) - 2.0 * i3 * s2 * s3
    b = -2.0 * i2 * xp.sin(2.0 * t3) + 2.0 * i3 * c2 * c3
    i3_cd = i3 * xp.cos(t2 - t3)
    w1_sq = w1 * w1
    h1 = (a * w2 + b * w3) * w1
    h2 = i3_cd * w3 * w3 - 0.5 * a * w1_sq
    h3 = -i3_cd * w2 * w2 - 0.5 * b * w1_sq
    n3 = g1 * (s3 if params.gravity_form == 'kinematic' else c3)
    return m11, m23, a, b, i3_cd, h1, h2, h3, g0 * c2, n3


def _torque_terms(t2, t3, w, acc, params: PhantomParams, xp=math) -> tuple:
    """tau = M ddtheta + C dtheta + N by components (floats or arrays, as ``_dynamics_terms``)."""
    w1, w2, w3 = w  # not f(*w, params): mypy cannot know w has 3 entries ("too many arguments")
    m11, m23, _, _, _, h1, h2, h3, n2, n3 = _dynamics_terms(t2, t3, w1, w2, w3, params, xp)
    a1, a2, a3 = acc
    _, _, _, _, i4, i5 = params.inertia
    return m11 * a1 + h1, i4 * a2 + m23 * a3 + h2 + n2, m23 * a2 + i5 * a3 + h3 + n3


def inertia_matrix(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """M(theta) of eq. (6), Table 1 [kg m^2]."""
    _, t2, t3 = theta
    m11, m23 = _dynamics_terms(t2, t3, 0.0, 0.0, 0.0, params)[:2]
    _, _, _, _, i4, i5 = params.inertia
    return np.array([[m11, 0.0, 0.0], [0.0, i4, m23], [0.0, m23, i5]])


def inertia_partials(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """dM/dtheta_k stacked as an array of shape (3, 3, 3): ``out[k] = dM/dtheta_k``."""
    _, t2, t3 = theta
    _, _, a, b, i3_cd = _dynamics_terms(t2, t3, 0.0, 0.0, 0.0, params)[:5]
    out = np.zeros((3, 3, 3))
    out[1, 0, 0] = a
    out[2, 0, 0] = b
    out[1, 1, 2] = out[1, 2, 1] = -i3_cd
    out[2, 1, 2] = out[2, 2, 1] = i3_cd
    return out


def coriolis_matrix(
    theta: np.ndarray, dtheta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """C(theta, dtheta) from Christoffel symbols of M [N m s]; Mdot - 2C is skew-symmetric.

    C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k (the general definition, the
    reference the closed form ``_dynamics_terms`` of ``joint_torques`` is tested against).
    """
    dm = inertia_partials(theta, params)  # dm[k, i, j] = dM_ij / dq_k
    dq = np.asarray(dtheta, dtype=float)
    term1 = np.einsum('kij,k->ij', dm, dq)
    term2 = np.einsum('jik,k->ij', dm, dq)  # dM_ik/dq_j
    term3 = np.einsum('ijk,k->ij', dm, dq)  # dM_jk/dq_i
    return 0.5 * (term1 + term2 - term3)


def gravity_vector(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """N(theta) of eq. (6) [N m] in the configured ``gravity_form``."""
    _, t2, t3 = theta
    return np.array([0.0, *_dynamics_terms(t2, t3, 0.0, 0.0, 0.0, params)[8:]])


def gravity_torques(theta: Vector3, params: PhantomParams = DEFAULT_PARAMS) -> FloatTriple:
    """N(theta) of eq. (6) [N m] in Python floats (``gravity_vector`` without arrays)."""
    _, t2, t3 = theta
    c = _constants(params)
    return 0.0, c.g0 * cos(t2), c.g1 * (sin(t3) if c.kinematic else cos(t3))


def gravity_vector_rows(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """N(theta) for each row of ``theta`` (n, 3) [rad] -> (n, 3) [N m]."""
    theta = np.asarray(theta, dtype=float).reshape(-1, 3)
    n2, n3 = _dynamics_terms(theta[:, 1], theta[:, 2], 0.0, 0.0, 0.0, params, np)[8:]
    return np.column_stack((np.zeros(theta.shape[0]), n2, n3))


def gravity_hold_torque(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> np.ndarray:
    """The safe command: gravity compensation at ``theta``, clipped to the peak limits [N m]."""
    peak = np.asarray(params.torque_peak)
    return np.clip(gravity_vector(theta, params), -peak, peak)


def inverse_dynamics(
    theta: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """tau = M ddtheta + C dtheta + N (eq. 6, and the feedforward c(w) of eq. 33) [N m], in matrix
    form (C from the Christoffel symbols): the reference ``joint_torques`` is tested against."""
    dq = np.asarray(dtheta, dtype=float)
    return (
        inertia_matrix(theta, params) @ np.asarray(ddtheta, dtype=float)
        + coriolis_matrix(theta, dq, params) @ dq
        + gravity_vector(theta, params)
    )


def joint_torques(
    theta: Vector3, dtheta: Vector3, ddtheta: Vector3, params: PhantomParams = DEFAULT_PARAMS
) -> FloatTriple:
    """tau = M ddtheta + C dtheta + N (eqs. 6, 33, 41) in scalars [N m]: ``inverse_dynamics`` for one
    configuration without numpy's per-call overhead (the controllers' per-step budget)."""
    return joint_torques_and_inertia(theta, dtheta, ddtheta, params)[0]


def joint_torques_and_inertia(
    theta: Vector3, dtheta: Vector3, ddtheta: Vector3, params: PhantomParams = DEFAULT_PARAMS
) -> tuple[FloatTriple, float, float]:
    """(``joint_torques``, M11, M23): the torques and the configuration-dependent entries of M(theta)
    (``inertia_matrix``'s; M22 = I4, M33 = I5) from one evaluation of the trigonometric terms:
    ``_torque_terms`` written out and compiled (``robot_kernels.torques_and_inertia``; the same
    operations in the same order, test_phantom_model.py checks the bits)."""
    _, t2, t3 = theta
    w1, w2, w3 = dtheta
    a1, a2, a3 = ddtheta
    return _compiled_torques_and_inertia(kernel_constants(params), t2, t3, w1, w2, w3, a1, a2, a3)


def joint_torques_rows(
    theta: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """``joint_torques`` for each row of ``theta``, ``dtheta``, ``ddtheta`` (n, 3) -> (n, 3) [N m]."""
    theta, dtheta, ddtheta = (np.asarray(v, dtype=float).reshape(-1, 3) for v in (theta, dtheta, ddtheta))
    terms = _torque_terms(theta[:, 1], theta[:, 2], dtheta.T, ddtheta.T, params, np)
    return np.column_stack(terms)


def forward_dynamics(
    t: float, x: np.ndarray, u: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """State derivative of eqs. (7)-(8) for x = [theta, dtheta] (6,) and joint torque u = tau (3,).

    ``t`` is unused (the model is time invariant) but kept for the ``f(t, x, u, params)``
    convention.
    """
    del t
    theta = x[:3]
    dtheta = x[3:6]
    rhs = (
        np.asarray(u, dtype=float)
        - coriolis_matrix(theta, dtheta, params) @ dtheta
        - gravity_vector(theta, params)
    )
    ddtheta = np.linalg.solve(inertia_matrix(theta, params), rhs)
    return np.concatenate((dtheta, ddtheta))


def kinetic_energy(theta: np.ndarray, dtheta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> float:
    """1/2 dtheta^T M(theta) dtheta [J]."""
    dq = np.asarray(dtheta, dtype=float)
    return 0.5 * float(dq @ inertia_matrix(theta, params) @ dq)


def joint_accelerations(
    t2: float,
    t3: float,
    w1: float,
    w2: float,
    w3: float,
    u1: float,
    u2: float,
    u3: float,
    params: PhantomParams = DEFAULT_PARAMS,
) -> tuple[float, float, float]:
    """ddtheta = M^-1 (tau - C dtheta - N) of eq. (8) in scalars [rad/s^2] (theta1 does not enter).

    M is solved by its block structure (M11 alone, then the 2x2 (t2, t3) block by Cramer's rule),
    compiled (``robot_kernels.accelerations``). Agrees with ``forward_dynamics`` to rounding
    (test_phantom_model.py: 1e-12 relative) and with the generic ``_dynamics_terms`` to the bit;
    the plant integrates with it.
    """
    return _compiled_accelerations(kernel_constants(params), t2, t3, w1, w2, w3, u1, u2, u3)


def accelerations_kernel(params: PhantomParams) -> Callable[..., tuple[float, float, float]]:
    """``joint_accelerations`` with ``params`` bound: f(t2, t3, w1, w2, w3, u1, u2, u3) -> ddtheta
    [rad/s^2], for callers evaluating eq. (8) many times with one robot (the robot's constants
    computed once)."""
    constants = kernel_constants(params)

    def accelerations(
        t2: float, t3: float, w1: float, w2: float, w3: float, u1: float, u2: float, u3: float
    ) -> tuple[float, float, float]:
        return _compiled_accelerations(constants, t2, t3, w1, w2, w3, u1, u2, u3)

    return accelerations


def forward_dynamics_closed_form(
    t: float, x: np.ndarray, u: np.ndarray, params: PhantomParams = DEFAULT_PARAMS
) -> np.ndarray:
    """The same state derivative as ``forward_dynamics`` (eqs. 7-8) via ``joint_accelerations``."""
    del t
    _, t2, t3, w1, w2, w3 = (float(v) for v in x)
    u1, u2, u3 = (float(v) for v in u)
    return np.array([w1, w2, w3, *joint_accelerations(t2, t3, w1, w2, w3, u1, u2, u3, params)])


def potential_energy(theta: np.ndarray, params: PhantomParams = DEFAULT_PARAMS) -> float:
    """V(theta) with dV/dtheta = N(theta) [J] (defined up to a constant; V(0) = 0 for 'kinematic').

    'kinematic': V = T0 sin t2 + T1 (1 - cos t3); 'paper_table': V = T0 sin t2 + T1 sin t3.
    """
    _, t2, t3 = theta
    t0, t1 = params.gravity
    v3 = t1 * (1.0 - math.cos(t3)) if params.gravity_form == 'kinematic' else t1 * math.sin(t3)
    return t0 * math.sin(t2) + v3


__all__ = [
    'DEFAULT_PARAMS',
    'GRAVITY_FORMS',
    'PhantomParams',
    'accelerations_kernel',
    'coriolis_matrix',
    'forward_dynamics',
    'forward_dynamics_closed_form',
    'gravity_hold_torque',
    'gravity_torques',
    'gravity_vector',
    'gravity_vector_rows',
    'inertia_matrix',
    'inertia_partials',
    'inverse_dynamics',
    'joint_accelerations',
    'joint_torques',
    'joint_torques_and_inertia',
    'joint_torques_rows',
    'kinetic_energy',
    'potential_energy',
]
