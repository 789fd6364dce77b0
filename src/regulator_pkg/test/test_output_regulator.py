"""Output regulator core (eqs. 42-47) in closed loop with the PHANToM plant, and its bad inputs."""

import copy
from dataclasses import replace
import math
from pathlib import Path

import numpy as np
import pytest

from heart_motion_pkg.heart_bag import read_heart_bag
from regulator_pkg.core.exosystem import (
    harmonic_frequencies,
    observer_gain,
    sampled_observer_radius,
)
from regulator_pkg.core.observer_design import kalman_gain
from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_modes import preset_params
from regulator_pkg.core.regulator_params import PAPER_EXOSYSTEM, PAPER_ORDERS, RegulatorParams
from robot_sim_pkg.core.kinematics import forward_kinematics
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_vector
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples, StepInputs
from tracking_controller_pkg.core.lockstep_loop import ConstantFrequencies, LoopConfig, run_lockstep

ROBOT = PhantomParams()
W_R, W_C = 2.146, 12.591
RATE = 1000.0


def estimate(b_ns, w_r=W_R, w_c=W_C, status='ok'):
    fit = 'fitted' if status == 'ok' else 'unavailable'
    return FrequencyEstimate(b_ns, w_r, w_c, 0.0, status, fit, fit)


def modelled_heart(exo, duration_s, scale=1.0, offset=(0.4e-3, -0.8e-3, 0.3e-3), seed=11):
    """Only the harmonics the exosystem models, constant frequencies, no noise, 257 Hz [m]."""
    rng = np.random.default_rng(seed)
    omegas = harmonic_frequencies(W_R, W_C, exo)
    amplitudes = rng.uniform(0.2e-3, 1.5e-3, size=(omegas.size, 3)) * scale
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(omegas.size, 3))
    stamps = np.round(np.arange(int(duration_s * 257.0) + 1) * 1e9 / 257.0).astype(np.int64)
    t = stamps * 1e-9
    y = np.asarray(offset) + np.einsum(
        'nk,tnk->tk', amplitudes, np.sin(omegas[None, :, None] * t[:, None, None] + phases[None])
    )
    return stamps, y


def closed_loop(params, stamps, y, duration_s):
    """The project's lockstep loop, the true constant frequencies estimated at every boundary."""
    controller = OutputRegulator(params, ROBOT)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE, substeps=2))
    config = LoopConfig(control_rate=RATE, duration_s=duration_s)
    result = run_lockstep(stamps, y, controller, plant, ConstantFrequencies(W_R, W_C), config, ROBOT)
    return controller, result


