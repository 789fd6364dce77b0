"""The MPC core without rclpy: horizon model, unconstrained and constrained solutions against
independent closed forms / scipy, bad inputs, and a closed-loop accuracy bar on a seeded heart."""

from dataclasses import asdict, replace
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from mpc_pkg.core import receding_horizon_mpc as mpc_module
from mpc_pkg.core.box_qp import INFEASIBLE, BoxQpResult
from mpc_pkg.core.mpc_params import PRESETS, MpcParams, preset_params
from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc, horizon_matrices
from robot_sim_pkg.core.kinematics import forward_kinematics, jacobian, jacobian_derivative
from robot_sim_pkg.core.phantom_model import (
    PhantomParams,
    coriolis_matrix,
    gravity_hold_torque,
    gravity_vector,
    inertia_matrix,
)
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.heart_predictor import PredictorParams
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples, StepInputs
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

ROBOT = PhantomParams()
RATE = 257.0
THETA = np.array([0.1, 0.2, 0.15])
DTHETA = np.array([0.05, -0.1, 0.2])


def estimate(stamp_s, w_c=12.591, status='ok'):
    return FrequencyEstimate(int(round(stamp_s * 1e9)), 2.146, w_c, 0.0, status, 'fitted', 'fitted')


def inputs(k, theta=THETA, dtheta=DTHETA, samples=None, estimates=()):
    heart = HeartSamples.empty() if samples is None else HeartSamples(*samples)
    return StepInputs(
        int(round(k * 1e9 / RATE)),
        np.asarray(theta, float),
        np.asarray(dtheta, float),
        heart,
        tuple(estimates),
    )


def one_sample(k, position):
    return np.array([int(round(k * 1e9 / RATE))]), np.asarray(position, float).reshape(1, 3)


def stacked_least_squares(params, error, a_prev):
    """The cost of the module docstring written as one stacked least-squares problem (per axis)."""
    m = horizon_matrices(params)
    n, nu = m.prediction.shape
    blocking = np.zeros((n, nu))
    blocking[np.arange(n), np.minimum(np.arange(n), nu - 1)] = 1.0
    diff = np.eye(nu) - np.eye(nu, k=-1)
    # The jerk weight s [s^6/m^2] weighs ((a_i - a_i-1) / dt)^2: rows sqrt(s) D / dt.
    q, r, s = params.tracking_weight, params.acceleration_weight, params.jerk_weight * params.control_rate**2
    a = np.vstack((math.sqrt(q) * m.prediction, math.sqrt(r) * blocking, math.sqrt(s) * diff))
    out = np.empty((nu, 3))
    for axis in range(3):
        rhs = np.concatenate((math.sqrt(q) * error[:, axis], np.zeros(n), np.zeros(nu)))
        rhs[2 * n] += math.sqrt(s) * a_prev[axis]
        out[:, axis] = np.linalg.lstsq(a, rhs, rcond=None)[0]
    return out


