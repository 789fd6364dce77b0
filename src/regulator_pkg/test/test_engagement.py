"""Engagement on data-supported frequencies, no breathing, Nyquist exclusion and a changing sensor
rate (issue 9): the default regulator core in the project's lockstep loop, no rclpy."""

import math
import re

import numpy as np
import pytest

from regulator_pkg.core.engagement_replay import REPLAY_BATCHES_PER_STEP
from regulator_pkg.core.exosystem import ExosystemParams, harmonic_frequencies
from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_params import RegulatorParams
from robot_sim_pkg.core.kinematics import forward_kinematics_rows
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, ScriptedEstimates, run_lockstep

ROBOT = PhantomParams()
RATE = 1000.0
W_R, W_C = 1.5, 8.0  # the heart; the configured hint stays 2.146 / 12.591 rad/s


PAPER_LIKE = ExosystemParams(2, 3, 1)


def heart(duration_s, rate_hz, w_r=W_R, w_c=W_C, exo=PAPER_LIKE, seed=3):
    """A heart of the modelled harmonics (w_r = 0: none of the respiratory or coupled ones), no
    noise, sampled at ``rate_hz`` [m]."""
    rng = np.random.default_rng(seed)
    omegas = harmonic_frequencies(w_r, w_c, exo)
    amplitudes = rng.uniform(0.2e-3, 1.2e-3, size=(omegas.size, 3)) / np.arange(1, omegas.size + 1)[:, None]
    if w_r == 0.0:
        keep = np.zeros(omegas.size, dtype=bool)
        keep[exo.n_respiratory : exo.n_respiratory + exo.n_cardiac] = True
        amplitudes[~keep] = 0.0
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(omegas.size, 3))
    stamps = np.round(np.arange(int(duration_s * rate_hz) + 1) * 1e9 / rate_hz).astype(np.int64)
    t = stamps * 1e-9
    y = np.array([0.5e-3, -0.5e-3, 0.2e-3]) + np.einsum(
        'nk,tnk->tk', amplitudes, np.sin(omegas[None, :, None] * t[:, None, None] + phases[None])
    )
    return stamps, y


def estimate(t_s, w_r=W_R, w_c=W_C, w_r_status='fitted', w_c_status='fitted'):
    """A FrequencyEstimate; 'absent' is set after construction where this version of the type does
    not list it yet (the regulator reads ``w_r_status`` itself, whatever ``usable`` says)."""
    status = 'ok' if (w_r_status, w_c_status) == ('fitted', 'fitted') else 'initial'
    if w_r_status == 'absent':
        try:
            return FrequencyEstimate(int(t_s * 1e9), 0.0, w_c, 0.0, 'ok', 'absent', w_c_status)
        except ValueError:
            est = FrequencyEstimate(int(t_s * 1e9), 0.0, w_c, 0.0, 'held', 'unavailable', w_c_status)
            object.__setattr__(est, 'w_r_status', 'absent')
            return est
    return FrequencyEstimate(int(t_s * 1e9), w_r, w_c, 0.0, status, w_r_status, w_c_status)


def closed_loop(stamps, y, estimates, duration_s, **overrides):
    controller = OutputRegulator(RegulatorParams(**overrides), ROBOT)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE, substeps=2))
    result = run_lockstep(
        stamps, y, controller, plant, ScriptedEstimates(estimates), LoopConfig(RATE, duration_s), ROBOT
    )
    return controller, result


def tip_error_mm(result, stamps, y, t0, t1):
    """RMS |p(theta_k) - y(t_k)| over control steps in [t0, t1) s (y linearly interpolated) [mm]."""
    t = result.stamps_ns * 1e-9
    keep = (t >= t0) & (t < t1)
    tip = forward_kinematics_rows(result.theta[keep])
    ref = np.column_stack([np.interp(t[keep], stamps * 1e-9, y[:, i]) for i in range(3)])
    return float(np.sqrt(np.mean(np.sum((tip - ref) ** 2, axis=1)))) * 1e3


@pytest.fixture(scope='module')
def engaged_at_2s():
    """100 Hz heart; the estimate at 1 s reports w_c as the estimator's initial guess (not data),
    the one at 2 s fits both: the regulator engages at 2.01 s."""
    stamps, y = heart(4.0, 100.0)
    estimates = [estimate(1.0, 2.146, 12.591, 'initial', 'initial')] + [estimate(n) for n in (2, 3, 4)]
    controller, result = closed_loop(stamps, y, estimates, 4.0)
    return controller, result, stamps, y


