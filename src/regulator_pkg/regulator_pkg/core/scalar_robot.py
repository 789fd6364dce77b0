"""The joint motion the control law needs every step, in Python floats.

Same equations as ``robot_sim_pkg.core.kinematics`` (tested against it to rounding), written out
because a control step evaluates them once on one configuration, where numpy's per-call overhead
would dominate (the benchmark's 100 us per step budget). The matching inverse dynamics is
``robot_sim_pkg.core.phantom_model.joint_torques``.
"""

from __future__ import annotations

import math

from robot_sim_pkg.core.kinematics import KinematicsError, inverse_kinematics
from robot_sim_pkg.core.phantom_model import PhantomParams

Vec3 = tuple[float, float, float]


def joint_motion(y: Vec3, yd: Vec3, ydd: Vec3, params: PhantomParams) -> tuple[Vec3, Vec3, Vec3]:
    """Joint position, velocity and acceleration that move the tip along (y, dy/dt, d2y/dt2):

    theta = p^-1(y),  dtheta = J^-1 dy/dt,  ddtheta = J^-1 (d2y/dt2 - H[dtheta, dtheta])  (eqs. 38-40).

    J is solved by its structure: rotating rows 1 and 3 by t1 gives [r, 0, 0] and [0, r2, r3], so
    dt1 = (c1 v_x - s1 v_z) / r and (dt2, dt3) solve a 2x2 system with determinant
    -l1 l2 cos(t2 - t3).

    Raises:
        KinematicsError: y outside the workspace or near a singularity.
    """
    t1, t2, t3 = (float(v) for v in inverse_kinematics(y, params))
    l1, l2 = params.l1, params.l2
    s1, c1 = math.sin(t1), math.cos(t1)
    s2, c2 = math.sin(t2), math.cos(t2)
    s3, c3 = math.sin(t3), math.cos(t3)
    r = l1 * c2 + l2 * s3
    r2 = -l1 * s2
    r3 = l2 * c3
    a22, a23, a32, a33 = r2, r3, l1 * c2, l2 * s3
    det = a22 * a33 - a23 * a32
    if abs(r) < 1e-9 or abs(det) < 1e-12:
        raise KinematicsError(f'joint_motion: singular Jacobian at theta=({t1}, {t2}, {t3})')

    def solve(v: Vec3) -> Vec3:
        a = c1 * v[0] - s1 * v[2]
        b = s1 * v[0] + c1 * v[2]
        return a / r, (b * a33 - a23 * v[1]) / det, (a22 * v[1] - a32 * b) / det

    w1, w2, w3 = solve(yd)
    # H[w, w] (batch_kinematics.second_derivative_rows with a = b = w)
    dr = r2 * w2 + r3 * w3
    ddr = -l1 * c2 * w2 * w2 - l2 * s3 * w3 * w3
    cross = 2.0 * w1 * dr
    h_x = -s1 * r * w1 * w1 + c1 * cross + s1 * ddr
    h_y = l2 * c3 * w3 * w3 - l1 * s2 * w2 * w2
    h_z = -c1 * r * w1 * w1 - s1 * cross + c1 * ddr
    acc = solve((ydd[0] - h_x, ydd[1] - h_y, ydd[2] - h_z))
    return (t1, t2, t3), (w1, w2, w3), acc


__all__ = ['joint_motion']
