"""The robot model's entry points agree: scalar (floats) vs batch (rows) vs matrix form (eqs. 6, 9)."""

import numpy as np
import pytest

from robot_sim_pkg.core.kinematics import (
    KinematicsError,
    forward_kinematics,
    forward_kinematics_rows,
    hessian_product,
    hessian_product_rows,
    inverse_kinematics,
    inverse_kinematics_rows,
    jacobian,
    jacobian_derivative,
    jacobian_product_rows,
    jacobian_rows,
    jacobian_solve_rows,
    joint_motion,
    kinematic_hessian,
)
from robot_sim_pkg.core.phantom_model import (
    PhantomParams,
    gravity_vector,
    gravity_vector_rows,
    inverse_dynamics,
    joint_torques,
    joint_torques_rows,
)

ROBOT = PhantomParams()


def test_batch_kinematics_match_robot_sim():
    rng = np.random.default_rng(0)
    theta = rng.uniform(-0.4, 0.4, size=(6, 3))
    a, b = rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
    fk = forward_kinematics_rows(theta, ROBOT)
    jac = jacobian_rows(theta, ROBOT)
    h_ab = hessian_product_rows(theta, a, b, ROBOT)
    for i, q in enumerate(theta):
        np.testing.assert_allclose(fk[i], forward_kinematics(q, ROBOT), atol=1e-15)
        np.testing.assert_allclose(jac[i], jacobian(q, ROBOT), atol=1e-15)
        np.testing.assert_allclose(
            h_ab[i], np.einsum('ijk,j,k->i', kinematic_hessian(q, ROBOT), a[i], b[i]), atol=1e-14
        )
    np.testing.assert_allclose(
        inverse_kinematics_rows(fk, ROBOT), np.array([inverse_kinematics(p, ROBOT) for p in fk]), atol=1e-14
    )


def test_batch_inverse_kinematics_rejects_unreachable_rows():
    with pytest.raises(KinematicsError):
        inverse_kinematics_rows(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), ROBOT)


def test_scalar_robot_matches_robot_sim():
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, dq, ddq = rng.uniform(-0.3, 0.3, 3), rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(
            joint_torques(tuple(q), tuple(dq), tuple(ddq), ROBOT),
            inverse_dynamics(q, dq, ddq, ROBOT),
            atol=1e-15,
        )
        y = forward_kinematics(q, ROBOT)
        yd = jacobian(q, ROBOT) @ dq
        ydd = jacobian(q, ROBOT) @ ddq + jacobian_derivative(q, dq, ROBOT) @ dq
        th, dth, ddth = joint_motion(tuple(y), tuple(yd), tuple(ydd), ROBOT)
        np.testing.assert_allclose(th, q, atol=1e-13)
        np.testing.assert_allclose(dth, dq, atol=1e-12)
        np.testing.assert_allclose(ddth, ddq, atol=1e-11)


def test_structured_jacobian_products_match_the_matrix():
    """J a, J^-1 v and H[a, b] by rows against the (3, 3) and (3, 3, 3) matrices."""
    rng = np.random.default_rng(2)
    theta = rng.uniform(-0.4, 0.4, size=(8, 3))
    a, b = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    ja = jacobian_product_rows(theta, a, ROBOT)
    jinv_a = jacobian_solve_rows(theta, a, ROBOT)
    one = jacobian_product_rows(theta, a[0], ROBOT)  # one vector against every configuration
    for i, q in enumerate(theta):
        jac = jacobian(q, ROBOT)
        np.testing.assert_allclose(ja[i], jac @ a[i], atol=1e-15)
        np.testing.assert_allclose(one[i], jac @ a[0], atol=1e-15)
        np.testing.assert_allclose(jinv_a[i], np.linalg.solve(jac, a[i]), rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(
            hessian_product(q, a[i], b[i], ROBOT), hessian_product_rows(theta, a, b, ROBOT)[i]
        )
        np.testing.assert_allclose(
            hessian_product(q, a[i], a[i], ROBOT), jacobian_derivative(q, a[i], ROBOT) @ a[i], atol=1e-14
        )


@pytest.mark.parametrize('gravity_form', ['kinematic', 'paper_table'])
def test_batch_inverse_dynamics_matches_scalar_and_matrix_form(gravity_form):
    robot = PhantomParams(gravity_form=gravity_form)
    rng = np.random.default_rng(3)
    theta = rng.uniform(robot.joint_lower, robot.joint_upper, size=(20, 3))
    dtheta, ddtheta = rng.normal(scale=2.0, size=(20, 3)), rng.normal(scale=5.0, size=(20, 3))
    rows = joint_torques_rows(theta, dtheta, ddtheta, robot)
    gravity = gravity_vector_rows(theta, robot)
    for i in range(theta.shape[0]):
        scalar = joint_torques(tuple(theta[i]), tuple(dtheta[i]), tuple(ddtheta[i]), robot)
        np.testing.assert_allclose(rows[i], scalar, rtol=0, atol=1e-15)
        np.testing.assert_allclose(
            rows[i], inverse_dynamics(theta[i], dtheta[i], ddtheta[i], robot), atol=1e-12
        )
        np.testing.assert_allclose(gravity[i], gravity_vector(theta[i], robot), rtol=0, atol=1e-16)
