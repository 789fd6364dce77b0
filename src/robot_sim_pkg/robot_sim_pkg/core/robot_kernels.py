"""The robot's per-step arithmetic, compiled (numba, no fast-math): eq. (8), the plant's RK4, the
supervisor's look-ahead and the kinematics the controllers evaluate at every step or sample.

Every control step robot_sim integrates eq. (8) over the period (``rk4``: four evaluations of
``accelerations`` per RK4 substep) and the supervisor looks one step ahead under the command
(``step_ahead``); the output regulator maps its reference through the inverse kinematics at every
step (``joint_motion``) and its observer's partial sums at every heart sample
(``partial_sum_products``). In Python floats and small numpy arrays that was most of the offline
loop's time outside the controllers' own algebra (issue 13); compiled, a few microseconds.

Numbers: numba compiles IEEE double arithmetic as written (no reassociation, no fused
multiply-add without ``fastmath``) and calls the C library's sin, cos, atan2 and asin as ``math``
does, so the dynamics and the look-ahead give the bits of the Python-float formulas they replace
(test_robot_kernels.py checks them against phantom_model's and kinematics' formulas on random
states). The inverse kinematics also needs hypot, which CPython computes with its own correctly
rounded algorithm, and numpy's array atan2, asin and hypot are numpy's SIMD code (the last bit
differs for ~8 % of arguments): ``joint_motion`` and ``partial_sum_products`` agree with
kinematics' float and ``*_rows`` functions to 5e-15 relative, not to the bit.

The kernels use only what is in this file (numba's on-disk cache, ``cache=True``, is invalidated
by this file's own changes, not by a callee's in another module). Their arguments are floats and
the robot's constants as an array (``phantom_params.kernel_constants``): numba's dispatcher
passes those in ~0.1 us each, where a tuple costs ~1 us to type at every call. The regulator's
``control_kernels`` inlines ``joint_motion`` and ``torques_and_inertia``: it records this file's
SHA-256, and its test fails after a change here until that digest is updated (which recompiles
it).
"""

from __future__ import annotations

import functools
import math
from math import cos, sin

