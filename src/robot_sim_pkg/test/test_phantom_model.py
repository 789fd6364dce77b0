"""Properties of the PHANToM 1.5 model (eq. 6, Tables 1-2) and kinematics (eq. 9), without ROS.

References and tolerances:
* Mdot - 2C skew-symmetric (passivity of Christoffel-symbol C): |N + N^T| <= 1e-10.
* M symmetric (exactly) and positive definite (min eigenvalue > 0) over a grid of the joint
  ranges and beyond (the validation claims it for every theta).
* dM/dtheta against central differences of M (h = 1e-6): 1e-9 kg m^2.
* forward_dynamics_closed_form against forward_dynamics (numpy solve of the matrix form): 1e-12
  relative.
* Energy: with tau = N(theta) the kinetic energy is conserved; over 10 s of RK4 at 1 ms its drift
  stays below 1e-9 of its initial value.  With tau = 0, kinetic + potential energy likewise.
* FK/IK round trip: |p(IK(p)) - p| <= 1e-12 m on random poses in the joint ranges.
* Jacobian against central differences (h = 1e-6): 1e-9 m/rad.
"""

import math

import numpy as np
import pytest

from robot_sim_pkg.core.integrator import rk4_step
from robot_sim_pkg.core.kinematics import (
    KinematicsError,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    jacobian_derivative,
)
from robot_sim_pkg.core.phantom_model import (
    PhantomParams,
    _dynamics_terms,
    _torque_terms,
    accelerations_kernel,
    coriolis_matrix,
    forward_dynamics,
    forward_dynamics_closed_form,
    gravity_vector,
    inertia_matrix,
    inertia_partials,
    inverse_dynamics,
    joint_accelerations,
    joint_torques,
    joint_torques_and_inertia,
    kinetic_energy,
    potential_energy,
)

PARAMS = PhantomParams()
PAPER_TABLE = PhantomParams(gravity_form='paper_table')


def _joint_grid(params: PhantomParams, n: int = 9) -> np.ndarray:
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(params.joint_lower, params.joint_upper)]
    return np.stack(np.meshgrid(*axes, indexing='ij'), axis=-1).reshape(-1, 3)