def rms_error_mm(result, stamps_ns, truth, transient_s=2.0):
    """3-D RMS of p(theta) - y_true at the heart sample times after ``transient_s`` [mm] (p(theta_k)
    linearly interpolated between the control steps)."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    keep = (stamps_ns >= int(round(transient_s * 1e9))) & (stamps_ns <= result.stamps_ns[-1])
    tip = np.array([forward_kinematics(q, ROBOT) for q in result.theta])
    t = result.stamps_ns.astype(float)
    at = np.column_stack([np.interp(stamps_ns[keep].astype(float), t, tip[:, i]) for i in range(3)])
    err = at - truth[keep]
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1)))) * 1e3


def test_regulation_property_exact_model_structure():
    """Section III's claim: with a heart made of the modelled harmonics only, exact frequencies and no
    noise, p(theta) - y_ref -> 0. Over 6-8 s the error is at the numerical floor: 0.00044 mm
    measured, bar 0.0007 mm (x1.6)."""
    params = RegulatorParams(**PAPER_ORDERS, drift_decay_rate=0.0)  # the harmonic model alone
    stamps, y = modelled_heart(PAPER_EXOSYSTEM, 8.0)
    controller, result = closed_loop(params, stamps, y, 8.0)
    late = rms_error_mm(result, stamps, y, transient_s=6.0)
    assert late < 0.0007, late
    assert rms_error_mm(result, stamps, y, transient_s=0.5) > 10 * late  # it did converge from far away
    assert controller.counters['safe_commands'] == 0
    assert controller.counters['saturated_steps'] == 0


def test_linearised_internal_model_agrees_for_small_motion_and_is_worse_for_large():
    """The linearised joint-space model misses the kinematics' curvature: its residual error shrinks
    about quadratically with the motion (x0.5 motion -> error / 3 or less) while the exact model
    stays at the floor."""
    exo = PAPER_EXOSYSTEM
    errors = {}
    for scale in (1.0, 0.5):
        stamps, y = modelled_heart(exo, 6.0, scale=scale)
        for model in ('exact', 'linearised'):
            # the model alone: the adaptive bandwidth follows much of the curvature the linearised
            # model misses (0.0155 -> 0.0039 mm), which is not what this test measures
            params = RegulatorParams(**PAPER_ORDERS, internal_model=model, adaptive_bandwidth_max=1.0)
            _, result = closed_loop(params, stamps, y, 6.0)
            errors[model, scale] = rms_error_mm(result, stamps, y, transient_s=4.5)
    assert errors['exact', 1.0] < 0.007  # measured 0.0045 mm (linearised 0.0155 mm)
    assert errors['linearised', 1.0] > 2 * errors['exact', 1.0]
    assert errors['linearised', 0.5] < errors['linearised', 1.0] / 3.0


def test_soft_start_from_a_displaced_heart_gives_no_torque_spike():
    """Robot at theta = 0, heart resting 6 mm away: the first seconds stay within the continuous limits."""
    exo = PAPER_EXOSYSTEM
    stamps, y = modelled_heart(exo, 3.0, offset=(3e-3, -4e-3, 3e-3))
    controller, result = closed_loop(RegulatorParams(**PAPER_ORDERS), stamps, y, 3.0)
    hold = np.array([gravity_vector(q, ROBOT) for q in result.theta])
    assert np.all(np.abs(result.tau - hold) < np.array(ROBOT.torque_continuous) * 0.5)
    assert controller.counters['saturated_steps'] == 0
    step = np.max(np.abs(np.diff(result.tau, axis=0)))
    assert step < 0.01  # N m per control step: smooth


def test_runs_are_deterministic():
    stamps, y = modelled_heart(PAPER_EXOSYSTEM, 1.5)
    _, a = closed_loop(RegulatorParams(**PAPER_ORDERS), stamps, y, 1.5)
    _, b = closed_loop(RegulatorParams(**PAPER_ORDERS), stamps, y, 1.5)
    assert np.array_equal(a.tau, b.tau) and np.array_equal(a.reference, b.reference)


def test_sampled_observer_is_stable_at_the_sensor_rate():
    """The default observer (the Kalman design since issue 9) and the paper mode's modal one, their
    error held between 257 Hz samples, contract every interval."""
    params = RegulatorParams()
    omegas = harmonic_frequencies(W_R, W_C, params.exosystem)
    for decay in (params.observer_decay_rate, 5 * params.observer_decay_rate):
        gains = kalman_gain(omegas, 1.0 / 257.0, decay)
        assert sampled_observer_radius(omegas, *gains, 1.0 / 257.0) < 1.0
    paper = preset_params('paper')
    omegas = harmonic_frequencies(W_R, W_C, paper.exosystem)
    gains = observer_gain(omegas, paper.observer_decay_rate)
    assert sampled_observer_radius(omegas, *gains, 1.0 / 257.0) < 1.0


# -- stepping by hand: bad inputs ------------------------------------------------------------------
class Driver:
    """Feeds a regulator the lockstep inputs of a modelled heart and a PHANToM plant, step by step."""

    def __init__(self, params=None, duration_s=3.0):
        self.params = params or RegulatorParams(**PAPER_ORDERS)
        self.controller = OutputRegulator(self.params, ROBOT)
        self.plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE, substeps=2))
        self.stamps, self.y = modelled_heart(self.params.exosystem, duration_s)
        self.k = 0
        self.next_sample = 0

    def step(self, *, heart=None, estimates=(), theta=None, dtheta=None):
        t_ns = int(round(self.k * 1e9 / RATE))
        q, dq = self.plant.state
        if heart is None:
            end = int(np.searchsorted(self.stamps, t_ns, side='right'))
            heart = HeartSamples(self.stamps[self.next_sample : end], self.y[self.next_sample : end])
            self.next_sample = end
        if theta is None:
            self.last_theta = q
        inputs = StepInputs(
            t_ns, q if theta is None else theta, dq if dtheta is None else dtheta, heart, tuple(estimates)
        )
        out = self.controller.step(inputs)
        assert out.tau.shape == (3,) and np.all(np.isfinite(out.tau))
        assert np.all(np.abs(out.tau) <= np.array(ROBOT.torque_peak))
        self.plant.step(out.tau)
        self.k += 1
        return out

    def run(self, steps):
        for _ in range(steps):
            out = self.step()
        return out

    def engage(self, estimate_):
        """Step with ``estimate_`` (not engaged yet: the Kalman start is replayed from the next
        step on, a few samples per step) until the regulator has engaged; the steps after it."""
        self.step(estimates=[estimate_])
        for steps in range(1, 40):
            if self.controller.engaged:
                return steps - 1
            self.step()
        raise AssertionError('not engaged within 40 steps of the estimate')


def test_before_any_heart_sample_the_robot_is_held():
    d = Driver()
    d.stamps = d.stamps + 50_000_000  # first sample at 50 ms
    for _ in range(10):
        theta = d.plant.state[0]
        out = d.step()
        np.testing.assert_array_equal(out.tau, gravity_vector(theta, ROBOT))  # the hold, at theta_k
    assert d.controller.counters['waiting_for_heart_steps'] == 10


def test_before_the_first_estimate_the_initial_frequencies_are_used():
    d = Driver()
    d.run(500)
    assert (d.controller.w_r, d.controller.w_c) == (W_R, W_C)
    n_h = d.params.exosystem.n_harmonics  # then the drift oscillator
    np.testing.assert_array_equal(
        d.controller.omegas[:n_h], harmonic_frequencies(W_R, W_C, d.params.exosystem)
    )
    assert d.controller.omegas.size == n_h + 1 and d.controller.omegas[-1] == d.params.drift_frequency
    assert d.engage(estimate(1_000_000_000, 2.2, 12.7)) <= 16  # 32-64 samples replayed, 4 per step
    assert (d.controller.w_r, d.controller.w_c) == (2.2, 12.7)
    assert d.controller.counters['estimates_applied'] == 1


def test_non_finite_joint_state_gets_the_safe_command():
    d = Driver()
    d.run(300)
    out = d.step(theta=np.array([np.nan, 0.0, 0.0]))
    np.testing.assert_allclose(out.tau, gravity_vector(d.last_theta, ROBOT), atol=1e-15)  # last finite one
    assert d.controller.counters['non_finite_joint_states'] == 1
    assert d.controller.counters['safe_commands'] == 1
    assert any('non-finite joint state' in m for m in d.controller.pop_messages())
    d.run(10)  # and carries on
    assert d.controller.counters['safe_commands'] == 1


def _twin_without(d, bad, steps=50):
    """Step ``d``'s controller with the ``bad`` samples and a copy of it without them, on the same
    joint states, now and for ``steps`` more steps: the (tau, reference) pairs of both."""
    twin = copy.deepcopy(d.controller)
    got, want = [], []
    for k in range(steps + 1):
        t_ns = int(round(d.k * 1e9 / RATE))
        q, dq = d.plant.state
        want.append(twin.step(StepInputs(t_ns, q, dq, HeartSamples.empty())))
        got.append(d.step(heart=bad if k == 0 else HeartSamples.empty()))
    return got, want


def test_non_finite_heart_sample_is_counted_and_not_used():
    d = Driver()
    d.run(300)
    used = d.controller.counters['heart_samples_used']
    t_ns = int(round(d.k * 1e9 / RATE))
    got, want = _twin_without(d, HeartSamples(np.array([t_ns]), np.array([[np.nan, 0.0, 0.0]])))
    assert d.controller.counters['non_finite_heart_samples'] == 1
    assert d.controller.counters['heart_samples_used'] == used
    for a, b in zip(got, want, strict=True):  # not used: the same commands as without it
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.reference, b.reference)


def test_poi_outside_the_workspace_is_counted_and_ignored():
    d = Driver()
    d.run(300)
    t_ns = int(round(d.k * 1e9 / RATE))
    far = HeartSamples(np.array([t_ns]), np.array([[1.0, 0.0, 0.0]]))  # 1 m away: unreachable
    got, want = _twin_without(d, far)
    assert d.controller.counters['ik_failures'] == 1
    assert any('outside the workspace' in m for m in d.controller.pop_messages())
    for a, b in zip(got, want, strict=True):  # ignored: the same commands as without it
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.reference, b.reference)


@pytest.mark.parametrize(
    ('bad', 'counted', 'other'),
    [
        (
            estimate(1_000_000_000, math.nan, math.nan, status='unavailable'),
            'unusable_estimates',
            'implausible_estimates',
        ),
        (estimate(1_000_000_000, 13.0, 2.0), 'implausible_estimates', 'unusable_estimates'),
    ],
    ids=['unusable', 'implausible'],
)
def test_unusable_or_implausible_estimates_keep_the_frequencies(bad, counted, other):
    d = Driver()
    d.run(100)
    d.step(estimates=[bad])
    counters = d.controller.counters
    assert counters[counted] == 1 and counters[other] == 0
    assert (d.controller.w_r, d.controller.w_c) == (W_R, W_C)


def test_coinciding_oscillators_are_merged_and_the_reference_stays_continuous():
    """w_c = 4 w_r makes w_c - w_r = 3 w_r with N_r = 3: unobservable pair, merged, counted.
    (No cardiac harmonics for a heart without breathing: with them, idle but in the sums, the two
    references differ by 2e-10 m, the rounding of longer sums, above this test's 1e-12 m. No
    replayed Kalman start: this estimate engages, and a replay recomputes the state on purpose.)"""
    params = RegulatorParams(
        n_respiratory=3, n_cardiac=2, n_coupled=1, n_cardiac_without_breathing=0, engagement_replay_samples=0
    )
    d = Driver(params)
    d.run(800)
    twin = copy.deepcopy(d.controller)
    t_ns = int(round(d.k * 1e9 / RATE))
    q, dq = d.plant.state
    plain = twin.step(StepInputs(t_ns, q, dq, HeartSamples.empty()))
    d.next_sample = int(np.searchsorted(d.stamps, t_ns, side='right'))  # same (no) samples for both
    merged = d.step(heart=HeartSamples.empty(), estimates=[estimate(1_000_000_000, 2.5, 10.0)])
    assert d.controller.counters['merged_oscillators'] == 1
    assert not d.controller.active.all()
    assert any('coincide' in m for m in d.controller.pop_messages())
    np.testing.assert_allclose(merged.reference, plain.reference, atol=1e-12)  # states carried over
    d.run(200)


def test_frequency_update_keeps_the_reference_continuous():
    """An estimate that retunes the engaged regulator (engaged at 0.5 s on the heart's own
    frequencies; the engaging estimate replays the Kalman start, which recomputes the state on
    purpose) keeps the state and the reference."""
    d = Driver()
    d.run(500)
    d.run(510 - d.engage(estimate(500_000_000)))
    twin = copy.deepcopy(d.controller)
    t_ns = int(round(d.k * 1e9 / RATE))
    q, dq = d.plant.state
    end = int(np.searchsorted(d.stamps, t_ns, side='right'))
    heart = HeartSamples(d.stamps[d.next_sample : end], d.y[d.next_sample : end])
    plain = twin.step(StepInputs(t_ns, q, dq, heart))
    updated = d.step(estimates=[estimate(1_000_000_000, 2.3, 12.4)])
    # The state carries over exactly; the reference at t_k is extrapolated from t_k + lead with the
    # new S, which moves it by (lead^2 / 2) (Omega_new^2 - Omega_old^2) w ~ 1e-11 m: continuous to 1 nm.
    np.testing.assert_allclose(updated.reference, plain.reference, atol=1e-9)
    assert np.max(np.abs(updated.reference - plain.reference)) > 0.0  # the update did take effect


@pytest.mark.parametrize(
    'field,value',
    [
        ('internal_model', 'quadratic'),
        ('observer_decay_rate', 0.0),
        ('feedback_damping_ratio', math.nan),
        ('soft_start_duration', -1.0),
        ('w_c_range', (5.0, 1.0)),
        ('wide_nyquist_margin', 0.5),  # below nyquist_margin 0.8
        ('margin_selection_ratio', 1.5),
        ('margin_selection_dwell', -0.1),
    ],
)
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        replace(RegulatorParams(), **{field: value})


def test_initial_frequencies_must_be_plausible():
    with pytest.raises(ValueError, match='initial_w_r'):
        RegulatorParams(initial_w_r=20.0)


def test_saturation_is_clipped_counted_and_does_not_wind_up():
    """No soft start and a heart resting 25 mm away: the first steps saturate at the peak limits
    (counted); nothing integrates the tracking error, so tracking is back at the exact-structure
    floor (0.0007 mm) once the observer has converged."""
    exo = PAPER_EXOSYSTEM
    stamps, y = modelled_heart(exo, 8.0, offset=(15e-3, -15e-3, 15e-3))
    params = RegulatorParams(**PAPER_ORDERS, soft_start_duration=0.0, drift_decay_rate=0.0)
    controller, result = closed_loop(params, stamps, y, 8.0)
    assert controller.counters['saturated_steps'] > 0
    assert np.all(np.abs(result.tau) <= np.array(ROBOT.torque_peak))
    assert rms_error_mm(result, stamps, y, transient_s=6.0) < 0.0007  # measured 0.00042 mm


def test_no_sample_brings_two_designs():
    """A design (a gain, or the adaptive bandwidth's check of its limit) takes 3-7 ms; two in one
    sample made a 15-17 ms step at the first sample designed for the measured interval (a
    wall-clock robot holds the last torque meanwhile). On the first 1.5 s of the 100 Hz human_rest
    bag (the default mode): that sample's gain at 80 ms, the check at the next sample, 90 ms."""
    d = Driver(preset_params('default'), duration_s=1.0)
    rec = read_heart_bag(Path(__file__).resolve().parents[3] / 'bags' / 'human_rest')
    d.stamps, d.y = rec.stamps_ns, rec.positions
    per_step = []
    for _ in range(1500):
        before = d.controller.observer.designs
        d.step()
        per_step.append(d.controller.observer.designs - before)
    assert [k for k, n in enumerate(per_step) if n] == [80, 90], per_step
    assert max(per_step) == 1


def test_the_safe_command_damps_a_moving_robot():
    """ControlLaw.hold: gravity compensation plus K_2 dtheta (K_2 = -2 zeta omega_n M(0), negative
    definite): on a moving robot it opposes the motion (dtheta . (tau - N) < 0), and the arm
    driven by it comes to rest within 0.1 s; without dtheta it is the gravity hold alone."""
    d = Driver()
    law = d.controller.law
    theta, dtheta = np.array([0.05, 0.1, -0.05]), np.array([0.4, -0.3, 0.2])
    tau = law.hold(theta, dtheta)
    np.testing.assert_allclose(tau, gravity_vector(theta, ROBOT) + law.k2 @ dtheta, rtol=0.0, atol=1e-15)
    assert float(dtheta @ (tau - gravity_vector(theta, ROBOT))) < 0.0
    np.testing.assert_array_equal(law.hold(theta, None), gravity_vector(theta, ROBOT))
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE), theta, dtheta)
    for _ in range(int(0.1 * RATE)):  # 0.1 s
        q, dq = plant.state
        plant.step(law.hold(q, dq))
    assert np.max(np.abs(plant.state[1])) < 1e-12  # measured 4.8e-16 rad/s (1.0e-8 after 50 ms)