def test_only_a_fitted_w_c_engages_and_until_then_the_robot_follows_the_poi(engaged_at_2s):
    controller, result, stamps, y = engaged_at_2s
    c = controller.counters
    engaged = [m for m in controller.pop_messages() if 'engaged (estimate t_b=2000000000 ns' in m]
    assert len(engaged) == 1
    # applied at 2.01 s to the copy; the replayed samples fed 4 per step from the next step on
    replayed = int(re.search(r'replayed over the last (\d+) samples', engaged[0]).group(1))
    assert 32 <= replayed <= 64
    replay_steps = -(-replayed // REPLAY_BATCHES_PER_STEP)
    assert f't={2_010_000_000 + replay_steps * 1_000_000} ns: engaged' in engaged[0]
    assert c['unusable_estimates'] == 1 and c['engagements'] == 1
    assert c['steps_not_engaged'] == 2010 + replay_steps
    # the hold follower at 100 Hz: measured 0.032 mm (0.066 with its rate capped at 0.5 / T)
    follow = tip_error_mm(result, stamps, y, 1.0, 2.0)
    assert follow < 0.065
    engaged = tip_error_mm(result, stamps, y, 3.0, 4.0)  # the model: measured 0.018 mm
    assert engaged < 0.035 and engaged < 0.75 * follow


def test_the_poi_estimate_is_the_point_the_robot_follows(engaged_at_2s):
    """The published POI estimate (``ControlOutput.reference``, /tracking/error = p(theta) - it)
    is what the robot tracks: the follower's point before engagement, the blend's during it.
    After the 1 s soft start the tip is within 0.0049 mm RMS of it over [1, 2) s and 0.0029 over
    [2, 2.6) s (0.035 and 0.021 when it was the observer's estimate, which the robot does not
    follow before engagement), as with the model alone after the blend (0.0010 over [3, 4) s;
    measured 2026-12-24, bars near them)."""
    _, result, _, _ = engaged_at_2s
    t = result.stamps_ns * 1e-9
    lag = np.linalg.norm(forward_kinematics_rows(result.theta) - result.reference, axis=1) * 1e3
    for t0, t1, bar in ((1.0, 2.0, 0.007), (2.0, 2.6, 0.005), (3.0, 4.0, 0.0015)):
        keep = (t >= t0) & (t < t1)
        assert np.sqrt(np.mean(lag[keep] ** 2)) < bar, (t0, t1)


def test_engagement_is_smooth(engaged_at_2s):
    """No torque step at engagement: the largest change per control step around 2.01 s stays
    below 0.003 N m (measured 0.0014 N m; 0.0091 N m with the engagement blend removed) and the
    torque within 12 % of the continuous limits (measured 5.6 %)."""
    _, result, _, _ = engaged_at_2s
    t = result.stamps_ns * 1e-9
    window = (t > 1.9) & (t < 2.6)
    steps = np.abs(np.diff(result.tau[window], axis=0))
    assert np.max(steps) < 0.003
    assert np.all(np.abs(result.tau[window]) < 0.12 * np.array(ROBOT.torque_continuous))


def model_error_mm(result, stamps, y, t0, t1):
    """RMS |reference_k - y(t_k)| over control steps in [t0, t1) s [mm]: the regulator's POI
    estimate, its internal model's alone in a run without the engagement blend and the previous
    cycle (``MODEL_ALONE``; with them the estimate is the point the robot follows)."""
    t = result.stamps_ns * 1e-9
    keep = (t >= t0) & (t < t1)
    ref = np.column_stack([np.interp(t[keep], stamps * 1e-9, y[:, i]) for i in range(3)])
    return float(np.sqrt(np.mean(np.sum((result.reference[keep] - ref) ** 2, axis=1)))) * 1e3


#: The POI estimate is the internal model's alone: no engagement blend, no previous cycle.
MODEL_ALONE = {
    'engagement_blend_duration': 0.0,
    'engagement_blend_min_samples': 0,
    'previous_cycle_weight': 0.0,
}


def test_the_replayed_kalman_start_has_the_model_converged_at_engagement():
    """25 Hz heart without breathing, w_c fitted from 2 s: with the Kalman start replayed over the
    last 32-64 samples (default) the model's POI estimate (runs without the engagement blend and
    the previous cycle, ``MODEL_ALONE``) is 0.019 mm RMS over the first 0.5 s of engagement
    against 0.465 without it (``engagement_replay_samples`` 0: the harmonics start from their prior
    at engagement), and the tip 0.045 against 0.223 mm over [2, 3) s (with the replay
    the blend is 5 intervals, 0.2 s, without it 0.5 s; 0.081 against 0.195 with 15 intervals
    before 2026-12-24). Both count every sample once (125) and engage once."""
    stamps, y = heart(5.0, 25.0, w_r=0.0)
    estimates = [estimate(1.0, 2.146, 12.591, 'initial', 'initial')] + [
        estimate(n, w_r_status='absent') for n in (2, 3, 4, 5)
    ]
    replayed, with_replay = closed_loop(stamps, y, estimates, 5.0)
    plain, without = closed_loop(stamps, y, estimates, 5.0, engagement_replay_samples=0)
    engaged = [m for m in replayed.pop_messages() if 'Kalman start replayed' in m]
    t_engaged = int(re.search(r't=(\d+) ns: engaged', engaged[0]).group(1)) * 1e-9
    assert len(engaged) == 1 and 2.01 < t_engaged < 2.03  # 32-64 samples replayed, 4 per step
    for controller in (replayed, plain):
        c = controller.counters
        assert c['heart_samples_used'] == 125 and c['engagements'] == 1 and c['estimates_applied'] == 3
        assert c['engagement_replays_discarded'] == 0
    _, model_with_replay = closed_loop(stamps, y, estimates, 5.0, **MODEL_ALONE)
    _, model_without = closed_loop(stamps, y, estimates, 5.0, engagement_replay_samples=0, **MODEL_ALONE)
    assert model_error_mm(model_with_replay, stamps, y, t_engaged, t_engaged + 0.5) < 0.04
    assert model_error_mm(model_without, stamps, y, 2.01, 2.51) > 0.3
    tip, tip_without = (tip_error_mm(r, stamps, y, 2.0, 3.0) for r in (with_replay, without))
    assert tip < 0.07 and tip < 0.4 * tip_without


@pytest.mark.parametrize(
    'rate_hz,replayed,blend',
    [(25.0, 42, '0.200 s'), (30.0, 52, '0.167 s'), (100.0, 33, '0.500 s')],
    ids=['25Hz', '30Hz', '100Hz'],
)
def test_the_blend_is_5_intervals_once_the_replay_spanned_its_duration(rate_hz, replayed, blend):
    """The blend from the follower lasts engagement_blend_duration (0.5 s), or only
    engagement_blend_min_samples (5) sensor intervals when the replayed Kalman start spanned at
    least 0.5 s of samples: at 25 and 30 Hz (42 and 52 samples, 1.7 s) 0.2 and 0.167 s, at 100 Hz
    (33 samples, 0.33 s) 0.5 s. Over the 0.3 s after the short blend the tip is at the model's
    accuracy: measured 0.021 / 0.014 mm at 25 / 30 Hz, 0.095 / 0.053 with a 15-interval blend."""
    stamps, y = heart(4.0, rate_hz, w_r=0.0)
    estimates = [estimate(1.0, 2.146, 12.591, 'initial', 'initial')] + [
        estimate(n, w_r_status='absent') for n in (2, 3, 4)
    ]
    controller, result = closed_loop(stamps, y, estimates, 4.0)
    engaged = [m for m in controller.pop_messages() if 'engaged (' in m]
    assert len(engaged) == 1
    assert f'replayed over the last {replayed} samples); blend from the follower {blend}' in engaged[0]
    if rate_hz < 50.0:
        _, long_blend = closed_loop(stamps, y, estimates, 4.0, engagement_blend_min_samples=15)
        tip, tip_long = (tip_error_mm(r, stamps, y, 2.21, 2.51) for r in (result, long_blend))
        assert tip < 0.04 and tip < 0.5 * tip_long


def test_no_breathing_runs_the_cardiac_oscillators_alone():
    """'absent' (w_r = 0): the respiratory and coupled oscillators are dropped, w_r reported 0,
    the cardiac harmonics 7..10 (``n_cardiac_without_breathing``) join the first 6, and the
    cardiac-only heart is tracked to the floor."""
    stamps, y = heart(4.0, 100.0, w_r=0.0)
    controller, result = closed_loop(stamps, y, [estimate(n, w_r_status='absent') for n in (1, 2, 3, 4)], 4.0)
    exo = controller.params.exosystem
    active = controller.active
    assert controller.w_r == 0.0 and controller.counters['cardiac_only_estimates'] == 3
    n_h, coupled_end = exo.n_harmonics, exo.n_respiratory + exo.n_cardiac + 2 * exo.n_coupled
    assert exo.n_without_breathing == 4 and n_h == coupled_end + 4
    assert (
        not active[: exo.n_respiratory].any()
        and not active[exo.n_respiratory + exo.n_cardiac : coupled_end].any()
    )
    assert active[exo.n_respiratory : exo.n_respiratory + exo.n_cardiac].all()
    assert active[coupled_end:n_h].all()  # 7..10 w_c
    assert np.allclose(controller.omegas[coupled_end:n_h], W_C * np.arange(7, 11))
    assert active[n_h:].all() and active.size == n_h + 1  # the drift oscillator runs too
    assert controller.counters['implausible_estimates'] == controller.counters['unusable_estimates'] == 0
    assert tip_error_mm(result, stamps, y, 3.0, 4.0) < 0.003  # measured 0.0012 mm


def test_w_c_alone_engages_and_breathing_joins_when_w_r_is_fitted():
    stamps, y = heart(3.0, 100.0)
    estimates = [estimate(1.0, math.nan, W_C, 'unavailable'), estimate(2.0), estimate(3.0)]
    controller, _ = closed_loop(stamps, y, estimates[:1], 1.5)
    exo = controller.params.exosystem
    assert controller.engaged and controller.w_r == 0.0 and not controller.active[: exo.n_respiratory].any()
    # breathing not modelled yet, but not absent: the cardiac harmonics beyond n_cardiac stay out
    extra = slice(exo.n_harmonics - exo.n_without_breathing, exo.n_harmonics)
    assert exo.n_without_breathing == 4 and not controller.active[extra].any()
    controller, _ = closed_loop(stamps, y, estimates, 3.0)
    assert controller.w_r == W_R and controller.active[: exo.n_respiratory].all()
    assert not controller.active[extra].any()


def test_a_25_hz_sensor_leaves_out_the_oscillators_near_nyquist_and_nothing_diverges():
    """16 harmonics on the configured 2.146 / 12.591 rad/s at 25 Hz (issue 9: diverged within
    0.4 s): 5 w_c and 6 w_c are left out (counted), the observer stays bounded, and once the data's
    frequencies arrive the heart is tracked."""
    exo = ExosystemParams(4, 6, 3)
    stamps, y = heart(5.0, 25.0, exo=exo)
    controller, result = closed_loop(
        stamps, y, [estimate(n) for n in (1, 2, 3, 4, 5)], 5.0, n_respiratory=4, n_cardiac=6, n_coupled=3
    )
    c = controller.counters
    assert c['nyquist_exclusions'] >= 1
    assert any('left out 5 w_c = 62.95, 6 w_c = 75.55' in m for m in controller.pop_messages())
    assert c['internal_model_failures'] == c['safe_commands'] == c['observer_design_fallbacks'] == 0
    assert np.all(np.isfinite(result.tau))
    assert tip_error_mm(result, stamps, y, 4.0, 5.0) < 0.25  # measured 0.144 mm (25 Hz, 8 rad/s heart)


def test_a_changed_sensor_rate_redesigns_the_observer():
    """The sensor slows from 100 to 50 Hz at 1.5 s: counted, and the Kalman gain is designed for
    the new interval (held for 1.5 intervals = 30 ms)."""
    stamps, y = heart(3.0, 100.0)
    late = stamps >= 1_500_000_000
    keep = ~late | (np.arange(stamps.size) % 2 == 0)
    controller, _ = closed_loop(stamps[keep], y[keep], [estimate(1.0), estimate(2.0), estimate(3.0)], 3.0)
    assert controller.counters['sample_interval_changes'] >= 1
    assert controller.observer.sample_interval == pytest.approx(0.02)
    assert controller.observer._hold_ns == 30_000_000


def test_the_sensor_interval_is_the_median_of_the_recent_intervals_as_the_window_slides():
    """ObserverGains.sample_interval: int(np.median) of the last INTERVAL_WINDOW intervals [ns]
    (kept sorted as the window slides), after every sample of a jittered 100 Hz sensor that slows
    to 50 Hz half way."""
    from regulator_pkg.core.harmonic_observer import HarmonicObserver
    from regulator_pkg.core.observer_gains import INTERVAL_WINDOW
    from tracking_common_pkg.core.types import HeartSamples

    rng = np.random.default_rng(81)
    intervals = np.r_[rng.integers(9_000_000, 11_000_001, 60), rng.integers(18_000_000, 22_000_001, 60)]
    stamps = np.cumsum(intervals)
    y = heart(3.0, 100.0)[1][: stamps.size]
    observer = HarmonicObserver(RegulatorParams(), ROBOT, lambda *a: None)
    for k in range(stamps.size):
        observer.feed(HeartSamples(stamps[k : k + 1], y[k : k + 1]))
        if k:
            window = np.diff(stamps[: k + 1])[-INTERVAL_WINDOW:]
            assert observer.sample_interval == int(np.median(window)) / 1e9, k


@pytest.mark.parametrize('rate_hz', [30.0, 250.0])
def test_auto_engagement_uses_the_drift_observer_only_on_a_slow_sensor(rate_hz):
    """Engagement 'auto': at 30 Hz the drift observer drives the robot once the sensor interval is
    known (harmonics off, the configured hint folded away) and the cardiac harmonics join at the
    first fitted w_c; at 250 Hz it behaves as 'data' (the POI follower until w_c). Both track the
    modelled heart after the estimate (measured 0.038 mm at 30 Hz, 0.0062 mm at 250 Hz in [2.5, 4) s)
    with its respiratory harmonics (breathing_harmonics_min_rate 0: by default a 30 Hz sensor leaves
    the breathing to the drift, 0.081 mm on this heart of the model's own family; the next test)."""
    stamps, y = heart(4.0, rate_hz)
    estimates = [estimate(1.0, math.nan, W_C, 'unavailable'), estimate(2.0), estimate(3.0), estimate(4.0)]
    controller, result = closed_loop(
        stamps, y, estimates, 4.0, engagement='auto', breathing_harmonics_min_rate=0.0
    )
    messages = controller.pop_messages()
    slow = rate_hz < 80.0
    assert any('the drift observer follows the POI' in m for m in messages) == slow
    assert controller.counters['engagements'] == (2 if slow else 1)
    assert controller.counters['safe_commands'] == controller.counters['observer_resets'] == 0
    assert controller.observer.harmonics_on and controller.w_c == W_C
    bar = 0.07 if slow else 0.012
    assert tip_error_mm(result, stamps, y, 2.5, 4.0) < bar


@pytest.mark.parametrize('rate_hz', [25.0, 100.0])
def test_a_slow_sensor_leaves_the_breathing_to_the_drift_oscillator(rate_hz):
    """breathing_harmonics_min_rate (50 Hz): at 25 Hz, once w_r is claimed, the respiratory and
    coupled harmonics stay out (counted once, with a message) and the drift oscillator follows the
    breathing; the cardiac ones and the drift run. At 100 Hz every harmonic runs. Both track (in
    [3, 4) s: measured 0.116 mm at 25 Hz, 0.0133 mm at 100 Hz, on this heart of the model's family)."""
    assert RegulatorParams().breathing_harmonics_min_rate == 50.0
    stamps, y = heart(4.0, rate_hz)
    controller, result = closed_loop(stamps, y, [estimate(n) for n in (1, 2, 3, 4)], 4.0)
    exo = controller.params.exosystem
    active = controller.active
    respiratory = np.r_[0 : exo.n_respiratory, exo.n_respiratory + exo.n_cardiac : exo.n_base_harmonics]
    cardiac = np.arange(exo.n_respiratory, exo.n_respiratory + exo.n_cardiac)
    slow = rate_hz < 50.0
    assert active[cardiac].all() and active[-1]  # the cardiac harmonics and the drift
    assert (not active[respiratory].any()) if slow else active[respiratory].all()
    assert controller.counters['respiratory_exclusions'] == (1 if slow else 0)
    messages = [m for m in controller.pop_messages() if 'breathing_harmonics_min_rate' in m]
    assert len(messages) == (1 if slow else 0)
    assert controller.counters['safe_commands'] == controller.counters['observer_resets'] == 0
    assert tip_error_mm(result, stamps, y, 3.0, 4.0) < (0.2 if slow else 0.025)


def test_hint_confirmation_engages_on_the_configured_frequencies_before_any_estimate():
    """hint_confirmation_ratio 0.9 (an option, off by default): a 250 Hz heart at the configured
    2.146 / 12.591 rad/s, no usable estimate: after 2 s of samples the observer predicts them
    better than the follower and the regulator engages on the hint (measured at 2.0 s; tip error
    in [3, 4) s 0.0025 mm); with the default (0) it never engages."""
    stamps, y = heart(4.0, 250.0, w_r=2.146, w_c=12.591)
    none = [estimate(n, math.nan, math.nan, 'unavailable', 'unavailable') for n in (1, 2, 3, 4)]
    for ratio in (0.9, 0.0):
        controller, result = closed_loop(stamps, y, none, 4.0, hint_confirmation_ratio=ratio)
        c = controller.counters
        if ratio:
            assert c['engagements'] == 1 and 2000 <= c['steps_not_engaged'] <= 2100
            assert any('the configured w_r=2.1460' in m for m in controller.pop_messages())
            assert tip_error_mm(result, stamps, y, 3.0, 4.0) < 0.005
        else:
            assert c['engagements'] == 0 and c['steps_not_engaged'] == 4000


def test_hint_w_c_agreement_confirms_the_configured_w_r_only_when_the_fit_agrees():
    """hint_w_c_tolerance 0.01: a 250 Hz heart at the configured 2.146 / 12.591 rad/s, cardiac-only
    estimates (w_r not fitted yet) of w_c = 12.6: the fit agrees with the hint within 1 %, so the
    regulator engages with the respiratory oscillators on initial_w_r and the observer's decay
    rate ramps to hint_decay_rate; a heart at 1.5 / 8 rad/s (w_c fit 8.0) is never confirmed
    (cardiac harmonics and the drift only), nor is the hint with the tolerance 0."""
    cases = (
        (2.146, 12.591, 12.6, 0.01, True),
        (W_R, W_C, W_C, 0.01, False),
        (2.146, 12.591, 12.6, 0.0, False),
    )
    errors = []
    for w_r, w_c, fitted, tolerance, confirmed in cases:
        stamps, y = heart(5.0, 250.0, w_r=w_r, w_c=w_c)
        estimates = [estimate(n, math.nan, fitted, 'unavailable', 'fitted') for n in (1, 2, 3, 4, 5)]
        controller, result = closed_loop(
            stamps,
            y,
            estimates,
            5.0,
            hint_w_c_tolerance=tolerance,
            hint_decay_rate=1.5,
            hint_settling_time=2.0,
            adaptive_bandwidth_max=1.0,  # the hint alone (adaptive on: 0.0044 / 0.014 mm, it follows the breathing)
        )
        c = controller.counters
        assert c['engagements'] == 1 and c['safe_commands'] == c['observer_resets'] == 0
        assert c['hint_confirmations'] == int(confirmed)
        assert controller.w_c == fitted
        if confirmed:
            assert controller.w_r == 2.146 and controller.observer.hint_confirmed
            assert controller.observer._decay == pytest.approx(1.5)
            assert any(
                'initial_w_r=2.1460 rad/s used until w_r is fitted' in m for m in controller.pop_messages()
            )
        else:
            assert controller.w_r == 0.0 and not controller.observer.hint_confirmed
            assert controller.observer._decay == pytest.approx(RegulatorParams().observer_decay_rate)
        errors.append(tip_error_mm(result, stamps, y, 4.0, 5.0))
    # measured in [4, 5) s: 0.0035 mm confirmed; 0.070 mm on the same heart without (tolerance 0)
    assert errors[0] < 0.007 and errors[0] < 0.1 * errors[2]


def test_hold_follower_slope_low_pass_and_acceleration_limit_tame_sensor_noise():
    """The POI follower on a 257 Hz still POI with 0.05 mm noise: the raw measured velocity fed
    forward gives a large commanded acceleration; the slope low-pass (150 1/s) cuts its RMS, and
    the acceleration limit (16 m/s^2) bounds every sample's."""
    from regulator_pkg.core.engagement import HoldFollower

    rng = np.random.default_rng(5)
    interval_ns = round(1e9 / 257.0)
    y = np.array([0.0, 0.0, 0.2]) + 0.05e-3 * rng.standard_normal((600, 3))
    rms = {}
    for slope_rate, limit in ((0.0, 0.0), (150.0, 0.0), (150.0, 16.0)):
        follower = HoldFollower(150.0, ROBOT, slope_rate=slope_rate, max_acceleration=limit)
        accelerations = []
        for k, sample in enumerate(y):
            follower.feed(k * interval_ns, sample, 2 * interval_ns)
            accelerations.append(follower._a.copy())
        a = np.array(accelerations[10:])
        rms[(slope_rate, limit)] = float(np.sqrt(np.mean(np.sum(a * a, axis=1))))
        if limit:
            assert np.max(np.abs(a)) <= limit
    assert rms[(150.0, 0.0)] < 0.65 * rms[(0.0, 0.0)]  # measured 8.6 against 15.9 m/s^2
    assert rms[(150.0, 16.0)] <= rms[(150.0, 0.0)]


def test_the_follower_brakes_to_rest_in_a_gap_in_the_samples():
    """A heart moving at 0.1 m/s sampled at 257 Hz, then no sample for 80 ms (a sensor gap): the
    follower holds the last sample's acceleration for at most 2 intervals (GAP_INTERVALS), then
    brakes each axis at its acceleration limit (16 m/s^2) to rest, position and velocity continuous;
    it ends within |u| 2 T + u^2 / (2 a) of where the hold began (1.2 mm here). Holding the
    acceleration for the observer's 20 ms hold and coasting on took the regulator's reference from
    93 to 350 mm/s and 23 mm away in such a gap (measured on bags/short_heart, 2026-12-24)."""
    from regulator_pkg.core.engagement import GAP_INTERVALS, HoldFollower

    interval_ns = round(1e9 / 257.0)
    follower = HoldFollower(200.0, ROBOT, slope_rate=150.0, max_acceleration=16.0)
    velocity = np.array([0.1, -0.05, 0.03])  # [m/s]
    k = 0
    for k in range(60):
        follower.feed(
            k * interval_ns, np.array([0.0, 0.0, 0.2]) + velocity * k * interval_ns * 1e-9, 20_000_000
        )
    last_ns = k * interval_ns
    times = last_ns + np.arange(0, 80_000_001, 100_000)
    motion = [follower._motion(int(t)) for t in times]
    pos = np.array([m[0] for m in motion])
    vel = np.array([m[1] for m in motion])
    acc = np.array([m[2] for m in motion])
    held = GAP_INTERVALS * interval_ns * 1e-9
    u = np.max(np.abs(vel), axis=0)  # per axis: the fastest it went (at the end of the hold)
    bound = u * held + u * u / (2 * 16.0) + 1e-9
    assert np.all(np.abs(pos[-1] - pos[0]) <= bound), (pos[-1] - pos[0], bound)
    assert np.linalg.norm(pos[-1] - pos[0]) < 1.5e-3  # measured 1.22 mm (coasting on: 9 mm)
    assert np.all(vel[-1] == 0.0) and np.all(acc[-1] == 0.0)  # at rest well before 80 ms
    assert np.max(np.abs(acc[times > last_ns + held * 1e9 + 1])) <= 16.0
    # continuous: no step in position or velocity between 0.1 ms samples of the gap
    assert np.max(np.abs(np.diff(vel, axis=0))) <= 16.0 * 1e-4 + 1e-12
    assert np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1)) <= 0.2 * 1e-4


