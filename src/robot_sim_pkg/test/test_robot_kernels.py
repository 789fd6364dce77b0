"""The compiled kernels (robot_kernels) against the Python formulas they replace.

References: the generic eq. (8) of ``phantom_model._dynamics_terms`` with the block solve of M
(the plant's and the supervisor's accelerations) and kinematics' ``*_terms`` formulas (eq. 9, its
inverse and derivatives), evaluated in Python floats, on random states of three robots (the
default, Table 1's gravity form, other links and gravity).

* Dynamics and the supervisor's look-ahead (arithmetic, sin, cos): exact (``==`` on floats).
* The inverse kinematics (``joint_motion``, ``partial_sum_products``): CPython's math.hypot is its
  own correctly rounded algorithm and numpy's array atan2/asin/hypot are numpy's SIMD code, where
  the kernels call the C library: the last bits differ. Measured (2026-12-25, 6000 states) at most
  2.3e-15 of each triple's magnitude against the Python floats; the bar is 5e-15 (a wrong term
  is off by far more); against the numpy rows functions likewise.
"""

import math

import numpy as np
import pytest

from robot_sim_pkg.core.kinematics import (
    KinematicsError,
    _inverse_kinematics_floats,
    arm_terms,
    forward_kinematics,
    hessian_product_rows,
    hessian_product_terms,
    inverse_kinematics_rows,
    jacobian_product_rows,
    jacobian_product_terms,
    jacobian_solve_rows,
    jacobian_solve_terms,
    joint_motion,
    tip_position_terms,
)
from robot_sim_pkg.core.phantom_model import PhantomParams, _dynamics_terms
from robot_sim_pkg.core.phantom_params import kernel_constants
from robot_sim_pkg.core.robot_kernels import (
    accelerations,
    look_ahead_cause,
    partial_sum_correction,
    partial_sum_products,
    step_ahead,
    tip_position,
)

#: relative bar of the inverse-kinematics kernels (module docstring: measured 2.3e-15)
IK_RTOL = 5e-15
ROBOTS = [
    PhantomParams(),
    PhantomParams(gravity_form='paper_table'),
    PhantomParams().with_changes(l1=0.25, l2=0.14, gravity=(-0.02, -0.07)),
]


def _python_accelerations(t2, t3, w1, w2, w3, u1, u2, u3, params):
    m11, m23, _, _, _, h1, h2, h3, n2, n3 = _dynamics_terms(t2, t3, w1, w2, w3, params)
    _, _, _, _, i4, i5 = params.inertia
    r1, r2, r3 = u1 - h1, u2 - h2 - n2, u3 - h3 - n3
    det = i4 * i5 - m23 * m23
    return r1 / m11, (i5 * r2 - m23 * r3) / det, (i4 * r3 - m23 * r2) / det


def _python_step_ahead(q, w, u, dt, params):
    """The supervisor's look-ahead as it was written in Python (safety_supervisor before issue 13's
    kernels): Taylor step, then p, J w and J acc + H[w, w] from kinematics' terms."""
    acc = _python_accelerations(q[1], q[2], *w, *u, params)
    dt2 = 0.5 * dt * dt
    q1 = tuple(q[i] + dt * w[i] + dt2 * acc[i] for i in range(3))
    w1 = tuple(w[i] + dt * acc[i] for i in range(3))
    arm1, arm = arm_terms(q1, params), arm_terms(q, params)
    jacc, hess = jacobian_product_terms(arm, acc), hessian_product_terms(arm, w, w)
    a_tip = (jacc[0] + hess[0], jacc[1] + hess[1], jacc[2] + hess[2])
    return tip_position_terms(arm1, params), jacobian_product_terms(arm1, w1), a_tip, w1