def test_prediction_matrix_is_the_double_integrator():
    params = MpcParams(control_rate=RATE, horizon_s=0.04, control_horizon_steps=4)
    m = horizon_matrices(params)
    dt = 1.0 / RATE
    rng = np.random.default_rng(1)
    moves = rng.normal(size=4)
    p, v, out = 0.0, 0.0, []
    for j in range(params.horizon_steps):
        a = moves[min(j, 3)]
        p, v = p + dt * v + 0.5 * dt * dt * a, v + dt * a
        out.append(p)
    np.testing.assert_allclose(m.prediction @ moves, out, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(m.steps, dt * np.arange(1, params.horizon_steps + 1), rtol=1e-15)


@pytest.mark.parametrize('weights', [(1.0, 1e-9, 0.0), (1.0, 0.0, 1.5e-15), (2.0, 3e-10, 7e-16)])
def test_gains_match_the_stacked_least_squares_closed_form(weights):
    q, r, s = weights
    params = MpcParams(
        control_rate=RATE,
        horizon_s=0.06,
        control_horizon_steps=8,
        tracking_weight=q,
        acceleration_weight=r,
        jerk_weight=s,
    )
    m = horizon_matrices(params)
    rng = np.random.default_rng(2)
    error = 1e-3 * rng.normal(size=(params.horizon_steps, 3))
    a_prev = rng.normal(size=3)
    moves = m.gain_reference @ error + np.outer(m.gain_previous, a_prev)
    np.testing.assert_allclose(moves, stacked_least_squares(params, error, a_prev), rtol=1e-7, atol=1e-9)


def model_terms(theta, dtheta):
    jac = jacobian(theta, ROBOT)
    b = inertia_matrix(theta, ROBOT) @ np.linalg.inv(jac)
    c = (
        coriolis_matrix(theta, dtheta, ROBOT) @ dtheta
        + gravity_vector(theta, ROBOT)
        - b @ jacobian_derivative(theta, dtheta, ROBOT) @ dtheta
    )
    return forward_kinematics(theta, ROBOT), jac @ dtheta, b, c


def test_unconstrained_step_is_computed_torque_of_the_closed_form_first_move():
    params = MpcParams(control_rate=RATE, horizon_s=0.05, acceleration_weight=1e-9)
    controller = RecedingHorizonMpc(ROBOT, params)
    target = forward_kinematics(THETA, ROBOT) + np.array([1e-3, -2e-3, 5e-4])
    out = controller.step(inputs(0, samples=one_sample(0, target)))  # no period yet: target held
    p0, v0, b, c = model_terms(THETA, DTHETA)
    steps = np.arange(1, params.horizon_steps + 1) / RATE
    error = target - (p0 + np.outer(steps, v0))
    a0 = stacked_least_squares(params, error, np.zeros(3))[0]
    np.testing.assert_allclose(out.tau, b @ a0 + c, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(out.reference, target)
    assert controller.counters['steps_hold_no_period'] == 1
    assert controller.counters['constrained_solves'] == 0


def test_the_next_step_weighs_the_jerk_from_the_previous_move_and_a_safe_command_forgets_it():
    """With a jerk weight (paper mode) the second step's first move is the stacked least squares
    with a_-1 = the first step's move; after a safe command a_-1 is zero again."""
    params = preset_params('paper', RATE)
    assert params.jerk_weight > 0.0
    controller = RecedingHorizonMpc(ROBOT, params)
    target = forward_kinematics(THETA, ROBOT) + np.array([1e-3, -2e-3, 5e-4])
    p0, v0, b, c = model_terms(THETA, DTHETA)
    steps = np.arange(1, params.horizon_steps + 1) / RATE
    error = target - (p0 + np.outer(steps, v0))
    first = controller.step(inputs(0, samples=one_sample(0, target)))
    a_first = stacked_least_squares(params, error, np.zeros(3))[0]
    np.testing.assert_allclose(first.tau, b @ a_first + c, rtol=1e-8, atol=1e-12)
    second = controller.step(inputs(1))  # the same state and target: only a_-1 differs
    a_second = stacked_least_squares(params, error, a_first)[0]
    np.testing.assert_allclose(second.tau, b @ a_second + c, rtol=1e-8, atol=1e-12)
    assert np.max(np.abs(second.tau - first.tau)) > 1e-3  # the jerk term is not negligible here
    controller.step(inputs(2, theta=np.array([math.nan, 0.0, 0.0])))  # non-finite: safe command
    again = controller.step(inputs(3))
    np.testing.assert_allclose(again.tau, first.tau, rtol=1e-8, atol=1e-12)  # a_-1 = 0 again


def test_torque_limits_are_enforced_and_match_lsq_linear():
    params = MpcParams(control_rate=RATE, horizon_s=0.04, acceleration_weight=1e-10, jerk_weight=1.5e-16)
    controller = RecedingHorizonMpc(ROBOT, params)
    # 10 mm along z: joint 3 saturates, joints 1-2 stay inside their limits, so the box QP's answer
    # is not the unconstrained one clipped (a corner of the box would be, whatever the solver).
    target = forward_kinematics(THETA, ROBOT) + np.array([0.0, 0.0, 0.01])
    out = controller.step(inputs(0, samples=one_sample(0, target)))
    limits = np.array(ROBOT.torque_peak)
    assert controller.counters['constrained_solves'] == 1
    assert np.all(np.abs(out.tau) <= limits + 1e-12)
    saturated = np.isclose(np.abs(out.tau), limits)
    assert saturated.tolist() == [False, False, True], out.tau
    # Independent formulation: torques x_i (rows), a_i = B^-1 (x_i - c), stacked weighted residuals.
    p0, v0, b, c = model_terms(THETA, DTHETA)
    m = horizon_matrices(params)
    n, nu = m.prediction.shape
    b_inv = np.linalg.inv(b)
    steps = np.arange(1, n + 1) / RATE
    error = (target - (p0 + np.outer(steps, v0))).reshape(-1)
    blocking = np.zeros((n, nu))
    blocking[np.arange(n), np.minimum(np.arange(n), nu - 1)] = 1.0
    diff = np.eye(nu) - np.eye(nu, k=-1)
    offset = np.tile(c, nu)
    rows, rhs = [], []
    for weight, mat, target_rows in (
        (params.tracking_weight, m.prediction, error),
        (params.acceleration_weight, blocking, np.zeros(3 * n)),
        (params.jerk_weight * RATE**2, diff, np.zeros(3 * nu)),
    ):
        big = math.sqrt(weight) * np.kron(mat, b_inv)
        rows.append(big)
        rhs.append(math.sqrt(weight) * target_rows + big @ offset)
    reference = lsq_linear(
        np.vstack(rows),
        np.concatenate(rhs),
        bounds=(-np.tile(limits, nu), np.tile(limits, nu)),
        method='bvls',
        tol=1e-15,
    ).x
    np.testing.assert_allclose(out.tau, reference[:3], atol=1e-9, rtol=0.0)  # measured 1e-14
    # ... and clipping the unconstrained first torque is not it (by 0.025 N m, measured)
    unconstrained = lsq_linear(np.vstack(rows), np.concatenate(rhs), method='bvls', tol=1e-15).x[:3]
    assert np.max(np.abs(np.clip(unconstrained, -limits, limits) - out.tau)) > 0.01


def test_previous_cycle_prediction_is_used_once_a_period_is_known():
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    stamps = np.round(np.arange(300) * 1e9 / RATE).astype(np.int64)
    positions = 1e-3 * np.column_stack([np.sin(12.591 * stamps * 1e-9)] * 3)
    out = controller.step(
        inputs(
            299,
            theta=np.zeros(3),
            dtheta=np.zeros(3),
            samples=(stamps, positions),
            estimates=(estimate(1.0),),
        )
    )
    assert controller.counters['steps_previous_cycle'] == 1
    assert controller.counters['estimates_applied'] == 1
    assert np.all(np.isfinite(out.tau))
    # the published reference is the prediction at t_k (not the horizon's end), which is the
    # periodic POI there: sin(w_c t) one period back, within the Hermite interpolation's error
    t_k = 299 / RATE
    horizon = t_k + np.concatenate(([0.0], controller.matrices.steps))  # the step's own queries
    predicted, status = controller.predictor.predict(horizon)
    assert status == 'previous_cycle'
    # (asked again, the predictor's window memo gives it 3e-12 m apart)
    np.testing.assert_allclose(out.reference, predicted[0], atol=1e-10, rtol=0.0)
    np.testing.assert_allclose(out.reference, 1e-3 * np.sin(12.591 * t_k) * np.ones(3), atol=1e-6)
    assert np.linalg.norm(predicted[-1] - predicted[0]) > 1e-4  # the horizon's end is elsewhere


def test_buffer_shorter_than_one_period_holds_the_latest_sample():
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    y = np.array([1e-3, 2e-3, -1e-3])
    out = controller.step(inputs(20, samples=one_sample(20, y), estimates=(estimate(0.05),)))
    assert controller.counters['steps_hold_short_buffer'] == 1
    np.testing.assert_array_equal(out.reference, y)
    assert np.all(np.isfinite(out.tau))
    assert any('hold_short_buffer' in m for m in controller.pop_messages())


def test_no_heart_sample_holds_the_tip_without_a_reference():
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    out = controller.step(inputs(0, dtheta=np.zeros(3)))
    assert np.all(np.isnan(out.reference))
    np.testing.assert_allclose(out.tau, gravity_vector(THETA, ROBOT), atol=1e-9)  # at rest, on target
    assert controller.counters['steps_no_samples'] == 1


def test_non_finite_inputs_get_the_safe_command_and_are_counted():
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    controller.step(inputs(0, samples=one_sample(0, [0.0, 0.0, 0.0])))
    out = controller.step(inputs(1, theta=[np.nan, 0.0, 0.0]))
    np.testing.assert_array_equal(out.tau, gravity_hold_torque(THETA, ROBOT))  # at the last finite pose
    assert np.all(np.isnan(out.reference))
    out = controller.step(
        inputs(
            2,
            samples=one_sample(2, [np.nan, 0.0, 0.0]),
            estimates=(estimate(0.0, w_c=math.nan, status='unavailable'),),
        )
    )
    assert np.all(np.isfinite(out.tau))
    counters = controller.counters
    assert counters['non_finite_state_steps'] == 1
    assert counters['safe_commands'] == 1
    assert counters['heart_samples_non_finite'] == 1
    assert counters['estimates_rejected'] == 1
    messages = ' '.join(controller.pop_messages())
    assert 'non-finite joint state' in messages and 'rejected' in messages
    fresh = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    out = fresh.step(inputs(0, theta=[0.0, np.inf, 0.0]))
    np.testing.assert_array_equal(out.tau, np.zeros(3))  # no finite pose ever seen


def test_singular_model_gets_the_safe_command():
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    theta = np.array([0.0, 0.0, math.pi / 2])  # cos(t2 - t3) = 0: elbow singularity
    out = controller.step(inputs(0, theta=theta, samples=one_sample(0, [0.0, 0.0, 0.0])))
    np.testing.assert_array_equal(out.tau, gravity_hold_torque(theta, ROBOT))
    assert controller.counters['singular_model_steps'] == 1


def test_infeasible_constraint_set_gets_the_safe_command(monkeypatch):
    # With box torque limits the set is empty only for crossed or non-finite bounds, which the
    # solver reports (test_box_qp.py); here the controller's answer to that report is checked.
    def infeasible(*args, **kwargs):
        return BoxQpResult(None, INFEASIBLE, 0, 'empty box: lower[0] = 1 > upper[0] = 0')

    monkeypatch.setattr(mpc_module, 'solve_box_qp', infeasible)
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    far = forward_kinematics(THETA, ROBOT) + np.array([0.05, 0.05, 0.05])
    out = controller.step(inputs(0, samples=one_sample(0, far)))
    np.testing.assert_array_equal(out.tau, gravity_hold_torque(THETA, ROBOT))
    assert controller.counters['infeasible_steps'] == 1
    assert any('infeasible' in m for m in controller.pop_messages())


def test_random_garbage_never_raises_or_returns_non_finite_torque():
    rng = np.random.default_rng(7)
    controller = RecedingHorizonMpc(ROBOT, preset_params('tuned', RATE))
    limits = np.array(ROBOT.torque_peak)
    for k in range(200):
        theta = rng.normal(scale=1.0, size=3)
        dtheta = rng.normal(scale=20.0, size=3)
        if rng.uniform() < 0.1:
            theta[rng.integers(3)] = rng.choice([np.nan, np.inf])
        position = rng.normal(scale=0.05, size=3)
        if rng.uniform() < 0.1:
            position[0] = np.nan
        estimates = (
            (estimate(k / RATE, w_c=float(rng.choice([12.0, np.nan, -1.0, 1e4]))),) if k % 17 == 0 else ()
        )
        out = controller.step(
            inputs(k, theta=theta, dtheta=dtheta, samples=one_sample(k, position), estimates=estimates)
        )
        assert np.all(np.isfinite(out.tau)) and np.all(np.abs(out.tau) <= limits + 1e-12)


@pytest.mark.parametrize(
    'field, kwargs',
    [
        ('horizon_s', {'horizon_s': 0.001}),
        ('tracking_weight', {'tracking_weight': 0.0}),
        ('acceleration_weight', {'acceleration_weight': -1.0}),
        ('control_horizon_steps', {'control_horizon_steps': 99}),
        ('torque_limits', {'torque_limits': (1.0, -1.0, 1.0)}),
        ('buffer_s', {'horizon_s': 3.0}),
    ],
)
def test_invalid_parameters_name_the_field(field, kwargs):
    with pytest.raises(ValueError, match=field):
        MpcParams(control_rate=RATE, **kwargs)


def test_limits_above_the_robot_peak_are_refused():
    with pytest.raises(ValueError, match='torque_limits'):
        RecedingHorizonMpc(ROBOT, MpcParams(control_rate=RATE, torque_limits=(2.0, 1.0, 1.0)))


# -- closed loop on a seeded synthetic heart ---------------------------------------------------
def synthetic_heart(duration_s, seed, fs=257.0):
    """Respiration (2.146 rad/s, 2 harmonics) + cardiac (5 harmonics, drifting rate) + 50 um noise."""
    rng = np.random.default_rng(seed)
    stamps = np.round(np.arange(int(duration_s * fs) + 1) * 1e9 / fs).astype(np.int64)
    t = stamps * 1e-9
    w_c = 12.591 + 0.04 * np.sin(2 * math.pi * t / 40.0)
    phase_c = 12.591 * t - 0.04 * 40.0 / (2 * math.pi) * (
        np.cos(2 * math.pi * t / 40.0) - 1.0
    )  # integral of w_c
    truth = np.zeros((t.size, 3))
    for i, amp in enumerate(([1.5e-3, 4e-3, 2.5e-3], [4.5e-4, 1.2e-3, 8e-4]), start=1):
        truth += np.asarray(amp) * np.sin(i * 2.146 * t[:, None] + rng.uniform(0, 2 * math.pi, 3))
    for j, amp in enumerate(
        (
            [1.2e-3, 2e-3, 1.5e-3],
            [6e-4, 1e-3, 7.5e-4],
            [3e-4, 5e-4, 3.8e-4],
            [1.7e-4, 2.8e-4, 2.1e-4],
            [9e-5, 1.5e-4, 1.1e-4],
        ),
        start=1,
    ):
        truth += np.asarray(amp) * np.sin(j * phase_c[:, None] + rng.uniform(0, 2 * math.pi, 3))
    return stamps, truth + 5e-5 * rng.normal(size=truth.shape), truth, w_c


class DriftingCardiacRate:
    """Estimator stand-in: the true w_c at each boundary (the synthetic heart's rate drifts)."""

    def __init__(self, stamps, w_c):
        self.t, self.w_c = stamps * 1e-9, w_c

    def add_samples(self, stamps_ns, positions):
        pass

    def estimate(self, boundary_ns):
        return estimate(boundary_ns * 1e-9, w_c=float(np.interp(boundary_ns * 1e-9, self.t, self.w_c)))


def closed_loop(params, duration_s=6.0, seed=5):
    """The project's lockstep loop: samples with stamp <= t_k, estimate of boundary n applied at n + 0.01 s."""
    stamps, measured, truth, w_c = synthetic_heart(duration_s, seed)
    controller = RecedingHorizonMpc(ROBOT, params)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE, substeps=4))
    config = LoopConfig(control_rate=RATE, duration_s=duration_s)
    result = run_lockstep(
        stamps, measured, controller, plant, DriftingCardiacRate(stamps, w_c), config, ROBOT
    )
    assert result.counters['safe_commands'] == 0  # every torque the core returned was finite
    after = result.stamps_ns >= 2e9
    t = result.stamps_ns[after] * 1e-9
    y = np.column_stack([np.interp(t, stamps * 1e-9, truth[:, i]) for i in range(3)])
    theta = result.theta[after]
    errors = np.array(
        [np.linalg.norm(forward_kinematics(q, ROBOT) - yk) for q, yk in zip(theta, y, strict=True)]
    )
    dynamic = np.array(
        [tau - gravity_vector(q, ROBOT) for q, tau in zip(theta, result.tau[after], strict=True)]
    )
    return float(np.sqrt(np.mean(errors**2))), float(errors.max()), dynamic, controller