def test_the_follower_does_not_brake_on_jittery_stamps_without_a_gap(monkeypatch):
    """Sample intervals 50-150 % of 3.9 ms (257 Hz) with no gap: the follower never brakes (its
    motion, asked every 0.5 ms, is the same as with braking off), since the hold's limit is 2 x
    the longest recent interval, not a multiple of the last one (1.5 x the last braked between
    regular samples after a short one: 0.19 mm peak error instead of 0.03, measured in review)."""
    import regulator_pkg.core.engagement as engagement

    rng = np.random.default_rng(3)
    period = 1e9 / 257.0
    stamps = np.cumsum(np.round(period * rng.uniform(0.5, 1.5, 400))).astype(np.int64)
    t = stamps * 1e-9
    y = np.column_stack([3e-3 * np.sin(8.0 * t), 2e-3 * np.cos(8.0 * t), 0.2 + 1e-3 * np.sin(16.0 * t)])

    def motion(gap_intervals):
        monkeypatch.setattr(engagement, 'GAP_INTERVALS', gap_intervals)
        follower = engagement.HoldFollower(200.0, ROBOT, slope_rate=150.0, max_acceleration=16.0)
        out, k = [], 0
        for query in range(int(stamps[0]), int(stamps[-1]), 500_000):
            while k < stamps.size and stamps[k] <= query:
                follower.feed(int(stamps[k]), y[k], 20_000_000)
                k += 1
            out.append(np.concatenate(follower._motion(query)))
        return np.array(out)

    np.testing.assert_array_equal(motion(engagement.GAP_INTERVALS), motion(math.inf))