def _random_states(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    theta = rng.uniform(PARAMS.joint_lower, PARAMS.joint_upper, size=(n, 3))
    dtheta = rng.uniform(-3.0, 3.0, size=(n, 3))
    return theta, dtheta


def test_mdot_minus_2c_is_skew_symmetric():
    theta, dtheta = _random_states(1, 200)
    for q, dq in zip(theta, dtheta):
        mdot = np.einsum('kij,k->ij', inertia_partials(q, PARAMS), dq)
        n = mdot - 2.0 * coriolis_matrix(q, dq, PARAMS)
        assert np.max(np.abs(n + n.T)) <= 1e-10


def test_inertia_partials_match_finite_differences():
    theta, _ = _random_states(2, 50)
    h = 1e-6
    for q in theta:
        dm = inertia_partials(q, PARAMS)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd = (inertia_matrix(q + e, PARAMS) - inertia_matrix(q - e, PARAMS)) / (2.0 * h)
            assert np.max(np.abs(dm[k] - fd)) <= 1e-9


def test_inertia_symmetric_positive_definite_over_the_workspace():
    wide = PhantomParams(joint_lower=(-math.pi, -math.pi, -math.pi), joint_upper=(math.pi, math.pi, math.pi))
    for params, grid in ((PARAMS, _joint_grid(PARAMS)), (wide, _joint_grid(wide, 13))):
        min_eig = math.inf
        for q in grid:
            m = inertia_matrix(q, params)
            assert np.array_equal(m, m.T)
            min_eig = min(min_eig, float(np.linalg.eigvalsh(m)[0]))
        assert min_eig > 0.0
    # The bound the validation uses (I0 - |I1| - |I2| - 2|I3|) is below every M11 seen.
    i0, i1, i2, i3, _, _ = PARAMS.inertia
    assert i0 - abs(i1) - abs(i2) - 2 * abs(i3) > 0.0


def test_paper_c23_and_corrected_c32():
    """Table 1: C23 = I3 cos(t2 - t3) dt3; C32 is the table's with the sign corrected."""
    q = np.array([0.3, 0.4, -0.2])
    dq = np.array([0.7, -1.1, 0.5])
    c = coriolis_matrix(q, dq, PARAMS)
    i3 = PARAMS.inertia[3]
    assert c[1, 2] == pytest.approx(i3 * math.cos(q[1] - q[2]) * dq[2], abs=1e-15)
    assert c[2, 1] == pytest.approx(-i3 * math.cos(q[1] - q[2]) * dq[1], abs=1e-15)


@pytest.mark.parametrize('params', [PARAMS, PAPER_TABLE], ids=['kinematic', 'paper_table'])
def test_closed_form_dynamics_match_matrix_form(params):
    theta, dtheta = _random_states(3, 300)
    rng = np.random.default_rng(4)
    for q, dq in zip(theta, dtheta):
        u = rng.uniform(-1.5, 1.5, 3)
        x = np.concatenate((q, dq))
        ref = forward_dynamics(0.0, x, u, params)
        fast = forward_dynamics_closed_form(0.0, x, u, params)
        assert np.max(np.abs(fast - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_inverse_dynamics_inverts_forward_dynamics():
    theta, dtheta = _random_states(5, 50)
    rng = np.random.default_rng(6)
    for q, dq in zip(theta, dtheta):
        tau = rng.uniform(-1.0, 1.0, 3)
        ddq = forward_dynamics(0.0, np.concatenate((q, dq)), tau, PARAMS)[3:]
        assert np.max(np.abs(inverse_dynamics(q, dq, ddq, PARAMS) - tau)) <= 1e-12


@pytest.mark.parametrize('params', [PARAMS, PAPER_TABLE], ids=['kinematic', 'paper_table'])
def test_potential_energy_gradient_is_gravity(params):
    theta, _ = _random_states(7, 50)
    h = 1e-6
    for q in theta:
        grad = [
            (potential_energy(q + h * e, params) - potential_energy(q - h * e, params)) / (2 * h)
            for e in np.eye(3)
        ]
        assert np.max(np.abs(np.array(grad) - gravity_vector(q, params))) <= 1e-9


def _energy_drift(f, x0: np.ndarray, energy, seconds: float = 10.0, dt: float = 1e-3) -> tuple[float, float]:
    x = x0.copy()
    e0 = energy(x)
    worst = 0.0
    for k in range(int(round(seconds / dt))):
        x = rk4_step(f, k * dt, x, np.zeros(3), dt, PARAMS)
        worst = max(worst, abs(energy(x) - e0))
    return e0, worst


def test_energy_conserved_with_gravity_compensation_over_10_s():
    """tau = N(theta) (evaluated continuously) cancels gravity: kinetic energy is conserved."""

    def compensated(t, x, u, params):
        return forward_dynamics_closed_form(t, x, gravity_vector(x[:3], params), params)

    x0 = np.array([0.1, 0.2, -0.3, 1.5, -2.0, 2.5])
    e0, drift = _energy_drift(compensated, x0, lambda x: kinetic_energy(x[:3], x[3:], PARAMS))
    assert e0 > 1e-3
    assert drift <= 1e-9 * e0


def test_total_energy_conserved_without_torque_over_10_s():
    x0 = np.array([0.0, 0.3, 0.2, 0.5, 0.0, 0.0])

    def total(x):
        return kinetic_energy(x[:3], x[3:], PARAMS) + potential_energy(x[:3], PARAMS)

    e0, drift = _energy_drift(forward_dynamics_closed_form, x0, total)
    assert drift <= 1e-9 * max(abs(e0), kinetic_energy(x0[:3], x0[3:], PARAMS))


def test_home_pose_facts():
    """p(0) = 0 and J(0) = diag(l1, l1, l2) (architecture.md, robot model facts)."""
    assert np.array_equal(forward_kinematics(np.zeros(3), PARAMS), np.zeros(3))
    assert np.allclose(jacobian(np.zeros(3), PARAMS), np.diag([PARAMS.l1, PARAMS.l1, PARAMS.l2]), atol=1e-15)
    assert np.linalg.cond(jacobian(np.zeros(3), PARAMS)) == pytest.approx(0.215 / 0.170, rel=1e-12)


def test_fk_ik_round_trip():
    rng = np.random.default_rng(8)
    theta = rng.uniform(PARAMS.joint_lower, PARAMS.joint_upper, size=(500, 3))
    checked = 0
    for q in theta:
        if abs(q[2] - q[1]) >= math.pi / 2 - 0.05:  # the other IK branch
            continue
        p = forward_kinematics(q, PARAMS)
        q_ik = inverse_kinematics(p, PARAMS)
        assert np.max(np.abs(forward_kinematics(q_ik, PARAMS) - p)) <= 1e-12
        assert np.max(np.abs(q_ik - q)) <= 1e-9
        checked += 1
    assert checked > 400


def test_ik_reports_singularities_and_outside_workspace():
    with pytest.raises(KinematicsError, match='outside the workspace'):
        inverse_kinematics(np.array([0.0, 0.0, 1.0]), PARAMS)
    with pytest.raises(KinematicsError, match='shoulder singularity'):
        inverse_kinematics(np.array([0.0, 0.1, -PARAMS.l1]), PARAMS)
    # Fully stretched arm: cos(t2 - t3) = 0.
    stretched = forward_kinematics(np.array([0.0, 0.2, 0.2 + math.pi / 2]), PARAMS)
    with pytest.raises(KinematicsError, match=r'singularity|outside the workspace'):
        inverse_kinematics(stretched, PARAMS)
    with pytest.raises(KinematicsError, match='non-finite'):
        inverse_kinematics(np.array([np.nan, 0.0, 0.0]), PARAMS)


def test_jacobian_and_its_derivative_match_finite_differences():
    theta, dtheta = _random_states(9, 100)
    h = 1e-6
    for q, dq in zip(theta, dtheta):
        fd = np.column_stack(
            [
                (forward_kinematics(q + h * e, PARAMS) - forward_kinematics(q - h * e, PARAMS)) / (2 * h)
                for e in np.eye(3)
            ]
        )
        assert np.max(np.abs(jacobian(q, PARAMS) - fd)) <= 1e-9
        fd_dot = (jacobian(q + h * dq, PARAMS) - jacobian(q - h * dq, PARAMS)) / (2 * h)
        assert np.max(np.abs(jacobian_derivative(q, dq, PARAMS) - fd_dot)) <= 1e-8


def test_indefinite_inertia_rejected_naming_the_field():
    bad = list(PARAMS.inertia)
    bad[3] = 0.01  # I3^2 > I4 I5: the (t2, t3) block is indefinite somewhere
    with pytest.raises(ValueError, match=r'PhantomParams\.inertia.*indefinite'):
        PhantomParams(inertia=tuple(bad))
    bad = list(PARAMS.inertia)
    bad[0] = 1e-4  # M11 < 0 for some theta
    with pytest.raises(ValueError, match=r'PhantomParams\.inertia'):
        PhantomParams(inertia=tuple(bad))


@pytest.mark.parametrize(
    ('changes', 'field'),
    [
        ({'l1': -0.2}, 'l1'),
        ({'l2': float('nan')}, 'l2'),
        ({'gravity': (1.0,)}, 'gravity'),
        ({'gravity_form': 'upside_down'}, 'gravity_form'),
        ({'torque_peak': (1.72, 1.44, -1.0)}, 'torque_peak'),
        ({'torque_continuous': (2.0, 0.32, 0.32)}, 'torque_continuous'),
        ({'joint_lower': (1.0, -0.6, -0.8)}, 'joint_lower'),
        ({'inertia': (1.0, 0.0, 0.0, 0.0, float('inf'), 1.0)}, 'inertia'),
    ],
)
def test_params_validation_names_the_field(changes, field):
    with pytest.raises(ValueError, match=rf'PhantomParams\.{field}'):
        PARAMS.with_changes(**changes)


def test_from_mapping_rejects_unknown_keys():
    with pytest.raises(ValueError, match='unknown parameter'):
        PhantomParams.from_mapping({'l3': 0.1})


def _table_coriolis(q, dq, params):
    """C with Table 1's printed C32 = +I3 cos(t2 - t3) dt2 (the sign error the model corrects)."""
    c = coriolis_matrix(q, dq, params)
    c[2, 1] = -c[2, 1]
    return c


def test_table_c32_sign_breaks_skew_symmetry_and_energy():
    """Negative control: the two property tests above detect the paper's C32 sign error."""
    q, dq = np.array([0.1, 0.2, -0.3]), np.array([1.5, -2.0, 2.5])
    mdot = np.einsum('kij,k->ij', inertia_partials(q, PARAMS), dq)
    n = mdot - 2.0 * _table_coriolis(q, dq, PARAMS)
    assert np.max(np.abs(n + n.T)) > 1e-4

    def table_model(t, x, u, params):
        q, dq = x[:3], x[3:]
        ddq = np.linalg.solve(inertia_matrix(q, params), -_table_coriolis(q, dq, params) @ dq)
        return np.concatenate((dq, ddq))

    x0 = np.concatenate((q, dq))
    e0, drift = _energy_drift(table_model, x0, lambda x: kinetic_energy(x[:3], x[3:], PARAMS), seconds=1.0)
    assert drift > 1e-3 * e0


def test_scalar_inverse_dynamics_inverts_the_scalar_forward_dynamics():
    """joint_torques(joint_accelerations(tau)) == tau to rounding, and agrees with inverse_dynamics."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(-0.8, 0.8, 3)
        dq = rng.normal(scale=2.0, size=3)
        tau = rng.uniform(-1.0, 1.0, 3)
        ddq = joint_accelerations(q[1], q[2], *dq, *tau)
        back = joint_torques(tuple(q), tuple(dq), ddq)
        np.testing.assert_allclose(back, tau, rtol=0, atol=1e-12)
        np.testing.assert_allclose(back, inverse_dynamics(q, dq, np.array(ddq)), rtol=0, atol=1e-12)


def _generic_accelerations(t2, t3, w1, w2, w3, u1, u2, u3, params):
    """eq. (8) by the generic formulas (``_dynamics_terms``) and the block solve, as written before
    the scalar kernels were unrolled: the reference for their bits."""
    m11, m23, _, _, _, h1, h2, h3, n2, n3 = _dynamics_terms(t2, t3, w1, w2, w3, params)
    _, _, _, _, i4, i5 = params.inertia
    r1, r2, r3 = u1 - h1, u2 - h2 - n2, u3 - h3 - n3
    det = i4 * i5 - m23 * m23
    return r1 / m11, (i5 * r2 - m23 * r3) / det, (i4 * r3 - m23 * r2) / det


@pytest.mark.parametrize('params', [PARAMS, PAPER_TABLE, PARAMS.with_changes(gravity=(-0.02, -0.07))])
def test_scalar_kernels_give_the_generic_formulas_bits(params):
    """joint_accelerations, accelerations_kernel and joint_torques (written out for speed) equal the
    generic ``_dynamics_terms`` / ``_torque_terms`` bit for bit, on random states."""
    rng = np.random.default_rng(12)
    kernel = accelerations_kernel(params)
    for _ in range(300):
        t2, t3 = rng.uniform(-1.5, 1.5, 2).tolist()
        w = tuple(rng.normal(scale=3.0, size=3).tolist())
        u = tuple(rng.uniform(-2.0, 2.0, 3).tolist())
        reference = _generic_accelerations(t2, t3, *w, *u, params)
        assert joint_accelerations(t2, t3, *w, *u, params) == reference
        assert kernel(t2, t3, *w, *u) == reference
        assert joint_torques((0.3, t2, t3), w, u, params) == _torque_terms(t2, t3, w, u, params)
        tau, m11, m23 = joint_torques_and_inertia((0.3, t2, t3), w, u, params)
        assert tau == _torque_terms(t2, t3, w, u, params)
        assert np.array_equal(inertia_matrix(np.array([0.3, t2, t3]), params)[[0, 1], [0, 2]], [m11, m23])


#: Table 2's inertia parameters I0..I5 [1e-4 kg m^2], typed in from the paper.
TABLE2_INERTIA_E4 = (28.328, 11.319, -3.9120, 4.5615, 24.264, 9.3189)


@pytest.mark.parametrize(
    ('theta', 'm11_e4', 'm23_e4'),
    [
        # Hand-computed from Table 1 as phantom_model states it: M11 = I0 + I1 cos 2t2 + I2 cos 2t3
        # + 2 I3 cos t2 sin t3, M22 = I4, M33 = I5, M23 = M32 = -I3 sin(t2 - t3), M12 = M13 = 0.
        ((0.0, 0.0, 0.0), 28.328 + 11.319 - 3.9120, 0.0),  # 35.735
        ((0.7, math.pi / 2, 0.0), 28.328 - 11.319 - 3.9120, -4.5615),  # 13.097
        ((-0.4, 0.0, math.pi / 2), 28.328 + 11.319 + 3.9120 + 2 * 4.5615, 4.5615),  # 52.682
        ((0.0, math.pi / 3, math.pi / 6), 28.328 - 11.319 / 2 - 3.9120 / 2 + 4.5615 / 2, -4.5615 / 2),
    ],
    ids=['zero', 't2_90deg', 't3_90deg', 't2_60_t3_30'],
)
def test_inertia_matrix_equals_table_1_at_hand_computed_poses(theta, m11_e4, m23_e4):
    """M(theta) pinned to Table 1's entries with Table 2's numbers, at poses whose trigonometry is
    exact (values worked by hand, not by the model's code); theta1 does not enter."""
    params = PhantomParams()
    assert params.inertia == pytest.approx([v * 1e-4 for v in TABLE2_INERTIA_E4], rel=1e-15)
    i4, i5 = TABLE2_INERTIA_E4[4] * 1e-4, TABLE2_INERTIA_E4[5] * 1e-4
    expected = np.array([[m11_e4 * 1e-4, 0.0, 0.0], [0.0, i4, m23_e4 * 1e-4], [0.0, m23_e4 * 1e-4, i5]])
    np.testing.assert_allclose(inertia_matrix(np.array(theta), params), expected, rtol=1e-12, atol=1e-17)
