"""Computed-torque PD core: closed loop on the harness's scripted heart, the tracker, bad inputs."""

from dataclasses import replace
import math

import numpy as np
import pytest

from robot_sim_pkg.core.kinematics import forward_kinematics
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque
from tracking_common_pkg.core.types import HeartSamples, StepInputs
from tracking_controller_pkg.controller_harness import harness_plant, scripted_heart
from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams
from tracking_controller_pkg.core.lockstep_loop import ConstantFrequencies, LoopConfig, run_lockstep

ROBOT = PhantomParams()
RATE = 1000.0


def closed_loop(duration_s=4.0, params=None):
    stamps, positions = scripted_heart(duration_s)
    core = ComputedTorquePd(params or ComputedTorquePdParams(control_rate=RATE), ROBOT)
    config = LoopConfig(control_rate=RATE, duration_s=duration_s)
    result = run_lockstep(
        stamps, positions, core, harness_plant(RATE), ConstantFrequencies(2.146, 12.591), config, ROBOT
    )
    return stamps, positions, core, result


def test_closed_loop_tracks_the_scripted_heart_to_a_fraction_of_its_motion():
    """2.85 mm RMS of motion; after 1 s the PD follows it within 0.25 mm RMS (measured 0.209 mm,
    peak 0.283 mm): the lag of a controller without a heart model."""
    stamps, positions, core, result = closed_loop()
    t = result.stamps_ns * 1e-9
    truth = np.column_stack([np.interp(t, stamps * 1e-9, positions[:, i]) for i in range(3)])
    tip = np.array([forward_kinematics(q, ROBOT) for q in result.theta])
    error = np.linalg.norm(tip - truth, axis=1)[t >= 1.0]
    motion = np.linalg.norm(truth, axis=1)[t >= 1.0]
    rms = float(np.sqrt(np.mean(error**2)))
    assert rms < 0.25e-3, f'{rms * 1e3:.3f} mm'
    assert float(error.max()) < 0.35e-3
    assert rms < 0.1 * float(np.sqrt(np.mean(motion**2)))
    assert np.all(np.abs(result.tau) <= np.array(ROBOT.torque_peak))
    assert result.counters['safe_commands'] == 0 and core.counters['saturated_steps'] == 0
    assert core.counters['heart_samples_used'] == np.count_nonzero(stamps <= result.stamps_ns[-1])


def test_runs_are_deterministic():
    a = closed_loop(1.0)[3]
    b = closed_loop(1.0)[3]
    assert np.array_equal(a.tau, b.tau) and np.array_equal(a.reference, b.reference)


def test_tracker_follows_a_ramp_without_lag():
    """The alpha-beta tracker is a constant-velocity observer: a POI moving at constant velocity is
    estimated exactly once the start-up transient has decayed (both poles at exp(-omega_f T))."""
    core = ComputedTorquePd(ComputedTorquePdParams(), ROBOT)
    velocity = np.array([5e-3, -3e-3, 2e-3])  # m/s
    stamps = np.round(np.arange(300) * 1e9 / 257.0).astype(np.int64)
    for s in stamps:
        core._track(int(s), velocity * s * 1e-9)
    np.testing.assert_allclose(core._v, velocity, atol=1e-9)
    np.testing.assert_allclose(core._y, velocity * stamps[-1] * 1e-9, atol=1e-12)


def test_before_any_sample_the_robot_is_held_by_gravity_compensation():
    core = ComputedTorquePd(ComputedTorquePdParams(), ROBOT)
    theta = np.array([0.1, 0.2, -0.1])
    out = core.step(StepInputs(0, theta, np.zeros(3), HeartSamples.empty()))
    np.testing.assert_array_equal(out.tau, gravity_hold_torque(theta, ROBOT))
    assert np.all(np.isnan(out.reference)) and core.counters['waiting_for_heart_steps'] == 1


