"""Joint-space internal model of eqs. (34)-(41) against the robot model and finite differences."""

import numpy as np
import pytest

from regulator_pkg.core.exosystem import ExosystemParams, harmonic_frequencies, propagate
from regulator_pkg.core.internal_model import (
    gamma,
    joint_reference,
    linearised_joint_reference,
    phi,
    rho,
    rho_inverse,
    rho_inverse_differential,
)
from robot_sim_pkg.core.kinematics import inverse_kinematics, jacobian
from robot_sim_pkg.core.phantom_model import PhantomParams, inverse_dynamics

ROBOT = PhantomParams()
OMEGAS = harmonic_frequencies(2.146, 12.591, ExosystemParams(2, 3, 1))
N = OMEGAS.size


def heart_state(rng, scale=1.0):
    """A w = (positions (N+1, 3), velocities (N, 3)) of a heart-sized exosystem state [m, m/s]."""
    pos = rng.normal(scale=1.5e-3 * scale, size=(N + 1, 3))
    vel = rng.normal(scale=1.5e-3 * scale, size=(N, 3)) * OMEGAS[:, None]
    return pos, vel


def test_rho_is_inverted_by_eq_35():
    pos, vel = heart_state(np.random.default_rng(2))
    z_pos, z_vel = rho(pos, vel, ROBOT)
    back_pos, back_vel = rho_inverse(z_pos, z_vel, ROBOT)
    np.testing.assert_allclose(back_pos, pos, atol=1e-16)
    np.testing.assert_allclose(back_vel, vel, atol=1e-15)


def test_r1_z_and_r2_z_are_the_joint_reference_eqs_38_39():
    pos, vel = heart_state(np.random.default_rng(3))
    z_pos, z_vel = rho(pos, vel, ROBOT)
    theta_ref = inverse_kinematics(pos.sum(axis=0), ROBOT)
    np.testing.assert_allclose(z_pos.sum(axis=0), theta_ref, atol=1e-15)
    np.testing.assert_allclose(
        z_vel.sum(axis=0), np.linalg.solve(jacobian(theta_ref, ROBOT), vel.sum(axis=0)), atol=1e-15
    )


def test_phi_satisfies_the_immersion_condition_eq_29():
    """d/dt rho(w(t)) along the exosystem's flow equals phi(rho(w)) (central difference, h = 1e-5 s)."""
    pos, vel = heart_state(np.random.default_rng(4))
    h = 1e-5
    plus = rho(*propagate(pos, vel, OMEGAS, h), ROBOT)
    minus = rho(*propagate(pos, vel, OMEGAS, -h), ROBOT)
    dz_pos, dz_vel = phi(*rho(pos, vel, ROBOT), OMEGAS, ROBOT)
    np.testing.assert_allclose(dz_pos, (plus[0] - minus[0]) / (2 * h), atol=1e-9)
    np.testing.assert_allclose(dz_vel, (plus[1] - minus[1]) / (2 * h), atol=1e-7)


def test_gamma_is_the_inverse_dynamics_of_the_reference_eq_41():
    """gamma(z) = M theta_ref'' + C theta_ref' + N with theta_ref = p^-1(y_ref(t)) differentiated
    numerically along the flow."""
    pos, vel = heart_state(np.random.default_rng(5))
    h = 1e-4
    thetas = [
        inverse_kinematics(propagate(pos, vel, OMEGAS, k * h)[0].sum(axis=0), ROBOT) for k in (-1, 0, 1)
    ]
    dtheta = (thetas[2] - thetas[0]) / (2 * h)
    ddtheta = (thetas[2] - 2 * thetas[1] + thetas[0]) / h**2
    expected = inverse_dynamics(thetas[1], dtheta, ddtheta, ROBOT)
    np.testing.assert_allclose(gamma(*rho(pos, vel, ROBOT), OMEGAS, ROBOT), expected, atol=2e-6)
    ddth = joint_reference(pos, vel, OMEGAS, ROBOT)[2]
    np.testing.assert_allclose(ddth, ddtheta, rtol=1e-4, atol=1e-4)


def test_rho_inverse_differential_matches_finite_differences():
    rng = np.random.default_rng(6)
    z_pos, z_vel = rho(*heart_state(rng), ROBOT)
    dz_pos, dz_vel = rng.normal(size=z_pos.shape), rng.normal(size=z_vel.shape)
    eps = 1e-7
    plus = rho_inverse(z_pos + eps * dz_pos, z_vel + eps * dz_vel, ROBOT)
    minus = rho_inverse(z_pos - eps * dz_pos, z_vel - eps * dz_vel, ROBOT)
    d_pos, d_vel = rho_inverse_differential(z_pos, z_vel, dz_pos, dz_vel, ROBOT)
    np.testing.assert_allclose(d_pos, (plus[0] - minus[0]) / (2 * eps), atol=1e-7)
    np.testing.assert_allclose(d_vel, (plus[1] - minus[1]) / (2 * eps), atol=1e-7)


