"""The safety supervisor core (no ROS): every limit triggers its cause; the safe state keeps the
tip inside the envelope while the heart moves and brings a diverging command to rest inside it;
no torque step beyond max_torque_rate * dt; resumption automatic and latched; determinism; a
passing command goes through bit for bit.

Closed loops use the real plant (``PhantomPlant``, RK4 at 1 kHz) and a heart that moves like the
bundled benchmark (peak-to-peak 7 / 15 / 10 mm, cardiac 1.2 Hz with harmonics, breathing 0.25 Hz).
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from robot_sim_pkg.core.kinematics import forward_kinematics, hessian_product, jacobian
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque, inverse_dynamics
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from robot_sim_pkg.core.safety_supervisor import (
    LATCHED,
    SAFE_STATE,
    TRACKING,
    SafetySupervisor,
    SafetySupervisorParams,
)

PHANTOM = PhantomParams()
RATE = 1000.0
DT = 1.0 / RATE
#: Default limits without the start-up acquisition window (the tests start converged).
PARAMS = SafetySupervisorParams(acquisition_time=0.0)
STEP_BOUND = PARAMS.max_torque_rate * DT  # 0.5 N m per 1 kHz step


def heart(t: float) -> np.ndarray:
    """POI [m]: benchmark-like motion around the origin (amplitudes 3.5 / 7.5 / 5 mm)."""
    wc, wr = 2 * math.pi * 1.2, 2 * math.pi * 0.25
    s = math.sin(wc * t) + 0.3 * math.sin(2 * wc * t + 0.5) + 0.1 * math.sin(3 * wc * t + 1.0)
    b = math.sin(wr * t)
    return np.array([2.5e-3 * s + 1.0e-3 * b, 5.5e-3 * s + 2.0e-3 * b, 3.5e-3 * s + 1.5e-3 * b])


def _supervisor(**changes) -> SafetySupervisor:
    return SafetySupervisor(replace(PARAMS, **changes), PHANTOM, RATE)


def _one_step(sup: SafetySupervisor, tau, theta=(0.0, 0.0, 0.0), dtheta=(0.0, 0.0, 0.0), t_ns=0, **kw):
    sup.add_poi(0, forward_kinematics(np.array(theta), PHANTOM))
    return sup.filter(t_ns, np.array(theta), np.array(dtheta), tau, **kw)


HOLD = gravity_hold_torque(np.zeros(3), PHANTOM)


@pytest.mark.parametrize(
    ('cause', 'changes', 'tau', 'dtheta', 'kw'),
    [
        ('controller_failure', {}, HOLD, (0, 0, 0), {'controller_failed': True}),
        ('non_finite_command', {}, np.array([math.nan, 0.0, 0.0]), (0, 0, 0), {}),
        ('non_finite_command', {}, None, (0, 0, 0), {}),
        ('stale_command', {}, HOLD, (0, 0, 0), {'command_age_s': 0.06}),
        # 1 m/s tip speed relative to the heart: stopping at 100 m/s^2 needs 5 mm > 3 mm
        ('envelope', {}, HOLD, (5.0, 0, 0), {}),
        # each face of the workspace box: the tip moved past it by one joint's velocity
        ('workspace', {'envelope': 0.1, 'workspace_max': (1e-5, 0.03, 0.03)}, HOLD, (0.2, 0, 0), {}),
        ('workspace', {'envelope': 0.1, 'workspace_max': (0.03, 1e-5, 0.03)}, HOLD, (0, 0.2, 0), {}),
        ('workspace', {'envelope': 0.1, 'workspace_max': (0.03, 0.03, 1e-5)}, HOLD, (0, 0, 0.2), {}),
        ('workspace', {'envelope': 0.1, 'workspace_min': (-1e-5, -0.03, -0.03)}, HOLD, (-0.2, 0, 0), {}),
        ('workspace', {'envelope': 0.1, 'workspace_min': (-0.03, -0.03, -1e-5)}, HOLD, (0, 0, -0.2), {}),
        ('tip_speed', {'envelope': 0.1}, HOLD, (5.5, 0, 0), {}),
        # 1 N m on joint 2 from rest: 89 m/s^2 at the tip
        (
            'tip_acceleration',
            {'envelope': 0.1, 'max_tip_acceleration': 50.0},
            HOLD + np.array([0.0, 1.0, 0.0]),
            (0, 0, 0),
            {},
        ),
        ('joint_velocity', {'envelope': 0.1, 'max_joint_velocity': (0.1, 5.0, 5.0)}, HOLD, (0.2, 0, 0), {}),
        ('joint_velocity', {'envelope': 0.1, 'max_joint_velocity': (5.0, 0.1, 5.0)}, HOLD, (0, 0.2, 0), {}),
        ('joint_velocity', {'envelope': 0.1, 'max_joint_velocity': (5.0, 5.0, 0.1)}, HOLD, (0, 0, 0.2), {}),
    ],
)
def test_each_limit_triggers_its_cause_and_is_counted(cause, changes, tau, dtheta, kw):
    sup = _supervisor(**changes)
    out = _one_step(sup, tau, dtheta=dtheta, **kw)
    assert (out.state, out.cause) == (SAFE_STATE, cause)
    assert [(e.kind, e.cause) for e in out.events] == [(SAFE_STATE, cause)]
    assert sup.counters['safety_events'] == 1 and sup.counters[f'safety_cause_{cause}'] == 1
    assert np.all(np.isfinite(out.tau)) and np.all(np.abs(out.tau) <= np.asarray(PHANTOM.torque_peak))


def test_envelope_and_heart_timeout_from_the_poi():
    sup = _supervisor()
    sup.add_poi(0, (0.0031, 0.0, 0.0))  # 3.1 mm from the tip at home
    assert sup.filter(0, np.zeros(3), np.zeros(3), HOLD).cause == 'envelope'
    sup = _supervisor()
    sup.add_poi(0, (0.0, 0.0, 0.0))
    assert sup.filter(200_000_000, np.zeros(3), np.zeros(3), HOLD).state == TRACKING  # 0.2 s: still fresh
    assert sup.filter(200_000_001, np.zeros(3), np.zeros(3), HOLD).cause == 'heart_data_stopped'
    # A NaN sample is not heart data: counted, the previous one stays the latest.
    sup = _supervisor()
    sup.add_poi(0, (0.0, 0.0, 0.0))
    sup.add_poi(100_000_000, (math.nan, 0.0, 0.0))
    assert sup.filter(150_000_000, np.zeros(3), np.zeros(3), HOLD).state == TRACKING
    assert sup.counters['safety_non_finite_poi'] == 1


def test_acquisition_allows_the_start_up_distance():
    sup = SafetySupervisor(SafetySupervisorParams(), PHANTOM, RATE)  # acquisition 1 s, 6 mm
    sup.add_poi(0, (0.0, 0.0055, 0.0))
    assert sup.filter(0, np.zeros(3), np.zeros(3), HOLD).state == TRACKING
    sup.add_poi(999_000_000, (0.0, 0.0055, 0.0))
    assert sup.filter(999_000_000, np.zeros(3), np.zeros(3), HOLD).state == TRACKING
    # after acquisition: 3 mm + 0.15 m/s x the sample's 1 ms age = 3.15 mm < 5.5 mm
    assert sup.filter(1_000_000_000, np.zeros(3), np.zeros(3), HOLD).cause == 'envelope'


def test_a_passing_command_goes_through_bit_for_bit():
    sup = _supervisor()
    tau = np.array([0.0123456789, -0.3, 0.25])
    out = _one_step(sup, tau)
    assert out.state == TRACKING and out.events == () and out.tau.tolist() == tau.tolist()


def closed_loop(
    command,
    seconds: float,
    *,
    sample_rate: float = 257.0,
    params: SafetySupervisorParams = PARAMS,
):
    """Plant + supervisor; ``command(k, theta, dtheta) -> (tau, failed)``; the tip starts on the heart.

    Returns (distance to the true heart at t_k [m], supervised torques, states, supervisor,
    the supervisor's distance to the latest measured POI [m]).
    """
    theta0 = np.linalg.solve(jacobian(np.zeros(3), PHANTOM), heart(0.0))  # near the POI at t = 0
    plant = PhantomPlant(PHANTOM, PlantParams(control_rate=RATE), theta0)
    sup = SafetySupervisor(params, PHANTOM, RATE)
    n = round(seconds * RATE)
    period_ns = round(1e9 / sample_rate)
    next_sample = 0
    distance, torques, states, measured = np.empty(n), np.empty((n, 3)), [], np.empty(n)
    for k in range(n):
        t_ns = round(k * 1e9 / RATE)
        while next_sample <= t_ns:
            sup.add_poi(next_sample, heart(next_sample * 1e-9))
            next_sample += period_ns
        theta, dtheta = plant.state
        tau, failed = command(k, theta, dtheta)
        out = sup.filter(t_ns, theta, dtheta, tau, controller_failed=failed)
        plant.step(out.tau)
        distance[k] = np.linalg.norm(forward_kinematics(theta, PHANTOM) - heart(k * DT))
        torques[k], measured[k], _ = out.tau, out.distance, states.append(out.state)
    return distance, torques, states, sup, measured


def _failed_from(k0: int):
    """A controller that holds gravity and reports failure from step k0 on."""
    return lambda k, theta, dtheta: (gravity_hold_torque(theta, PHANTOM), k >= k0)


@pytest.mark.parametrize(
    ('sample_rate', 'bar_measured_mm', 'bar_true_mm'), [(257.0, 2.0, 2.0), (25.0, 3.5, 4.0)]
)
def test_safe_state_keeps_the_tip_on_the_moving_heart(sample_rate, bar_measured_mm, bar_true_mm):
    """Controller failure from t = 0: the safe law alone follows the heart for 4 s (5 beats, one
    breath). Measured with 257 Hz samples: 1.49 mm from the latest measured POI (the envelope's
    measure), 1.55 mm from the true heart. With 25 Hz samples the latest one is up to 40 ms old
    while this heart moves at up to 80 mm/s: 3.18 / 3.22 mm (a perfect follower of the true
    heart would be 3.2 mm from the stale sample), so the bar there is envelope + 0.5 mm."""
    distance, torques, states, sup, measured = closed_loop(_failed_from(0), 4.0, sample_rate=sample_rate)
    assert set(states) == {SAFE_STATE} and sup.counters['safety_events'] == 1
    assert measured.max() <= bar_measured_mm * 1e-3, f'{measured.max() * 1e3:.3f} mm'
    assert distance.max() <= bar_true_mm * 1e-3, f'{distance.max() * 1e3:.3f} mm'
    assert np.abs(np.diff(torques, axis=0)).max() <= STEP_BOUND + 1e-12


def _heart_motion(t: float, h: float = 1e-4):
    """(y, dy/dt, d2y/dt2) of ``heart`` by central differences."""
    y0, yp, ym = heart(t), heart(t + h), heart(t - h)
    return y0, (yp - ym) / (2 * h), (yp - 2 * y0 + ym) / (h * h)


def _good(k, theta, dtheta):
    """A tracking controller (Cartesian computed torque on the true heart, 60 rad/s)."""
    y, yd, ydd = _heart_motion(k * DT)
    jac = jacobian(theta, PHANTOM)
    v = jac @ dtheta
    a = ydd + 3600.0 * (y - forward_kinematics(theta, PHANTOM)) + 120.0 * (yd - v)
    ddtheta = np.linalg.solve(jac, a - hessian_product(theta, dtheta, dtheta, PHANTOM))
    return inverse_dynamics(theta, dtheta, ddtheta, PHANTOM)


def _bang(k0: int, push=(0.0, 1.0, 0.0)):
    """A diverging controller: ``_good`` until step k0, then gravity plus a constant push [N m]."""

    def command(k, theta, dtheta):
        if k >= k0:
            return gravity_hold_torque(theta, PHANTOM) + np.array(push), False
        return _good(k, theta, dtheta), False

    return command


@pytest.mark.parametrize('push', [(0.0, 1.0, 0.0), (-1.7, 0.0, 0.0), (0.0, -1.4, 1.4)])
def test_a_diverging_command_is_caught_inside_the_envelope_and_brought_to_rest(push):
    """The push is caught 0-3 steps after it starts, by the envelope's stopping-point check; the
    largest distance afterwards, measured: 1.94 / 2.32 / 0.59 mm (bar: the envelope itself); the
    tip is back within 0.27 mm of the heart in the last 0.5 s (bar 0.5 mm)."""
    _distance, torques, states, sup, measured = closed_loop(_bang(500, push), 1.5)
    assert states[499] == TRACKING and TRACKING not in states[504:]  # then latched under the safe law
    assert sup.counters['safety_events'] == 1 and sup.counters['safety_cause_envelope'] == 1
    assert measured[500:].max() <= PARAMS.envelope, f'{measured[500:].max() * 1e3:.3f} mm'
    assert measured[-500:].max() <= 0.5e-3  # back on the heart
    first = states.index(SAFE_STATE)
    assert np.abs(np.diff(torques[first - 1 :], axis=0)).max() <= STEP_BOUND + 1e-12


def test_the_safe_law_caps_the_tip_acceleration_at_safe_max_acceleration():
    """A controller failed from the first step with the POI 15 mm away (envelope 20 mm): the safe
    law's Cartesian spring asks for 100 rad/s squared x 15 mm = 2250 m/s^2, capped at
    ``safe_max_acceleration`` (100 m/s^2). The tip's acceleration, from the plant's states (finite
    differences of J(theta) dtheta over a step), measured 99.99996 m/s^2 at most (124 m/s^2 with the
    cap removed); the cap is reached, and the tip comes to rest on the POI (4e-17 m off after 0.6 s)."""
    params = replace(PARAMS, envelope=0.02)
    sup = SafetySupervisor(params, PHANTOM, RATE)
    plant = PhantomPlant(PHANTOM, PlantParams())
    poi = np.array([0.0, 0.015, 0.0])
    velocities = []
    for k in range(600):
        sup.add_poi(k * 1_000_000, poi)
        theta, dtheta = plant.state
        out = sup.filter(
            k * 1_000_000, theta, dtheta, gravity_hold_torque(theta, PHANTOM), controller_failed=True
        )
        assert out.state == SAFE_STATE and out.cause == 'controller_failure'
        plant.step(out.tau)
        velocities.append(jacobian(plant.state[0], PHANTOM) @ plant.state[1])
    acceleration = np.linalg.norm(np.diff(np.array(velocities), axis=0) / DT, axis=1)
    cap = params.safe_max_acceleration
    assert cap * 0.99 <= acceleration.max() <= cap * (1.0 + 1e-3), f'{acceleration.max():.6f} m/s^2'
    assert np.linalg.norm(forward_kinematics(plant.state[0], PHANTOM) - poi) <= 1e-9


def test_automatic_resumption_after_healthy_time_then_exact_commands():
    params = replace(PARAMS, resumption='automatic', healthy_time=0.2)
    sick = range(500, 600)  # the controller reports failure for 0.1 s

    def command(k, theta, dtheta):
        return _good(k, theta, dtheta), k in sick

    _distance, torques, states, sup, measured = closed_loop(command, 2.0, params=params)
    assert states[499] == TRACKING and states[500] == SAFE_STATE
    back = states.index(TRACKING, 500)
    assert back == 600 + 200  # healthy from step 600, 0.2 s later
    assert states[back:] == [TRACKING] * (len(states) - back)
    assert sup.counters['safety_events'] == 1 and sup.counters['safety_resumptions'] == 1
    assert np.abs(np.diff(torques[499:], axis=0)).max() <= STEP_BOUND + 1e-12
    assert measured.max() <= PARAMS.envelope


def test_latched_until_reset():
    sup = _supervisor(healthy_time=0.01)
    sup.add_poi(0, (0.0, 0.0, 0.0))
    z = np.zeros(3)
    assert sup.filter(0, z, z, HOLD, controller_failed=True).state == SAFE_STATE
    assert sup.reset(1)[0] is False and sup.counters['safety_refused_resets'] == 1
    states = [sup.filter(k * 1_000_000, z, z, HOLD).state for k in range(1, 20)]
    assert states[-1] == LATCHED and states.index(LATCHED) == 10  # healthy from step 1: 0.01 s at step 11
    assert sup.filter(20_000_000, z, z, HOLD).state == LATCHED  # stays latched
    accepted, _ = sup.reset(20_000_000)
    assert accepted and sup.state == TRACKING and sup.counters['safety_resets'] == 1
    out = sup.filter(21_000_000, z, z, HOLD)
    assert out.state == TRACKING and out.tau.tolist() == HOLD.tolist()


def test_deterministic():
    a = closed_loop(_bang(300), 0.6)
    b = closed_loop(_bang(300), 0.6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match='workspace_min'):
        SafetySupervisorParams(workspace_min=(0.0, 0.0, 0.0), workspace_max=(0.01, 0.0, 0.01))
    with pytest.raises(ValueError, match='resumption'):
        SafetySupervisorParams(resumption='never')
    with pytest.raises(ValueError, match='envelope'):
        SafetySupervisorParams(envelope=-1.0)