def test_unreachable_sample_is_ignored_and_reported_non_finite_state_gets_the_safe_command():
    core = ComputedTorquePd(ComputedTorquePdParams(), ROBOT)
    good = HeartSamples(np.array([0]), np.array([[1e-3, 0.0, 0.0]]))
    core.step(StepInputs(0, np.zeros(3), np.zeros(3), good))
    far = HeartSamples(np.array([1_000_000]), np.array([[1.0, 0.0, 0.0]]))  # 1 m away
    out = core.step(StepInputs(1_000_000, np.zeros(3), np.zeros(3), far))
    assert core.counters['unreachable_heart_samples'] == 1
    assert any('ignored' in m for m in core.pop_messages())
    np.testing.assert_allclose(out.reference, [1e-3, 0.0, 0.0])  # the tracker did not move
    out = core.step(StepInputs(2_000_000, np.array([math.nan, 0.0, 0.0]), np.zeros(3), HeartSamples.empty()))
    np.testing.assert_array_equal(out.tau, gravity_hold_torque(np.zeros(3), ROBOT))  # last finite pose
    assert core.counters['non_finite_joint_states'] == 1 and core.counters['safe_commands'] == 1


def test_an_unreachable_extrapolated_reference_holds_the_last_joint_reference():
    """The tracked POI 6 mm inside the workspace's z edge (0.131 m) moving out at 1 m/s: its
    extrapolation (20 ms, max_extrapolation) is 14 mm outside. The last joint reference is held
    at rest -- the PD on it, eq. 6 -- counted and reported; with none yet, gravity hold."""
    from robot_sim_pkg.core.kinematics import inverse_kinematics
    from robot_sim_pkg.core.phantom_model import joint_torques

    params = ComputedTorquePdParams(control_rate=RATE)
    inside = np.array([0.0, 0.0, 0.125])
    core = ComputedTorquePd(params, ROBOT)
    core._y, core._v, core._t_ns = inside.copy(), np.zeros(3), 0
    held = inverse_kinematics(inside, ROBOT)
    core.step(StepInputs(0, np.zeros(3), np.zeros(3), HeartSamples.empty()))
    assert core.counters['ik_failures'] == 0
    core._v = np.array([0.0, 0.0, 1.0])
    q, dq = np.array([0.05, -0.1, 0.2]), np.array([0.3, -0.2, 0.1])
    out = core.step(StepInputs(20_000_000, q, dq, HeartSamples.empty()))
    assert core.counters['ik_failures'] == 1
    assert any('holding the last joint reference' in m for m in core.pop_messages())
    np.testing.assert_allclose(out.reference, [0.0, 0.0, 0.145], rtol=0, atol=1e-15)
    kp, kd = params.gains
    expected = joint_torques(q, dq, kp * (np.asarray(held) - q) - kd * dq, ROBOT)
    expected = np.clip(expected, -np.array(ROBOT.torque_peak), np.array(ROBOT.torque_peak))
    np.testing.assert_allclose(out.tau, expected, rtol=1e-12, atol=1e-15)
    assert not np.allclose(out.tau, gravity_hold_torque(q, ROBOT), atol=1e-3)  # a PD, not a hold

    fresh = ComputedTorquePd(params, ROBOT)
    fresh._y, fresh._v, fresh._t_ns = inside.copy(), np.array([0.0, 0.0, 1.0]), 0
    out = fresh.step(StepInputs(20_000_000, q, dq, HeartSamples.empty()))
    assert fresh.counters['ik_failures'] == 1
    np.testing.assert_array_equal(out.tau, gravity_hold_torque(q, ROBOT))