@pytest.mark.parametrize('scale', [1.0, 0.1])
def test_linearised_model_agrees_with_the_exact_one_to_first_order(scale):
    """Joint-space oscillators z_lin = Sigma w = (I (x) C_1^-1) w give the exact joint reference up to
    O(|w|^2): shrinking the motion 10x shrinks the relative difference 10x."""
    rng = np.random.default_rng(7)
    pos, vel = heart_state(rng, scale)
    c1_inv = np.linalg.inv(jacobian(np.zeros(3), ROBOT))
    lin = linearised_joint_reference(pos @ c1_inv.T, vel @ c1_inv.T, OMEGAS)
    exact = joint_reference(pos, vel, OMEGAS, ROBOT)
    rel = [np.linalg.norm(a - b) / np.linalg.norm(b) for a, b in zip(lin, exact)]
    assert max(rel) < 0.05 * scale
    assert max(rel) > 1e-4 * scale  # they are different models (the test would notice a copy)


def test_fused_observer_correction_equals_rho_then_its_differential():
    from regulator_pkg.core.internal_model import observer_correction

    rng = np.random.default_rng(8)
    pos, vel = heart_state(rng)
    g_pos, g_vel = rng.normal(size=N + 1), rng.normal(size=N) * 10.0
    theta_measured = inverse_kinematics(pos.sum(axis=0) + rng.normal(scale=1e-3, size=3), ROBOT)
    z_pos, z_vel = rho(pos, vel, ROBOT)
    e = theta_measured - z_pos.sum(axis=0)
    expected = rho_inverse_differential(z_pos, z_vel, g_pos[:, None] * e, g_vel[:, None] * e, ROBOT)
    got = observer_correction(pos, vel, theta_measured, np.cumsum(g_pos), np.r_[0.0, np.cumsum(g_vel)], ROBOT)
    np.testing.assert_allclose(got[0], expected[0], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(got[1], expected[1], rtol=1e-12, atol=1e-17)


def test_observer_correction_outside_the_workspace_raises_the_inverse_kinematics_error():
    """A partial sum without an inverse (here the second: 0.6 m up, beyond l1 + l2) is the
    KinematicsError of inverse_kinematics_rows, naming the position, not NaN gains."""
    from regulator_pkg.core.internal_model import observer_correction
    from robot_sim_pkg.core.kinematics import KinematicsError

    positions = np.array([[0.0, 0.01, 0.0], [0.0, 0.59, 0.0], [0.0, 0.0, 0.0]])
    velocities = np.zeros((2, 3))
    with pytest.raises(KinematicsError, match=r'outside the workspace'):
        observer_correction(positions, velocities, np.zeros(3), np.ones(3), np.zeros(3), ROBOT)


def test_observer_correction_in_an_order_is_the_correction_of_the_permuted_rows_put_back():
    """``order`` (the drift first, HarmonicObserver's): the partial sums run over the oscillators
    in that order; the result equals permuting the rows, correcting and permuting back, bit for
    bit, and the default order is the stored one. Outside the workspace the error names the
    partial sum in that order."""
    from regulator_pkg.core.internal_model import observer_correction
    from robot_sim_pkg.core.kinematics import KinematicsError

    rng = np.random.default_rng(9)
    pos, vel = heart_state(rng)
    g_pos, g_vel = rng.normal(size=N + 1), rng.normal(size=N) * 10.0
    theta_measured = inverse_kinematics(pos.sum(axis=0) + rng.normal(scale=1e-3, size=3), ROBOT)
    order = np.r_[N - 1, 0 : N - 1]
    pos_order = np.r_[0, 1 + order]
    sums = np.cumsum(g_pos[pos_order]), np.r_[0.0, np.cumsum(g_vel[order])]
    got = observer_correction(pos, vel, theta_measured, *sums, ROBOT, order)
    want_pos, want_vel = observer_correction(pos[pos_order], vel[order], theta_measured, *sums, ROBOT)
    assert np.array_equal(got[0][pos_order], want_pos) and np.array_equal(got[1][order], want_vel)
    plain = np.cumsum(g_pos), np.r_[0.0, np.cumsum(g_vel)]
    for a, b in zip(
        observer_correction(pos, vel, theta_measured, *plain, ROBOT),
        observer_correction(pos, vel, theta_measured, *plain, ROBOT, np.arange(N)),
        strict=True,
    ):
        assert np.array_equal(a, b)
    # stored: 0.01, then -0.59 and +0.59 up; summed in order [1, 0] the second partial sum is 0.6 m up
    far = np.array([[0.0, 0.01, 0.0], [0.0, -0.59, 0.0], [0.0, 0.59, 0.0]])
    with pytest.raises(KinematicsError, match=r'0\. , 0\.6, 0\. '):
        observer_correction(
            far, np.zeros((2, 3)), np.zeros(3), np.ones(3), np.zeros(3), ROBOT, np.array([1, 0])
        )