@pytest.mark.parametrize('params', ROBOTS)
def test_compiled_accelerations_and_look_ahead_equal_the_python_formulas_bit_for_bit(params):
    rng = np.random.default_rng(31)
    constants = kernel_constants(params)
    for _ in range(300):
        q = tuple(rng.uniform(-1.5, 1.5, 3).tolist())
        w = tuple(rng.normal(scale=3.0, size=3).tolist())
        u = tuple(rng.uniform(-2.0, 2.0, 3).tolist())
        dt = float(rng.choice([1e-3, 1.0 / 257.0, 4e-2]))
        assert accelerations(constants, q[1], q[2], *w, *u) == _python_accelerations(
            q[1], q[2], *w, *u, params
        )
        compiled = step_ahead(*q, *w, *u, dt, 0.5 * dt * dt, constants, params.l1, params.l2)
        assert compiled == _python_step_ahead(q, w, u, dt, params)


def _python_joint_motion(y, yd, ydd, params):
    """kinematics.joint_motion as it was written in Python floats (before its kernel)."""
    theta = _inverse_kinematics_floats(y, params, 1e-3)
    arm = arm_terms(theta, params)
    dtheta = jacobian_solve_terms(arm, yd)
    h_x, h_y, h_z = hessian_product_terms(arm, dtheta, dtheta)
    return theta, dtheta, jacobian_solve_terms(arm, (ydd[0] - h_x, ydd[1] - h_y, ydd[2] - h_z))


def _reachable(rng, params, n):
    """n tip positions of random configurations inside the joint ranges [m]."""
    return [forward_kinematics(rng.uniform([-0.8, -0.3, -0.2], [0.8, 0.9, 1.0]), params) for _ in range(n)]


def _assert_close(got, expected):
    """Each triple within IK_RTOL of its largest component's magnitude."""
    for a, b in zip(got, expected, strict=True):
        b = np.asarray(b)
        np.testing.assert_allclose(a, b, rtol=0.0, atol=IK_RTOL * np.max(np.abs(b)))


@pytest.mark.parametrize('params', ROBOTS)
def test_compiled_joint_motion_equals_the_python_float_formulas_to_rounding(params):
    rng = np.random.default_rng(32)
    for y in _reachable(rng, params, 300):
        yd = tuple(rng.normal(scale=0.05, size=3).tolist())
        ydd = tuple(rng.normal(scale=2.0, size=3).tolist())
        y = tuple(y.tolist())
        _assert_close(joint_motion(y, yd, ydd, params), _python_joint_motion(y, yd, ydd, params))


@pytest.mark.parametrize(
    ('y', 'why'),
    [
        ((0.0, 0.6, 0.0), 'outside the workspace'),
        ((0.0, 0.0, -0.215), 'shoulder singularity'),
        ((float('nan'), 0.0, 0.0), 'non-finite position'),
    ],
)
def test_compiled_joint_motion_raises_the_inverse_kinematics_error_that_says_why(y, why):
    with pytest.raises(KinematicsError, match=why):
        joint_motion(y, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), PhantomParams())