def test_closed_loop_tracks_a_synthetic_heart_below_the_bar():
    rms, peak, dynamic, controller = closed_loop(preset_params('tuned', RATE))
    assert rms < 0.15e-3, f'RMS error {rms * 1e3:.3f} mm'  # measured 0.111 mm
    assert peak < 0.4e-3, f'peak error {peak * 1e3:.3f} mm'  # measured 0.246 mm
    assert np.max(np.abs(dynamic)) < 0.2  # measured 0.129 N m: well inside the continuous ratings
    assert controller.counters['steps_previous_cycle'] > 0.7 * controller.counters['steps']


def test_without_offset_correction_the_previous_cycle_predictor_fails():
    tuned = preset_params('tuned', RATE)
    uncorrected = replace(tuned, **asdict(PredictorParams(offset_correction=False)))
    rms, _, _, _ = closed_loop(uncorrected)
    assert rms > 1.5e-3, f'RMS error {rms * 1e3:.3f} mm'


def test_closed_loop_is_deterministic():
    a = closed_loop(preset_params('paper', RATE), duration_s=3.0)
    b = closed_loop(preset_params('paper', RATE), duration_s=3.0)
    assert a[0] == b[0] and np.array_equal(a[2], b[2])


def test_config_file_repeats_the_presets():
    import yaml

    path = Path(__file__).resolve().parents[3] / 'config' / 'mpc_controller.yaml'
    config = yaml.safe_load(path.read_text())['mpc_controller']['ros__parameters']
    for mode, preset in PRESETS.items():
        block = config[mode]
        for key in (
            'horizon_s',
            'control_horizon_steps',
            'tracking_weight',
            'acceleration_weight',
            'jerk_weight',
        ):
            assert block[key] == preset[key], f'{path}: {mode}.{key}'
        for key in ('offset_correction', 'offset_samples', 'history_smoothing_s'):
            assert block[key] == preset[key], f'{path}: {mode}.{key}'
    assert tuple(config['torque_limits']) == ROBOT.torque_peak