def _error_map(k_p, k_v, interval):
    """Sample-to-sample map of the follower's error (w - y, (w' - slope) T) on a ramp y when the
    acceleration k_p (y - w) + k_v (slope - w') is held over the interval T."""
    a, b = k_p * interval * interval, k_v * interval
    return np.array([[1.0 - a / 2.0, 1.0 - b / 2.0], [-a, 1.0 - b]])


@pytest.mark.parametrize('rate_hz', [25.0, 100.0, 257.0, 1000.0])
@pytest.mark.parametrize('decay', [50.0, 200.0, 1e4])
def test_follower_gains_put_a_double_pole_at_the_continuous_decay(rate_hz, decay):
    """follower_gains: both eigenvalues of the sampled error map at exp(-d T) (a double pole:
    no ringing, stable at any d T; numerically within 1e-6), where holding the continuous gains
    (d^2, 2 d) is unstable from d T = 1 on (the reason for the old 0.5 / T cap)."""
    from regulator_pkg.core.engagement import follower_gains

    interval = 1.0 / rate_hz
    eig = np.linalg.eigvals(_error_map(*follower_gains(decay, interval), interval))
    np.testing.assert_allclose(eig.real, math.exp(-decay * interval), atol=1e-6)
    assert np.all(np.abs(eig.imag) <= 1e-6)
    continuous = np.max(np.abs(np.linalg.eigvals(_error_map(decay * decay, 2.0 * decay, interval))))
    assert (continuous > 1.0) == (decay * interval > 1.0 + 1e-9), continuous


