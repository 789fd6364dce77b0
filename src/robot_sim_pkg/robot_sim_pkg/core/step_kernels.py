"""The per-step arithmetic of the plant and the safety supervisor, compiled (numba, no fast-math).

Every control step robot_sim integrates eq. (8) over the period (``rk4``: four evaluations of
``accelerations`` per RK4 substep) and the supervisor looks one step ahead under the command
(``step_ahead``). In Python floats that was ~25 us of the offline loop's step (issue 13); compiled
it is ~2 us, with the same numbers: numba compiles IEEE double arithmetic as written (no
reassociation, no fused multiply-add without ``fastmath``) and calls the C library's sin/cos as
``math.sin``/``math.cos`` do, so the results are the bits of the Python formulas they replace
(test_step_kernels.py checks them against phantom_model's and kinematics' generic formulas on
random states; benchmarks/offline_bits.py on whole runs).

The kernels use only what is in this file (numba's on-disk cache, ``cache=True``, is invalidated
by this file's own changes, not by a callee's in another module). Their arguments are floats and
the robot's constants as an array (``phantom_params.kernel_constants``): numba's dispatcher
passes those in ~0.1 us each, where a tuple costs ~1 us to type at every call.
"""

from __future__ import annotations

from math import cos, sin

from numba import njit


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def accelerations(constants, t2, t3, w1, w2, w3, u1, u2, u3):
    """ddtheta = M^-1 (tau - C dtheta - N) of eq. (8) [rad/s^2] (``phantom_model.joint_accelerations``;
    ``constants``: the robot's ``phantom_params.kernel_constants``). ``_dynamics_terms`` and the
    block solve of M written out (M11 alone, then the (t2, t3) block by Cramer's rule)."""
    i0, i1, i2, i3, i4, i5 = (
        constants[0],
        constants[1],
        constants[2],
        constants[3],
        constants[4],
        constants[5],
    )
    two_i3, m2_i1, m2_i2, neg_i3, det45 = (
        constants[6],
        constants[7],
        constants[8],
        constants[9],
        constants[10],
    )
    g0, g1, kinematic = constants[11], constants[12], constants[13] != 0.0
    s2, c2 = sin(t2), cos(t2)
    s3, c3 = sin(t3), cos(t3)
    m11 = i0 + i1 * cos(2.0 * t2) + i2 * cos(2.0 * t3) + two_i3 * c2 * s3
    m23 = neg_i3 * sin(t2 - t3)
    a = m2_i1 * sin(2.0 * t2) - two_i3 * s2 * s3
    b = m2_i2 * sin(2.0 * t3) + two_i3 * c2 * c3
    i3_cd = i3 * cos(t2 - t3)
    w1_sq = w1 * w1
    r1 = u1 - (a * w2 + b * w3) * w1
    r2 = u2 - (i3_cd * w3 * w3 - 0.5 * a * w1_sq) - g0 * c2
    r3 = u3 - (-i3_cd * w2 * w2 - 0.5 * b * w1_sq) - g1 * (s3 if kinematic else c3)
    det = det45 - m23 * m23
    return r1 / m11, (i5 * r2 - m23 * r3) / det, (i4 * r3 - m23 * r2) / det


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def rk4(q1, q2, q3, w1, w2, w3, u1, u2, u3, h, substeps, constants):
    """(theta, dtheta) (a 6-tuple [rad, rad/s]) after ``substeps`` RK4 steps of h [s] from
    (q1, q2, q3, w1, w2, w3) under the constant torque (u1, u2, u3) [N m]: ``integrator.rk4_step``
    of eqs. (7)-(8) written out."""
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(substeps):
        # k1 = f(x); k2 = f(x + h/2 k1); k3 = f(x + h/2 k2); k4 = f(x + h k3)
        a1, b1, c1 = accelerations(constants, q2, q3, w1, w2, w3, u1, u2, u3)
        p2, p3, v1, v2, v3 = q2 + half * w2, q3 + half * w3, w1 + half * a1, w2 + half * b1, w3 + half * c1
        a2, b2, c2 = accelerations(constants, p2, p3, v1, v2, v3, u1, u2, u3)
        d1, d2, d3 = v1, v2, v3  # k2's velocity part
        p2, p3, v1, v2, v3 = q2 + half * d2, q3 + half * d3, w1 + half * a2, w2 + half * b2, w3 + half * c2
        a3, b3, c3 = accelerations(constants, p2, p3, v1, v2, v3, u1, u2, u3)
        e1, e2, e3 = v1, v2, v3  # k3's velocity part
        p2, p3, v1, v2, v3 = q2 + h * e2, q3 + h * e3, w1 + h * a3, w2 + h * b3, w3 + h * c3
        a4, b4, c4 = accelerations(constants, p2, p3, v1, v2, v3, u1, u2, u3)
        q1 = q1 + sixth * (w1 + 2.0 * d1 + 2.0 * e1 + v1)
        q2 = q2 + sixth * (w2 + 2.0 * d2 + 2.0 * e2 + v2)
        q3 = q3 + sixth * (w3 + 2.0 * d3 + 2.0 * e3 + v3)
        w1 = w1 + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        w2 = w2 + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
        w3 = w3 + sixth * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
    return q1, q2, q3, w1, w2, w3


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _arm(q1, q2, q3, l1, l2):
    """kinematics.arm_terms: (s1, c1, r, r2, r3, y2, y3) of one configuration."""
    s2, c2, s3, c3 = sin(q2), cos(q2), sin(q3), cos(q3)
    y2, y3 = l1 * c2, l2 * s3
    return sin(q1), cos(q1), y2 + y3, -l1 * s2, l2 * c3, y2, y3


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _jacobian_product(arm, a1, a2, a3):
    """kinematics.jacobian_product_terms: J(theta) a."""
    s1, c1, r, r2, r3, y2, y3 = arm
    dr = r2 * a2 + r3 * a3
    return c1 * r * a1 + s1 * dr, y2 * a2 + y3 * a3, -s1 * r * a1 + c1 * dr


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _velocity_product(arm, a1, a2, a3):
    """kinematics.hessian_product_terms(arm, a, a): H(theta)[a, a]."""
    s1, c1, r, r2, r3, y2, y3 = arm
    dr_a = r2 * a2 + r3 * a3
    ddr = -y2 * a2 * a2 - y3 * a3 * a3
    cross = a1 * dr_a + a1 * dr_a
    return (
        -s1 * r * a1 * a1 + c1 * cross + s1 * ddr,
        r3 * a3 * a3 + r2 * a2 * a2,
        -c1 * r * a1 * a1 - s1 * cross + c1 * ddr,
    )


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def step_ahead(q_1, q_2, q_3, w_1, w_2, w_3, u1, u2, u3, dt, half_dt2, constants, l1, l2):
    """The supervisor's look one step ahead under the (saturated) torque u [N m] from the joint
    state (q, w) [rad, rad/s]: a second-order Taylor step of eq. (8),
    q1 = q + dt w + dt^2/2 ddtheta (``half_dt2`` = dt^2/2 [s^2]), w1 = w + dt ddtheta.

    Returns (p(q1) [m], J(q1) w1 [m/s], the tip acceleration J(q) ddtheta + H(q)[w, w] [m/s^2],
    w1 [rad/s]), each a 3-tuple."""
    a_1, a_2, a_3 = accelerations(constants, q_2, q_3, w_1, w_2, w_3, u1, u2, u3)
    n1, n2, n3 = (
        q_1 + dt * w_1 + half_dt2 * a_1,
        q_2 + dt * w_2 + half_dt2 * a_2,
        q_3 + dt * w_3 + half_dt2 * a_3,
    )
    v_1, v_2, v_3 = w_1 + dt * a_1, w_2 + dt * a_2, w_3 + dt * a_3
    arm1 = _arm(n1, n2, n3, l1, l2)
    s1, c1, r, r2, r3 = arm1[0], arm1[1], arm1[2], arm1[3], arm1[4]
    tip1 = (s1 * r, l2 - r3 - r2, c1 * r - l1)  # kinematics.tip_position_terms
    arm = _arm(q_1, q_2, q_3, l1, l2)
    jacc = _jacobian_product(arm, a_1, a_2, a_3)
    hess = _velocity_product(arm, w_1, w_2, w_3)
    a_tip = (jacc[0] + hess[0], jacc[1] + hess[1], jacc[2] + hess[2])
    return tip1, _jacobian_product(arm1, v_1, v_2, v_3), a_tip, (v_1, v_2, v_3)


__all__ = ['accelerations', 'rk4', 'step_ahead']
