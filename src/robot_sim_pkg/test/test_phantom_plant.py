"""PhantomPlant: exact agreement with the generic integrator, saturation, rejection, timing.

References: ``integrator.rk4_substeps(phantom_model.forward_dynamics_closed_form, ...)`` (the
plant's documented definition) must equal ``PhantomPlant.step`` bit for bit; step stamps are
t_k = round(k * 1e9 / f) ns (architecture.md, "Time").
"""

import math

import numpy as np
import pytest

from robot_sim_pkg.core.integrator import rk4_substeps
from robot_sim_pkg.core.phantom_model import (
    PhantomParams,
    forward_dynamics_closed_form,
    gravity_hold_torque,
    gravity_vector,
)
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams, rk4_phantom, watchdog_hold_torque

PHANTOM = PhantomParams()


@pytest.mark.parametrize(('rate', 'substeps'), [(1000.0, 2), (257.0, 1), (257.0, 4)])
def test_plant_equals_generic_rk4_bit_for_bit(rate, substeps):
    rng = np.random.default_rng(11)
    plant = PhantomPlant(
        PHANTOM, PlantParams(control_rate=rate, substeps=substeps), (0.1, -0.2, 0.3), (0.5, 0.0, -0.4)
    )
    x = np.array([0.1, -0.2, 0.3, 0.5, 0.0, -0.4])
    for k in range(300):
        tau = rng.uniform(-2.0, 2.0, 3)
        applied = plant.step(tau)
        assert np.array_equal(applied, np.clip(tau, -np.array(PHANTOM.torque_peak), PHANTOM.torque_peak))
        x = rk4_substeps(forward_dynamics_closed_form, k / rate, x, applied, 1.0 / rate, substeps, PHANTOM)
        theta, dtheta = plant.state
        assert np.array_equal(theta, x[:3]) and np.array_equal(dtheta, x[3:])


def test_rk4_phantom_matches_generic_on_random_states():
    rng = np.random.default_rng(12)
    for _ in range(500):
        x = rng.uniform(-2.0, 2.0, 6)
        tau = rng.uniform(-1.5, 1.5, 3)
        substeps = int(rng.integers(1, 5))
        fast = np.array(rk4_phantom(x, tau, 1e-3, substeps, PHANTOM))
        assert np.array_equal(
            fast, rk4_substeps(forward_dynamics_closed_form, 0.0, x, tau, 1e-3, substeps, PHANTOM)
        )


def test_two_plants_with_the_same_torques_agree_exactly():
    rng = np.random.default_rng(13)
    torques = rng.uniform(-1.0, 1.0, size=(200, 3))
    a = PhantomPlant(PHANTOM, PlantParams())
    b = PhantomPlant(PHANTOM, PlantParams())
    for tau in torques:
        a.step(tau)
        b.step(list(tau))  # any sequence of floats
    assert a.state_tuple == b.state_tuple


def test_saturation_counts_every_saturated_step():
    plant = PhantomPlant(PHANTOM, PlantParams())
    peak = np.array(PHANTOM.torque_peak)
    commands = [
        np.zeros(3),
        np.array([2.0, 0.0, 0.0]),
        np.array([-2.0, -1.5, 1.5]),
        peak,
        np.array([0.0, 0.0, -1.45]),
    ]
    applied = [plant.step(c) for c in commands]
    assert np.array_equal(applied[1], [1.72, 0.0, 0.0])
    assert np.array_equal(applied[2], [-1.72, -1.44, 1.44])
    assert np.array_equal(applied[3], peak)  # exactly at the limit is not saturation
    assert np.array_equal(applied[4], [0.0, 0.0, -1.44])
    assert plant.counters['saturated_steps'] == 3
    assert plant.counters['saturated_joint_steps'] == 5
    assert plant.counters['steps'] == 5
    assert np.array_equal(plant.last_applied, [0.0, 0.0, -1.44])


def test_saturation_can_be_disabled():
    plant = PhantomPlant(PHANTOM, PlantParams(saturate_at_peak=False))
    assert np.array_equal(plant.step([3.0, 0.0, 0.0]), [3.0, 0.0, 0.0])
    assert plant.counters['saturated_steps'] == 0