def test_one_far_sample_is_an_outlier_and_a_second_in_a_row_a_move():
    """max_sample_jump 10 mm: a sample 15 mm from the tracked POI is skipped (counted, reported);
    the next one near the POI is used; a move that lasts is followed from its second sample; 0 = off."""

    def fed(positions, **params):
        core = ComputedTorquePd(ComputedTorquePdParams(**params), ROBOT)
        for k, y in enumerate(positions):
            core._track(k * 40_000_000, np.asarray(y, dtype=float))
        return core

    still = [[1e-3, 0.0, 0.0]] * 5
    glitch = fed([*still, [16e-3, 0.0, 0.0], *still])
    assert glitch.counters['outlier_heart_samples'] == 1 and glitch.counters['heart_samples_used'] == 10
    assert any('skipped as an outlier' in m for m in glitch.pop_messages())
    np.testing.assert_allclose(glitch._y, [1e-3, 0.0, 0.0], atol=1e-12)
    moved = fed([*still, *[[16e-3, 0.0, 0.0]] * 40])
    assert moved.counters['outlier_heart_samples'] == 1 and moved.counters['heart_samples_used'] == 44
    np.testing.assert_allclose(moved._y, [16e-3, 0.0, 0.0], atol=1e-6)
    off = fed([*still, [16e-3, 0.0, 0.0]], max_sample_jump=0.0)
    assert off.counters['outlier_heart_samples'] == 0 and off.counters['heart_samples_used'] == 6


@pytest.mark.parametrize(
    'field,value',
    [
        ('feedback_natural_frequency', 0.0),
        ('tracker_bandwidth', math.nan),
        ('max_extrapolation', -1.0),
        ('max_sample_jump', -0.001),
    ],
)
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=f'ComputedTorquePdParams.{field}'):
        replace(ComputedTorquePdParams(), **{field: value})


def test_the_reference_extrapolates_the_tracked_poi_for_at_most_max_extrapolation():
    """y_ref = y_hat + v_hat min(h, max_extrapolation) (20 ms): a POI moving at constant velocity,
    then no sample: the reference moves on with it for 20 ms and then stands still."""
    core = ComputedTorquePd(ComputedTorquePdParams(), ROBOT)
    velocity = np.array([5e-3, -3e-3, 2e-3])  # m/s
    stamps = np.round(np.arange(300) * 1e9 / 257.0).astype(np.int64)
    core.step(
        StepInputs(0, np.zeros(3), np.zeros(3), HeartSamples(stamps, velocity * stamps[:, None] * 1e-9))
    )
    last = int(stamps[-1])
    y_last = velocity * last * 1e-9
    refs = {h: core.step(StepInputs(last + h, np.zeros(3), np.zeros(3), HeartSamples.empty())).reference for h in
            (10_000_000, 20_000_000, 30_000_000, 100_000_000)}  # fmt: skip
    np.testing.assert_allclose(refs[10_000_000], y_last + velocity * 0.01, atol=1e-12)
    np.testing.assert_allclose(refs[20_000_000], y_last + velocity * 0.02, atol=1e-12)
    np.testing.assert_array_equal(refs[30_000_000], refs[20_000_000])  # capped: it stands still
    np.testing.assert_array_equal(refs[100_000_000], refs[20_000_000])


def test_a_far_poi_saturates_the_torque_at_the_peak_limits_and_it_is_counted():
    """A POI 25 mm from the tip at rest: the PD asks for more than the peak torque; the command is
    clipped at the peak limits, and the counter counts exactly the steps the command shows clipped."""
    core = ComputedTorquePd(ComputedTorquePdParams(control_rate=RATE), ROBOT)
    peak = np.array(ROBOT.torque_peak)
    far = HeartSamples(np.array([0]), np.array([[0.025, 0.0, 0.0]]))
    taus = [core.step(StepInputs(k * 1_000_000, np.zeros(3), np.zeros(3), far if k == 0 else HeartSamples.empty())).tau
            for k in range(5)]  # fmt: skip
    taus = np.array(taus)
    assert np.all(np.abs(taus) <= peak)
    clipped = int(np.count_nonzero(np.any(np.isclose(np.abs(taus), peak, rtol=0.0, atol=1e-15), axis=1)))
    assert clipped == 5 and core.counters['saturated_steps'] == clipped