@pytest.mark.parametrize('params', ROBOTS)
def test_partial_sum_products_equal_the_python_float_formulas_and_the_rows_functions(params):
    """Per row: Z_i = p^-1(Y_i), V_i = J(Z_i)^-1 Yd_i, e = theta - Z_last, J(Z_i) e, H(Z_i)[e, V_i],
    to rounding (IK_RTOL) against the Python-float formulas and the numpy rows functions."""
    rng = np.random.default_rng(33)
    for n in (1, 2, 17):
        y_sum = np.array(_reachable(rng, params, n))
        yd_sum = rng.normal(scale=0.05, size=(n, 3))
        theta = tuple(rng.uniform(-0.5, 0.5, 3).tolist())
        je, he, bad = partial_sum_products(y_sum, yd_sum, *theta, params.l1, params.l2, 1e-3)
        assert bad == -1
        z_last = _inverse_kinematics_floats(y_sum[-1], params, 1e-3)
        e = tuple(t - z for t, z in zip(theta, z_last))
        for i in range(n):
            arm = arm_terms(_inverse_kinematics_floats(y_sum[i], params, 1e-3), params)
            v = jacobian_solve_terms(arm, tuple(yd_sum[i].tolist()))
            assert tuple(je[i].tolist()) == jacobian_product_terms(arm, e)
            assert tuple(he[i].tolist()) == hessian_product_terms(arm, e, v)
        z = inverse_kinematics_rows(y_sum, params)
        v_rows = jacobian_solve_rows(z, yd_sum, params)
        e_rows = np.array(theta) - z[-1]
        np.testing.assert_allclose(je, jacobian_product_rows(z, e_rows, params), rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(
            he, hessian_product_rows(z, e_rows, v_rows, params), rtol=1e-15, atol=1e-16
        )


def test_partial_sum_products_names_the_first_row_without_an_inverse():
    params = PhantomParams()
    y_sum = np.array([[0.0, 0.01, 0.0], [0.0, 0.6, 0.0], [0.0, 0.7, 0.0]])  # rows 1 and 2: unreachable
    _, _, bad = partial_sum_products(y_sum, np.zeros((3, 3)), 0.0, 0.0, 0.0, params.l1, params.l2, 1e-3)
    assert bad == 1


def test_kernel_constants_stay_read_only_in_a_pickled_or_copied_robot():
    """A Dask worker gets the robot unpickled, where numpy makes the array writable: the kernels
    would compile again for that type at the first step (warm_up compiles the read-only one)."""
    import copy
    import pickle

    params = PhantomParams()
    for robot in (params, pickle.loads(pickle.dumps(params)), copy.deepcopy(params)):
        constants = kernel_constants(robot)
        assert not constants.flags.writeable
        assert np.array_equal(constants, kernel_constants(params))


def _python_look_ahead_cause(q, w, u, dt, params, poi, allowed, velocity, limits):
    """SafetySupervisor._check after its early returns as it was written in Python (before its
    kernel), on the Python look-ahead: the code of the first failed check."""
    tip1, v1, a_tip, w1 = _python_step_ahead(q, w, u, dt, params)
    if poi is not None:
        g0, g1 = params.gravity
        n = (
            0.0,
            g0 * math.cos(q[1]),
            g1 * (math.sin(q[2]) if params.gravity_form == 'kinematic' else math.cos(q[2])),
        )
        ramp = max(abs(u[0] - n[0]), abs(u[1] - n[1]), abs(u[2] - n[2])) / limits[11]
        rel = tuple(v1[i] - velocity[i] for i in range(3))
        after = tuple(rel[i] + 0.5 * ramp * a_tip[i] for i in range(3))
        reach = math.hypot(*after) / (2.0 * limits[12])
        stop = [tip1[i] + ramp * rel[i] + ramp * ramp * a_tip[i] / 3.0 + reach * after[i] for i in range(3)]
        if math.dist(stop, poi) > allowed:
            return 1
    if not all(limits[i] <= tip1[i] <= limits[3 + i] for i in range(3)):
        return 2
    if math.hypot(*v1) > limits[6]:
        return 3
    if math.hypot(*a_tip) > limits[7]:
        return 4
    if any(abs(w1[i]) > limits[8 + i] for i in range(3)):
        return 5
    return 0


@pytest.mark.parametrize('params', ROBOTS)
def test_compiled_look_ahead_checks_give_the_python_checks_cause(params):
    """look_ahead_cause (the supervisor's checks one step ahead) names the cause the Python checks
    named, on random states and limits drawn so that every cause occurs, with and without a POI."""
    rng = np.random.default_rng(34)
    constants = kernel_constants(params)
    seen = set()
    for _ in range(3000):
        q = tuple(rng.uniform(-1.0, 1.0, 3).tolist())
        w = tuple(rng.normal(scale=2.0, size=3).tolist())
        u = tuple(rng.uniform(-0.5, 0.5, 3).tolist())
        poi = tuple(
            (np.array(tip_position(*q, params.l1, params.l2)) + rng.normal(scale=0.01, size=3)).tolist()
        )
        velocity = tuple(rng.normal(scale=0.05, size=3).tolist())
        limits = np.array(
            [*rng.uniform(-0.4, 0.0, 3), *rng.uniform(0.0, 0.4, 3), *rng.uniform(0.1, 2.0, 2) * [1.0, 50.0],
             *rng.uniform(1.0, 8.0, 3), 20.0, 5.0]
        )  # fmt: skip
        allowed = float(rng.uniform(0.005, 0.05))
        for envelope in (True, False):
            got = look_ahead_cause(
                *q,
                *w,
                *u,
                1e-3,
                5e-7,
                constants,
                params.l1,
                params.l2,
                envelope,
                *poi,
                allowed,
                *velocity,
                limits,
            )
            expected = _python_look_ahead_cause(
                q, w, u, 1e-3, params, poi if envelope else None, allowed, velocity, limits
            )
            assert got == expected
            seen.add(got)
    assert seen == {0, 1, 2, 3, 4, 5}


@pytest.mark.parametrize('params', ROBOTS)
def test_compiled_tip_position_is_the_forward_kinematics_bit_for_bit(params):
    rng = np.random.default_rng(35)
    for _ in range(300):
        q = rng.uniform(-1.5, 1.5, 3)
        assert tip_position(*q.tolist(), params.l1, params.l2) == tuple(
            forward_kinematics(q, params).tolist()
        )


@pytest.mark.parametrize('params', ROBOTS)
def test_partial_sum_correction_is_the_products_times_the_gains_differenced_bit_for_bit(params):
    """partial_sum_correction (the regulator's per-sample correction) against its numpy form:
    the rows taken in ``order`` (the constant first), their cumsum, partial_sum_products, G J e and
    Gv J e + G H[e, V], np.diff back, and the rows put back where they came from."""
    rng = np.random.default_rng(36)
    for n in (1, 2, 17):
        for order in (np.arange(n - 1), rng.permutation(n - 1)):
            y_sum = np.array(_reachable(rng, params, n))
            positions = np.diff(y_sum, axis=0, prepend=0.0)  # in order: its partial sums are reachable
            velocities = rng.normal(scale=0.05, size=(n - 1, 3))
            yd_sum = np.vstack((np.zeros((1, 3)), np.cumsum(velocities, axis=0)))
            theta = tuple(rng.uniform(-0.5, 0.5, 3).tolist())
            g, gv = np.cumsum(rng.normal(size=n)), np.r_[0.0, np.cumsum(rng.normal(size=n - 1))]
            stored_pos, stored_vel = np.empty_like(positions), np.empty_like(velocities)
            stored_pos[0], stored_pos[1 + order], stored_vel[order] = positions[0], positions[1:], velocities
            d_pos, d_vel, bad = partial_sum_correction(
                stored_pos, stored_vel, order, *theta, g, gv, params.l1, params.l2, 1e-3
            )
            je, he, _ = partial_sum_products(
                positions.cumsum(axis=0), yd_sum, *theta, params.l1, params.l2, 1e-3
            )
            dy, dyd = g[:, None] * je, gv[:, None] * je + g[:, None] * he
            assert bad == -1
            want_pos, want_vel = np.diff(dy, axis=0, prepend=0.0), np.diff(dyd, axis=0)
            assert np.array_equal(d_pos[0], want_pos[0]) and np.array_equal(d_pos[1 + order], want_pos[1:])
            assert np.array_equal(d_vel[order], want_vel)


@pytest.mark.parametrize('params', ROBOTS)
def test_inverse_position_equals_inverse_kinematics_and_refuses_where_it_raises(params):
    """inverse_position (the regulator's observer, every heart sample) and its Python face
    kinematics.inverse_kinematics_values against inverse_kinematics: to IK_RTOL where it has an
    inverse (the C library's hypot), ok False / the same KinematicsError where it raises (outside
    the workspace, non-finite)."""
    from robot_sim_pkg.core.kinematics import inverse_kinematics, inverse_kinematics_values
    from robot_sim_pkg.core.robot_kernels import inverse_position

    rng = np.random.default_rng(37)
    for y in _reachable(rng, params, 200):
        t1, t2, t3, ok = inverse_position(*y.tolist(), params.l1, params.l2, 1e-3)
        assert ok
        _assert_close(((t1, t2, t3),), (inverse_kinematics(y, params),))
        assert inverse_kinematics_values(*y.tolist(), params) == (t1, t2, t3)
    for y in ((10.0, 0.0, 0.0), (math.nan, 0.0, 0.0)):
        assert not inverse_position(*y, params.l1, params.l2, 1e-3)[3]
        with pytest.raises(KinematicsError):
            inverse_kinematics(np.array(y), params)
        with pytest.raises(KinematicsError):
            inverse_kinematics_values(*y, params)