@pytest.mark.parametrize(
    'tau', [[0.0, math.nan, 0.0], [math.inf, 0.0, 0.0], [0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
)
def test_bad_torque_is_refused_and_never_integrated(tau):
    plant = PhantomPlant(PHANTOM, PlantParams(), (0.1, 0.2, 0.3), (0.1, 0.0, 0.0))
    before = plant.state_tuple
    with pytest.raises(ValueError, match='three finite numbers'):
        plant.step(tau)
    assert plant.state_tuple == before
    assert plant.step_index == 0
    assert plant.counters['rejected_torques'] == 1
    assert plant.counters['steps'] == 0


def test_timing_is_exact_fixed_step():
    plant = PhantomPlant(PHANTOM, PlantParams(control_rate=257.0))
    assert plant.dt == 1.0 / 257.0
    for _ in range(257 * 3):
        plant.step(gravity_vector(plant.state[0], PHANTOM))
    assert plant.step_index == 771
    assert plant.time_ns == 3_000_000_000
    assert plant.time == 771 * (1.0 / 257.0)
    plant_1k = PhantomPlant(PHANTOM, PlantParams())
    plant_1k.step(np.zeros(3))
    assert plant_1k.time_ns == 1_000_000


def test_gravity_compensated_home_pose_stays_at_rest():
    plant = PhantomPlant(PHANTOM, PlantParams())
    for _ in range(1000):
        plant.step(gravity_vector(plant.state[0], PHANTOM))
    theta, dtheta = plant.state
    assert np.array_equal(theta, np.zeros(3)) and np.array_equal(dtheta, np.zeros(3))


def test_uncompensated_arm_falls():
    """With tau = 0 at theta = 0, N(0) = (0, T0, 0) accelerates joint 2 by -T0 / I4 (eq. 8)."""
    plant = PhantomPlant(PHANTOM, PlantParams())
    plant.step(np.zeros(3))
    _, dtheta = plant.state
    expected = -PHANTOM.gravity[0] / PHANTOM.inertia[4] * plant.dt
    assert dtheta[1] == pytest.approx(expected, rel=1e-12)  # measured 5.1e-13 (RK4 over 1 ms from rest)


def test_joint_limit_steps_are_counted_not_enforced():
    plant = PhantomPlant(PHANTOM, PlantParams(), theta0=(0.99, 0.0, 0.0), dtheta0=(1.0, 0.0, 0.0))
    lower, upper = np.asarray(PHANTOM.joint_lower), np.asarray(PHANTOM.joint_upper)
    outside = 0  # steps that ended outside the joint limits, from the states themselves
    for _ in range(50):
        plant.step(gravity_vector(plant.state[0], PHANTOM))
        theta = plant.state[0]
        outside += bool(np.any(theta < lower) or np.any(theta > upper))
    assert plant.state[0][0] > 1.0  # not enforced: the arm moved on past the limit
    assert 0 < outside < 50 and plant.counters['joint_limit_steps'] == outside


def test_watchdog_hold_torque():
    theta = np.array([0.2, 0.3, -0.4])
    dtheta = np.array([1.0, -2.0, 0.5])
    assert np.array_equal(
        watchdog_hold_torque(theta, dtheta, PHANTOM, 0.0), gravity_hold_torque(theta, PHANTOM)
    )
    tau = watchdog_hold_torque(theta, dtheta, PHANTOM, 0.05)
    assert np.allclose(tau, gravity_vector(theta, PHANTOM) - 0.05 * dtheta, atol=1e-15)
    big = watchdog_hold_torque(theta, np.array([100.0, -100.0, 100.0]), PHANTOM, 0.05)
    assert np.array_equal(big, [-1.72, 1.44, -1.44])


def test_watchdog_hold_brings_the_arm_to_rest():
    plant = PhantomPlant(PHANTOM, PlantParams(), theta0=(0.1, 0.2, 0.1), dtheta0=(0.5, -0.5, 0.5))
    for _ in range(3000):
        theta, dtheta = plant.state
        plant.step(watchdog_hold_torque(theta, dtheta, PHANTOM, 0.05))
    assert np.max(np.abs(plant.state[1])) < 1e-12  # measured 3.4e-17 rad/s after 3 s


@pytest.mark.parametrize(
    ('kwargs', 'field'),
    [
        ({'control_rate': 0.0}, 'control_rate'),
        ({'control_rate': math.nan}, 'control_rate'),
        ({'substeps': 0}, 'substeps'),
        ({'substeps': 1.5}, 'substeps'),
        ({'saturate_at_peak': 'yes'}, 'saturate_at_peak'),
    ],
)
def test_plant_params_validation(kwargs, field):
    with pytest.raises(ValueError, match=rf'PlantParams\.{field}'):
        PlantParams(**kwargs)


@pytest.mark.parametrize(
    ('kwargs', 'name'), [({'theta0': (0.0, math.nan, 0.0)}, 'theta0'), ({'dtheta0': (0.0, 0.0)}, 'dtheta0')]
)
def test_plant_initial_state_validation(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PhantomPlant(PHANTOM, PlantParams(), **kwargs)