from numba import njit
import numpy as np


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _gravity(constants, c2, s3, c3):
    """N(theta) = (0, n2, n3) of eq. (6) [N m] from cos t2, sin t3, cos t3 (``gravity_form``
    'kinematic': n3 = T1 sin t3; 'paper_table': T1 cos t3)."""
    return constants[11] * c2, constants[12] * (s3 if constants[13] != 0.0 else c3)


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _dynamics_terms(constants, t2, t3, w1, w2, w3):
    """phantom_model._dynamics_terms in floats: (M11, M23, C dtheta = (h1, h2, h3), N = (n2, n3))
    (``constants``: the robot's ``phantom_params.kernel_constants``; M22 = I4, M33 = I5)."""
    i0, i1, i2, i3 = constants[0], constants[1], constants[2], constants[3]
    two_i3, m2_i1, m2_i2, neg_i3 = constants[6], constants[7], constants[8], constants[9]
    s2, c2 = sin(t2), cos(t2)
    s3, c3 = sin(t3), cos(t3)
    m11 = i0 + i1 * cos(2.0 * t2) + i2 * cos(2.0 * t3) + two_i3 * c2 * s3
    m23 = neg_i3 * sin(t2 - t3)
    a = m2_i1 * sin(2.0 * t2) - two_i3 * s2 * s3
    b = m2_i2 * sin(2.0 * t3) + two_i3 * c2 * c3
    i3_cd = i3 * cos(t2 - t3)
    w1_sq = w1 * w1
    h1 = (a * w2 + b * w3) * w1
    h2 = i3_cd * w3 * w3 - 0.5 * a * w1_sq
    h3 = -i3_cd * w2 * w2 - 0.5 * b * w1_sq
    n2, n3 = _gravity(constants, c2, s3, c3)
    return m11, m23, h1, h2, h3, n2, n3


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def accelerations(constants, t2, t3, w1, w2, w3, u1, u2, u3):
    """ddtheta = M^-1 (tau - C dtheta - N) of eq. (8) [rad/s^2] (``phantom_model.joint_accelerations``):
    the block solve of M (M11 alone, then the (t2, t3) block by Cramer's rule)."""
    m11, m23, h1, h2, h3, n2, n3 = _dynamics_terms(constants, t2, t3, w1, w2, w3)
    i4, i5, det45 = constants[4], constants[5], constants[10]
    r1, r2, r3 = u1 - h1, u2 - h2 - n2, u3 - h3 - n3
    det = det45 - m23 * m23
    return r1 / m11, (i5 * r2 - m23 * r3) / det, (i4 * r3 - m23 * r2) / det


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def torques_and_inertia(constants, t2, t3, w1, w2, w3, a1, a2, a3):
    """((tau1, tau2, tau3), M11, M23): tau = M ddtheta + C dtheta + N of eq. (6) [N m] for the
    joint velocity w and acceleration a, and M(theta)'s configuration-dependent entries
    (``phantom_model.joint_torques_and_inertia``)."""
    m11, m23, h1, h2, h3, n2, n3 = _dynamics_terms(constants, t2, t3, w1, w2, w3)
    i4, i5 = constants[4], constants[5]
    return (m11 * a1 + h1, i4 * a2 + m23 * a3 + h2 + n2, m23 * a2 + i5 * a3 + h3 + n3), m11, m23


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
def _tip(arm, l1, l2):
    """kinematics.tip_position_terms: p(theta) from its arm terms."""
    s1, c1, r, r2, r3, _, _ = arm
    return s1 * r, l2 - r3 - r2, c1 * r - l1


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def tip_position(q1, q2, q3, l1, l2):
    """p(theta) of eq. (9) [m] (``kinematics.forward_kinematics``; the same bits)."""
    return _tip(_arm(q1, q2, q3, l1, l2), l1, l2)


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _norm(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def look_ahead_cause(
    q1,
    q2,
    q3,
    w1,
    w2,
    w3,
    u1,
    u2,
    u3,
    dt,
    half_dt2,
    constants,
    l1,
    l2,
    envelope,
    px,
    py,
    pz,
    allowed,
    vx,
    vy,
    vz,
    limits,
):
    """The supervisor's checks one step ahead (``safety_supervisor.SafetySupervisor._check``
    after its early returns), for the joint state q, w [rad, rad/s] under the saturated torque u
    [N m]: 0 when every check passes, else the first that fails: 1 envelope (the stopping point
    farther than ``allowed`` [m] from the POI p [m]; checked when ``envelope``), 2 workspace,
    3 tip_speed, 4 tip_acceleration, 5 joint_velocity. Scalars, not tuples: numba's dispatcher
    types a tuple at every call (~1 us each).

    ``limits``: (workspace_min (3), workspace_max (3), max_tip_speed, max_tip_acceleration,
    max_joint_velocity (3), max_torque_rate, braking_deceleration). The stopping point: the rate
    limiter needs T = max_j |u_j - N_j| / max_torque_rate to take the torque from u to gravity
    compensation, the tip acceleration a fading linearly meanwhile (the tip moves on by
    v T + a T^2 / 3 and speeds up by a T / 2); then the safe law brakes the speed s relative to the
    heart (the POI's velocity v [m/s]) at the braking deceleration (s^2 / 2 b further). Norms are
    sqrt of the squares (CPython's math.hypot and math.dist round theirs correctly: a check can
    differ only where a norm ties its limit to the last bit)."""
    tip1, v1, a_tip, w_1 = step_ahead(q1, q2, q3, w1, w2, w3, u1, u2, u3, dt, half_dt2, constants, l1, l2)
    if envelope:
        n2, n3 = _gravity(constants, cos(q2), sin(q3), cos(q3))  # N(q); N_1 = 0
        ramp = max(abs(u1 - 0.0), abs(u2 - n2), abs(u3 - n3)) / limits[11]
        rel0, rel1, rel2 = v1[0] - vx, v1[1] - vy, v1[2] - vz
        half_ramp = 0.5 * ramp
        after0, after1, after2 = (
            rel0 + half_ramp * a_tip[0],
            rel1 + half_ramp * a_tip[1],
            rel2 + half_ramp * a_tip[2],
        )
        reach = _norm(after0, after1, after2) / (2.0 * limits[12])
        ramp2 = ramp * ramp
        stop0 = tip1[0] + ramp * rel0 + ramp2 * a_tip[0] / 3.0 + reach * after0
        stop1 = tip1[1] + ramp * rel1 + ramp2 * a_tip[1] / 3.0 + reach * after1
        stop2 = tip1[2] + ramp * rel2 + ramp2 * a_tip[2] / 3.0 + reach * after2
        if _norm(stop0 - px, stop1 - py, stop2 - pz) > allowed:
            return 1
    if not (
        limits[0] <= tip1[0] <= limits[3]
        and limits[1] <= tip1[1] <= limits[4]
        and limits[2] <= tip1[2] <= limits[5]
    ):
        return 2
    if _norm(v1[0], v1[1], v1[2]) > limits[6]:
        return 3
    if _norm(a_tip[0], a_tip[1], a_tip[2]) > limits[7]:
        return 4
    if abs(w_1[0]) > limits[8] or abs(w_1[1]) > limits[9] or abs(w_1[2]) > limits[10]:
        return 5
    return 0


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _jacobian_solve(arm, v1, v2, v3):
    """kinematics.jacobian_solve_terms: J(theta)^-1 v."""
    s1, c1, r, r2, r3, y2, y3 = arm
    det = r2 * y3 - r3 * y2
    va = c1 * v1 - s1 * v3
    vb = s1 * v1 + c1 * v3
    return va / r, (vb * y3 - r3 * v2) / det, (r2 * v2 - y2 * vb) / det


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _hessian_product(arm, a1, a2, a3, b1, b2, b3):
    """kinematics.hessian_product_terms: H(theta)[a, b]."""
    s1, c1, r, r2, r3, y2, y3 = arm
    dr_a = r2 * a2 + r3 * a3
    dr_b = r2 * b2 + r3 * b3
    ddr = -y2 * a2 * b2 - y3 * a3 * b3
    cross = a1 * dr_b + b1 * dr_a
    return (
        -s1 * r * a1 * b1 + c1 * cross + s1 * ddr,
        r3 * a3 * b3 + r2 * a2 * b2,
        -c1 * r * a1 * b1 - s1 * cross + c1 * ddr,
    )


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def _inverse(x, y, z, l1, l2, margin):
    """kinematics.inverse_kinematics on floats: (t1, t2, t3, ok); ok False where the Python
    function raises (non-finite, outside the workspace, within ``margin`` of a singularity)."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return math.nan, math.nan, math.nan, False
    zc = z + l1
    r = math.hypot(x, zc)
    if r < margin * l1:
        return math.nan, math.nan, math.nan, False
    h = y - l2
    s = (r * r + h * h - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if abs(s) >= 1.0:
        return math.nan, math.nan, math.nan, False
    cd = math.sqrt(1.0 - s * s)
    if cd < margin:
        return math.nan, math.nan, math.nan, False
    a = l1 + l2 * s
    b = l2 * cd
    t2 = math.atan2(b * r + a * h, a * r - b * h)
    return math.atan2(x, zc), t2, t2 + math.asin(s), True


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def inverse_position(x, y, z, l1, l2, margin):
    """kinematics.inverse_kinematics of the tip position (x, y, z) [m]: (t1, t2, t3 [rad], ok),
    ok False (and NaN) where it raises (the regulator's observer, at every heart sample; the C
    library's hypot, so to 5e-15 relative of the Python function's)."""
    return _inverse(x, y, z, l1, l2, margin)


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def joint_motion(y1, y2, y3, v1, v2, v3, a1, a2, a3, l1, l2, margin):
    """kinematics.joint_motion (eqs. 38-40): theta = p^-1(y), dtheta = J^-1 dy/dt,
    ddtheta = J^-1 (d2y/dt2 - H[dtheta, dtheta]) for the tip motion (y, v = dy/dt, a = d2y/dt2)
    [m, m/s, m/s^2]. Returns (theta, dtheta, ddtheta, ok): ok False (and NaN) where
    ``inverse_kinematics`` raises."""
    t1, t2, t3, ok = _inverse(y1, y2, y3, l1, l2, margin)
    if not ok:
        nan3 = (math.nan, math.nan, math.nan)
        return nan3, nan3, nan3, False
    arm = _arm(t1, t2, t3, l1, l2)
    w1, w2, w3 = _jacobian_solve(arm, v1, v2, v3)
    h1, h2, h3 = _hessian_product(arm, w1, w2, w3, w1, w2, w3)
    return (t1, t2, t3), (w1, w2, w3), _jacobian_solve(arm, a1 - h1, a2 - h2, a3 - h3), True


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def partial_sum_products(y_sum, yd_sum, th1, th2, th3, l1, l2, margin):
    """The exact internal model's per-sample kinematics (regulator_pkg.internal_model's
    ``observer_correction``): for the partial sums Y_i, Yd_i (rows of ``y_sum``, ``yd_sum``
    (n, 3) [m, m/s]), Z_i = p^-1(Y_i), V_i = J(Z_i)^-1 Yd_i, the joint error e = theta - Z_{n-1}
    (theta = (th1, th2, th3) [rad]), and per row J(Z_i) e [m] and H(Z_i)[e, V_i] [m/s].

    Returns (J e (n, 3), H[e, V] (n, 3), the first row p^-1 rejects, or -1)."""
    n = y_sum.shape[0]
    je = np.empty((n, 3))
    he = np.empty((n, 3))
    arms = np.empty((n, 7))
    z1 = z2 = z3 = 0.0
    for i in range(n):
        z1, z2, z3, ok = _inverse(y_sum[i, 0], y_sum[i, 1], y_sum[i, 2], l1, l2, margin)
        if not ok:
            return je, he, i
        arm = _arm(z1, z2, z3, l1, l2)
        for k in range(7):
            arms[i, k] = arm[k]
    e1, e2, e3 = th1 - z1, th2 - z2, th3 - z3  # the last row's Z: the joint reference R_1 z
    for i in range(n):
        arm = (arms[i, 0], arms[i, 1], arms[i, 2], arms[i, 3], arms[i, 4], arms[i, 5], arms[i, 6])
        v1, v2, v3 = _jacobian_solve(arm, yd_sum[i, 0], yd_sum[i, 1], yd_sum[i, 2])
        je[i, 0], je[i, 1], je[i, 2] = _jacobian_product(arm, e1, e2, e3)
        he[i, 0], he[i, 1], he[i, 2] = _hessian_product(arm, e1, e2, e3, v1, v2, v3)
    return je, he, -1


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
    tip1 = _tip(arm1, l1, l2)
    arm = _arm(q_1, q_2, q_3, l1, l2)
    jacc = _jacobian_product(arm, a_1, a_2, a_3)
    hess = _hessian_product(arm, w_1, w_2, w_3, w_1, w_2, w_3)
    a_tip = (jacc[0] + hess[0], jacc[1] + hess[1], jacc[2] + hess[2])
    return tip1, _jacobian_product(arm1, v_1, v_2, v_3), a_tip, (v_1, v_2, v_3)


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def partial_sum_correction(
    positions, velocities, order, th1, th2, th3, gain_pos_sums, gain_vel_sums, l1, l2, margin
):
    """The exact internal model's observer correction in w coordinates (regulator_pkg.
    internal_model's ``observer_correction``, eq. 43 through d rho^-1 / dz), the oscillators taken
    in ``order`` (N,) (row k of the sums is the constant and oscillators order[:k]): the partial
    sums Y_k = positions_0 + sum_{i<k} positions_{1+order_i}, Yd_k = sum_{i<k} velocities_{order_i},
    their ``partial_sum_products`` J(Z_k) e and H(Z_k)[e, V_k], the increments dY_k = G_k J e,
    dYd_k = Gv_k J e + G_k H[e, V] (``gain_pos_sums`` G (N+1,), ``gain_vel_sums`` Gv (N+1,), in
    that order), differenced back to the oscillators and returned in their own rows: (d positions
    (N+1, 3), d velocities (N, 3), the first partial sum p^-1 rejects or -1). Element by element
    as the numpy form (with the rows permuted before and after) did: the same numbers."""
    n = positions.shape[0]
    y_sum = np.empty((n, 3))  # cumsum of the positions, in order
    yd_sum = np.zeros((n, 3))  # [0, cumsum of the velocities], in order
    for j in range(3):
        y_sum[0, j] = positions[0, j]
        for i in range(1, n):
            y_sum[i, j] = y_sum[i - 1, j] + positions[1 + order[i - 1], j]
            v = velocities[order[i - 1], j]
            yd_sum[i, j] = v if i == 1 else yd_sum[i - 1, j] + v
    je, he, bad = partial_sum_products(y_sum, yd_sum, th1, th2, th3, l1, l2, margin)
    d_pos = np.empty((n, 3))
    d_vel = np.empty((n - 1, 3))
    if bad >= 0:
        return d_pos, d_vel, bad
    for j in range(3):
        dy_before = dyd_before = 0.0
        for i in range(n):
            dy = gain_pos_sums[i] * je[i, j]
            dyd = gain_vel_sums[i] * je[i, j] + gain_pos_sums[i] * he[i, j]
            if i == 0:
                d_pos[0, j] = dy
            else:
                d_pos[1 + order[i - 1], j] = dy - dy_before
                d_vel[order[i - 1], j] = dyd - dyd_before
            dy_before, dyd_before = dy, dyd
    return d_pos, d_vel, -1


@functools.cache
def warm_up() -> None:
    """Compile every kernel here (or load it from numba's cache) for the argument types the
    project passes, once per process. The objects that use them call it when they are built
    (``PhantomPlant``, ``SafetySupervisor``, the regulator's observer), so no control step pays for
    a compilation (~1 s the first time on a machine, ~0.1 s from the cache): a wall-clock run's
    first steps would otherwise be late. test_offline_kernels.py checks that a run compiles
    nothing more."""
    constants = np.ones(14)  # kernel_constants' type: a read-only float64 array
    constants.setflags(write=False)
    accelerations(constants, *(0.0,) * 8)
    torques_and_inertia(constants, *(0.0,) * 8)
    rk4(*(0.0,) * 9, 1e-3, 1, constants)
    step_ahead(*(0.0,) * 9, 1e-3, 5e-7, constants, 0.215, 0.17)
    look_ahead_cause(
        *(0.0,) * 9, 1e-3, 5e-7, constants, 0.215, 0.17, True, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, np.ones(13)
    )
    tip_position(0.0, 0.0, 0.0, 0.215, 0.17)
    joint_motion(*(0.0,) * 9, 0.215, 0.17, 1e-3)
    rows = np.zeros((1, 3))
    partial_sum_products(rows, rows, 0.0, 0.0, 0.0, 0.215, 0.17, 1e-3)
    partial_sum_correction(
        rows,
        np.zeros((0, 3)),
        np.zeros(0, np.int64),
        0.0,
        0.0,
        0.0,
        np.ones(1),
        np.zeros(1),
        0.215,
        0.17,
        1e-3,
    )
    inverse_position(0.0, 0.0, 0.0, 0.215, 0.17, 1e-3)


__all__ = [
    'accelerations',
    'inverse_position',
    'joint_motion',
    'look_ahead_cause',
    'partial_sum_correction',
    'partial_sum_products',
    'rk4',
    'step_ahead',
    'tip_position',
    'torques_and_inertia',
    'warm_up',
]