def test_follower_gains_equal_the_continuous_law_at_fast_sensors():
    """For d T -> 0 the sampled gains are the continuous follower's d^2 and 2 d: k_p falls by
    about d T, k_v by 3 d T / 4 (measured 0.99 % / 0.75 % at d T = 0.01, 200 1/s at 20 kHz; 9.4 % /
    7.1 % at 0.1)."""
    from regulator_pkg.core.engagement import follower_gains

    for interval, tol_p, tol_v in ((5e-5, 0.011, 0.008), (5e-4, 0.10, 0.075)):
        k_p, k_v = follower_gains(200.0, interval)
        assert abs(k_p / 200.0**2 - 1.0) <= tol_p and abs(k_v / 400.0 - 1.0) <= tol_v, (k_p, k_v)


@pytest.mark.parametrize('rate_hz', [100.0, 500.0])
def test_hold_follower_error_on_a_ramp_follows_the_analysed_map(rate_hz):
    """The HoldFollower on a ramp POI (0.05 m/s, raw slope feedforward, no acceleration limit):
    its error (w - y, (w' - slope) T) just before each sample is the analysed map's power applied
    to the first one (to 1e-12 m), so it decays as the double pole exp(-d T) per interval (d T = 2
    at 100 Hz with the default 200 1/s: below 1e-4 of the first error after 12 samples)."""
    from regulator_pkg.core.engagement import HoldFollower, follower_gains

    interval_ns = round(1e9 / rate_hz)
    interval = interval_ns * 1e-9
    speed = 0.05
    follower = HoldFollower(200.0, ROBOT, slope_rate=150.0)
    base = np.array([0.0, 0.0, 0.2])
    error_map = _error_map(*follower_gains(200.0, interval), interval)
    expected = None
    for k in range(16):
        y = base + np.array([0.0, 0.0, speed * k * interval])
        if k:
            position, velocity, _ = follower._motion(k * interval_ns)
            error = np.array([position[2] - y[2], (velocity[2] - speed) * interval])
            expected = error if expected is None else error_map @ expected
            np.testing.assert_allclose(error, expected, rtol=0.0, atol=1e-12)
        follower.feed(k * interval_ns, y, 2 * interval_ns)
    first = speed * interval
    if rate_hz == 100.0:
        assert abs(expected[0]) < 1e-4 * first and abs(expected[1]) < 1e-4 * first, expected


def _follow(follower, stamps_ns, y, query_ns):
    """Feed the samples; the follower's (position, velocity, acceleration) at each query time (the
    last sample at or before it fed first) [m, m/s, m/s^2]."""
    out, k = [], 0
    for t in query_ns:
        while k < len(stamps_ns) and stamps_ns[k] <= t:
            follower.feed(int(stamps_ns[k]), y[k], 2 * int(stamps_ns[1] - stamps_ns[0]))
            k += 1
        out.append(np.array(follower._motion(int(t))))
    return np.array(out)


def _follower(gain=0.5, limit=16.0):
    """The regulator's default POI follower (150 1/s, slope low-pass 150 1/s), extrapolating below
    80 Hz with ``gain`` (0 = the low-pass only), acceleration limit ``limit`` [m/s^2]."""
    from regulator_pkg.core.engagement import HoldFollower

    return HoldFollower(
        150.0,
        ROBOT,
        slope_rate=150.0,
        max_acceleration=limit,
        extrapolation_gain=gain,
        extrapolation_max_rate=80.0,
    )


def test_hold_follower_extrapolates_between_slow_samples():
    """At 25 Hz (below hold_extrapolation_max_rate 80 Hz) the follower blends, at each sample, to
    the line through it with half its measured slope: on a noise-free heart of 8 rad/s harmonics it
    misses each next sample by less than the low-pass, its motion stays C^1 across the samples,
    and its acceleration within the limit."""
    stamps, y = heart(6.0, 25.0, w_r=0.0)
    query = np.arange(0, 6_000_000_000, 1_000_000, dtype=np.int64)  # 1 kHz control steps
    before = np.searchsorted(query, stamps[50:]) - 1  # the step just before each sample, from 2 s
    misses = {}
    for gain in (0.0, 0.5):
        follower = _follower(gain)
        motion = _follow(follower, stamps, y, query)
        miss = np.linalg.norm(motion[before, 0] - y[50 : 50 + before.size], axis=1)
        misses[gain] = float(np.sqrt(np.mean(miss**2))) * 1e3
        assert (follower.extrapolated_samples > 0) == (gain > 0.0)
        if gain:
            # C^1: a step's position and velocity change by at most what the acceleration limit allows
            dp = np.abs(np.diff(motion[:, 0], axis=0)) / 1e-3
            dv = np.abs(np.diff(motion[:, 1], axis=0)) / 1e-3
            assert np.max(np.abs(motion[:, 2])) <= 16.0 + 1e-9
            assert np.max(dv) <= 16.0 + 1e-6 and np.max(dp) < 0.1  # m/s, m/s^2: no jumps
    # measured: 0.172 mm extrapolating, 0.292 mm with the sampled low-pass (0.379 when its rate
    # was capped at 0.5 / T = 12.5 1/s)
    assert misses[0.5] < 0.25 and misses[0.5] < 0.65 * misses[0.0]
    # Where the limit binds (this heart asks for up to 1.10 m/s^2 unlimited), the blends lengthen.
    peaks = {}
    for limit in (0.0, 0.3):
        peaks[limit] = float(np.max(np.abs(_follow(_follower(limit=limit), stamps, y, query)[:, 2])))
    # measured 1.10, 0.285 (0.334 when the bound left out the D1 h term)
    assert peaks[0.0] > 1.0 and peaks[0.3] <= 0.3 + 1e-12, peaks


def test_hold_follower_keeps_the_low_pass_at_fast_sensors():
    """At 257 Hz (above hold_extrapolation_max_rate) the extrapolating blend never starts: the
    follower is the low-pass of before, to the bit."""
    from regulator_pkg.core.engagement import HoldFollower

    stamps, y = heart(2.0, 257.0, w_r=0.0)
    query = np.arange(0, 2_000_000_000, 1_000_000, dtype=np.int64)
    new = HoldFollower(150.0, ROBOT, 150.0, 16.0, extrapolation_gain=0.5, extrapolation_max_rate=80.0)
    old = HoldFollower(150.0, ROBOT, 150.0, 16.0)
    assert np.array_equal(_follow(new, stamps, y, query), _follow(old, stamps, y, query))
    assert new.extrapolated_samples == 0
