"""The default regulator on bags of the realistic suite (issue 9), no rclpy: no setting of its
documented range diverges, and accuracy bars near the measured values at 60 and 500 Hz.

Lean by design: a few seconds of each bag, the true frequencies as the estimates (the regulator's
own behaviour, not the estimator's), the project's lockstep loop at 1 kHz, scored against the
bag's noise-free truth as ``cardiac compare`` scores (``core.metrics.tracking_score``)."""

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
import scipy.io

from heart_motion_pkg.heart_bag import read_heart_bag
from heart_tracking_bringup.core.metrics import MetricsParams, effort_score, tracking_score
from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_modes import preset_params
from robot_sim_pkg.core.kinematics import forward_kinematics_rows
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, ScriptedEstimates, run_lockstep

BAGS = Path(__file__).resolve().parents[3] / 'bags'
ROBOT = PhantomParams()
RATE = 1000.0


def true_estimates(rec, duration_s):
    """The truth at each boundary as fitted estimates; no breathing (w_r = 0) as 'absent'."""
    out = []
    for n in range(1, int(duration_s) + 1):
        i = int(np.searchsorted(rec.stamps_ns, n * 1_000_000_000, side='right')) - 1
        w_r, w_c = (float(v) for v in rec.truth_frequencies[i])
        if w_r > 0.0:
            out.append(FrequencyEstimate(n * 1_000_000_000, w_r, w_c, 0.0, 'ok', 'fitted', 'fitted'))
            continue
        try:
            out.append(FrequencyEstimate(n * 1_000_000_000, 0.0, w_c, 0.0, 'ok', 'absent', 'fitted'))
        except ValueError:  # this version of the type does not list 'absent' yet
            est = FrequencyEstimate(n * 1_000_000_000, 0.0, w_c, 0.0, 'held', 'unavailable', 'fitted')
            object.__setattr__(est, 'w_r_status', 'absent')
            out.append(est)
    return out


def run(bag, duration_s, **overrides):
    rec = read_heart_bag(BAGS / bag)
    controller = OutputRegulator(preset_params('default', **overrides), ROBOT)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE, substeps=2))
    result = run_lockstep(
        rec.stamps_ns,
        rec.positions,
        controller,
        plant,
        ScriptedEstimates(true_estimates(rec, duration_s)),
        LoopConfig(RATE, duration_s),
        ROBOT,
    )
    t = result.stamps_ns * 1e-9
    score = tracking_score(
        t, result.theta, result.dtheta, rec.stamps_ns * 1e-9, rec.truth_positions, MetricsParams(2.0, ROBOT)
    )
    effort = effort_score(result.theta[t >= 2.0], result.tau[t >= 2.0], ROBOT)
    span_mm = float(np.linalg.norm(np.ptp(rec.truth_positions, axis=0))) * 1e3
    return controller, result, score, effort, span_mm


SWEEP = [
    pytest.param(
        {'n_respiratory': 2, 'n_cardiac': 3, 'n_coupled': 1, 'observer_decay_rate': 0.5}, id='7h-d0.5'
    ),
    pytest.param(
        {'n_respiratory': 10, 'n_cardiac': 20, 'n_coupled': 5, 'observer_decay_rate': 20.0}, id='40h-d20'
    ),
    pytest.param(
        {
            'n_respiratory': 10,
            'n_cardiac': 20,
            'n_coupled': 5,
            'observer_decay_rate': 0.5,
            'observer_prior_variance': 1e3,
        },
        id='40h-d0.5-prior1e3',
    ),
    pytest.param(
        {'observer_decay_rate': 20.0, 'observer_prior_variance': 1.0, 'hold_decay_rate': 1e4},
        id='16h-d20-prior1',
    ),
]


@pytest.mark.parametrize('overrides', SWEEP)
@pytest.mark.parametrize('bag', ['apnoea', 'tachycardia'])
def test_no_setting_diverges(bag, overrides):
    """Decay 0.5-20 1/s, 7-40 harmonics, prior variance 1-1e3, on a 30 Hz and a 500 Hz bag (3 s):
    every torque finite, no safe command, no internal-model failure, no observer restart (one, 40
    harmonics on the 30 Hz bag, before 2026-12-23), and the tracking error's peak after 2 s below
    twice the largest measured on that bag (2026-12-24: apnoea 1.11-2.10 mm, tachycardia 0.23-0.71
    mm; the POI's extent 17.2 / 15.6 mm)."""
    overrides = {**overrides, 'observer_initial_decay_rate': overrides.get('observer_decay_rate', 5.0)}
    controller, result, score, _, span_mm = run(bag, 3.0, **overrides)
    c = controller.counters
    assert np.all(np.isfinite(result.tau)) and result.counters['safe_commands'] == 0
    assert c['internal_model_failures'] == c['observer_design_failures'] == 0
    assert c['observer_resets'] == 0
    peak_bar = {'apnoea': 4.2, 'tachycardia': 1.45}[bag]
    assert np.isfinite(score.rms_after_mm) and score.peak_after_mm < peak_bar < 0.25 * span_mm


def test_accuracy_at_60_hz_pig_ventilated():
    """pig_ventilated (60 Hz, 115 bpm, HRV 1.5 %), 6 s, true frequencies: measured RMS 0.331 mm,
    peak 0.92 mm, dynamic torque 0.062 N m after 2 s (the adaptive bandwidth acts from 50 Hz)."""
    _, _, score, effort, _ = run('pig_ventilated', 6.0)
    assert score.rms_after_mm < 0.40 and score.peak_after_mm < 1.4
    assert effort.dynamic_rms < 0.065


def test_accuracy_at_500_hz_tachycardia():
    """tachycardia (500 Hz, 160 bpm, HRV 1 %, an ectopic beat, outliers), 6 s, true frequencies:
    measured RMS 0.166 mm, peak 0.57 mm, dynamic torque 0.096 N m after 2 s (ratio 0.2; 0.189 mm,
    0.083 N m at 0.5); the adaptive bandwidth (default s_max 8) is what gets there: without it (s_max 1) 0.443 mm, peak 1.29 mm,
    0.050 N m (the model fitted once per cycle lags the beat-to-beat variation)."""
    _, _, score, effort, _ = run('tachycardia', 6.0)
    assert score.rms_after_mm < 0.25 and score.peak_after_mm < 0.9
    assert effort.dynamic_rms < 0.11
    _, _, steady, steady_effort, _ = run('tachycardia', 6.0, adaptive_bandwidth_max=1.0)
    assert steady.rms_after_mm < 0.6 and steady_effort.dynamic_rms < 0.065
    assert score.rms_after_mm < 0.5 * steady.rms_after_mm


#: The recorded phantom's w_c [rad/s]: the least-squares fit of 8 harmonics to point 0's 30 s at
#: the assumed 25 Hz (the frequency estimator tracks it at 0.017 rad/s RMS, test_frequency_suite).
PHANTOM_W_C = 9.358


def phantom_at(rate_hz, duration_s):
    """Point 0 of the recorded phantom (bags/sources/measuresPhantom.mat, assumed 25 Hz, centred,
    mm -> m), cubic-resampled to ``rate_hz``: (stamps [ns], positions [m])."""
    measures = scipy.io.loadmat(BAGS / 'sources' / 'measuresPhantom.mat')['measures']
    points = measures[0:3].T * 1e-3
    points = points - points.mean(axis=0)
    stamps = np.round(np.arange(int(duration_s * rate_hz) + 1) * 1e9 / rate_hz).astype(np.int64)
    return stamps, CubicSpline(np.arange(points.shape[0]) / 25.0, points)(stamps * 1e-9)


def run_without_breathing(stamps, y, duration_s, w_c=None, **overrides):
    """The default regulator on a heart the estimator reports without breathing ('absent' from
    the first boundary, w_c = PHANTOM_W_C, or ``w_c[n - 1]`` at boundary n); RMS after 4 s against
    the samples [mm], the result."""
    w_c = [PHANTOM_W_C] * int(duration_s) if w_c is None else w_c
    estimates = [
        FrequencyEstimate(n * 1_000_000_000, 0.0, w_c[n - 1], 0.0, 'ok', 'absent', 'fitted')
        for n in range(1, int(duration_s) + 1)
    ]
    controller = OutputRegulator(preset_params('default', **overrides), ROBOT)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=RATE, substeps=2))
    result = run_lockstep(
        stamps, y, controller, plant, ScriptedEstimates(estimates), LoopConfig(RATE, duration_s), ROBOT
    )
    t = result.stamps_ns * 1e-9
    score = tracking_score(t, result.theta, result.dtheta, stamps * 1e-9, y, MetricsParams(4.0, ROBOT))
    return controller, result, score


def test_more_cardiac_harmonics_without_breathing_on_the_recorded_phantom_at_100_hz():
    """The recorded phantom (a real heart, no breathing) at 100 Hz, 8 s: with the cardiac harmonics
    up to 10 w_c (``n_cardiac_without_breathing``, default) measured 0.064 mm RMS after 4 s
    against 0.155 mm with the 6 of a breathing heart (n_cardiac_without_breathing 0); harmonics
    7-8 carry 0.02-0.13 mm of the recording, and what they leave lags the observer."""
    stamps, y = phantom_at(100.0, 8.0)
    controller, _, richer = run_without_breathing(stamps, y, 8.0)
    exo = controller.params.exosystem
    assert controller.active[exo.n_harmonics - exo.n_without_breathing : exo.n_harmonics].all()
    _, _, six = run_without_breathing(stamps, y, 8.0, n_cardiac_without_breathing=0)
    assert richer.rms_after_mm < 0.085 and six.rms_after_mm > 0.12
    assert richer.rms_after_mm < 0.5 * six.rms_after_mm


def test_at_25_hz_the_default_model_leaves_the_cardiac_harmonics_out_near_nyquist():
    """At 25 Hz (Nyquist 78.5 rad/s, margin 0.8: 62.8) the default model leaves 7-10 w_c =
    65.5-93.6 rad/s out (counted): without the margin selection (``margin_selection_ratio`` 0) the
    run is the 6-harmonic one to the last bit."""
    stamps, y = phantom_at(25.0, 5.0)
    controller, result, _ = run_without_breathing(stamps, y, 5.0, margin_selection_ratio=0.0)
    exo = controller.params.exosystem
    assert not controller.active[exo.n_harmonics - exo.n_without_breathing : exo.n_harmonics].any()
    assert controller.counters['nyquist_exclusions'] >= 1
    _, six, _ = run_without_breathing(
        stamps, y, 5.0, n_cardiac_without_breathing=0, margin_selection_ratio=0.0
    )
    np.testing.assert_array_equal(result.tau, six.tau)


def test_the_wide_model_takes_over_on_the_recorded_phantom_at_25_hz():
    """At 25 Hz 7 and 8 w_c (65.5 and 74.9 rad/s) are above 0.8 x Nyquist (62.8) but below
    ``wide_nyquist_margin`` 0.97 x (76.2): the wide model that runs them predicted the replayed
    samples better at engagement (1 s), so it is engaged on (counted once); 9 and 10 w_c stay out,
    and no sample is counted twice. On the recorded phantom (14 s) measured 0.421 mm RMS after 4 s
    with it, 0.456 without the selection (``margin_selection_ratio`` 0), where the previous cycle's
    share of the reference (``previous_cycle_blend``) makes up for most of it: with the internal
    model alone (``previous_cycle_weight`` 0) 0.421 against 0.587."""
    stamps, y = phantom_at(25.0, 14.0)
    controller, result, wide = run_without_breathing(stamps, y, 14.0)
    exo = controller.params.exosystem
    first = exo.n_harmonics - exo.n_without_breathing  # 7 w_c
    assert controller.active[first : first + 2].all()
    assert not controller.active[first + 2 : exo.n_harmonics].any()
    assert controller.counters['nyquist_margin_switches'] == 1
    assert controller.margins.candidate is not None and not controller.margins.candidate.wide_margin
    fed = int(np.count_nonzero(stamps <= result.stamps_ns[-1]))
    assert controller.counters['heart_samples_used'] == fed
    off, _, narrow = run_without_breathing(stamps, y, 14.0, margin_selection_ratio=0.0)
    assert not off.active[first : exo.n_harmonics].any() and off.counters['nyquist_margin_switches'] == 0
    assert wide.rms_after_mm < 0.46 and 0.44 < narrow.rms_after_mm < 0.5  # 0.587 with the blend dropped
    assert wide.rms_after_mm < 0.95 * narrow.rms_after_mm  # measured 0.92
    _, _, model_alone = run_without_breathing(
        stamps, y, 14.0, margin_selection_ratio=0.0, previous_cycle_weight=0.0
    )
    assert model_alone.rms_after_mm > 0.55 and wide.rms_after_mm < 0.8 * model_alone.rms_after_mm


def test_a_heart_whose_rate_varies_keeps_the_default_model_at_25_hz():
    """video_rate_25hz (beat-to-beat variation 2 %, a sharp beat, 10 s, the true frequencies): the
    wide model runs beside the observer from engagement on but never predicts the samples better
    (at 10 s 0.415 mm RMS one-sample miss against the observer's 0.374), so it never takes over."""
    controller, _, score, _, _ = run('video_rate_25hz', 10.0)
    candidate = controller.margins.candidate
    assert controller.counters['nyquist_margin_switches'] == 0
    assert candidate is not None and candidate.wide_margin
    assert candidate.score.mean_square > controller.observer.score.mean_square  # 0.415 vs 0.374 mm
    assert score.rms_after_mm < 0.42  # measured 0.376


@pytest.mark.parametrize(
    'decay,prior',
    [
        pytest.param(0.5, None, id='d0.5'),
        pytest.param(20.0, None, id='d20'),
        pytest.param(20.0, 1e3, id='d20-prior1e3'),
    ],
)
def test_no_setting_diverges_without_breathing(decay, prior):
    """Up to 30 cardiac harmonics without breathing (26 below 0.8 x Nyquist at 100 Hz, 243 rad/s),
    decay 0.5-20 1/s, on the recorded phantom at 100 Hz (6 s): every torque finite, no safe command,
    no design or internal-model failure, no restart, and the peak error after 4 s below a quarter
    of the POI's extent (measured: peaks 0.81-0.93 mm, extent 7.3 mm)."""
    stamps, y = phantom_at(100.0, 6.0)
    overrides = {
        'observer_decay_rate': decay,
        'observer_initial_decay_rate': decay,
        'n_cardiac_without_breathing': 30,
    }
    if prior is not None:
        overrides['observer_prior_variance'] = prior
    controller, result, score = run_without_breathing(stamps, y, 6.0, **overrides)
    c = controller.counters
    assert int(controller.active.sum()) == 26 + 1  # 26 cardiac harmonics and the drift
    assert np.all(np.isfinite(result.tau)) and result.counters['safe_commands'] == 0
    assert (
        c['internal_model_failures'] == c['observer_design_failures'] == c['observer_design_fallbacks'] == 0
    )
    assert c['observer_resets'] == 0
    span_mm = float(np.linalg.norm(np.ptp(y, axis=0))) * 1e3
    assert np.isfinite(score.rms_after_mm) and score.peak_after_mm < 0.25 * span_mm


def tip_error_near(result, stamps, y, t0, t1):
    """(max, RMS) of |p(theta) - y| over control steps in [t0, t1) s (y interpolated) [mm]."""
    t = result.stamps_ns * 1e-9
    keep = (t >= t0) & (t < t1)
    tip = forward_kinematics_rows(result.theta[keep])
    ref = np.column_stack([np.interp(t[keep], stamps * 1e-9, y[:, i]) for i in range(3)])
    e = np.linalg.norm(tip - ref, axis=1) * 1e3
    return float(e.max()), float(np.sqrt(np.mean(e**2)))


def test_one_sample_15_mm_off_is_skipped_as_an_outlier():
    """The recorded phantom at 25 Hz with one sample 15 mm off at 6 s (beyond max_innovation 10
    mm): skipped (counted), neither the observer nor the POI follower uses it, nothing restarts or
    disengages, and the tip stays with the heart: over 5.9-7.5 s at most 1.03 mm off (measured;
    1.01 without the bad sample; before outliers were skipped the observer restarted twice, from
    the bad sample and from the next, and the tip went 23.5 mm off)."""
    stamps, y = phantom_at(25.0, 8.0)
    bad = y.copy()
    bad[int(np.searchsorted(stamps, 6_000_000_000))] += np.array([0.015, 0.0, 0.0])
    controller, result, _ = run_without_breathing(stamps, bad, 8.0)
    c = controller.counters
    assert c['outlier_samples'] == 1 and c['observer_resets'] == 0 and c['disengagements'] == 0
    assert c['engagements'] == 1 and c['heart_samples_used'] == int(np.count_nonzero(stamps < 8e9)) - 1
    _, clean, _ = run_without_breathing(stamps, y, 8.0)
    peak, _ = tip_error_near(result, stamps, y, 5.9, 7.5)
    clean_peak, _ = tip_error_near(clean, stamps, y, 5.9, 7.5)
    assert peak < 1.5 and peak < 1.1 * clean_peak


def test_a_lasting_jump_restarts_disengages_and_engages_again():
    """The same heart displaced by 15 mm from 6 s on (the POI really moved): the first displaced
    sample is skipped as an outlier, the second restarts the observer from it (counted), the
    regulator follows the POI again (the other model's observer dropped) and the estimate at 7 s
    engages it again, with the replayed Kalman start; every torque finite, and over 8.5-10 s the
    tip is back at its accuracy on the displaced heart (measured 0.386 mm RMS, 0.384 on the
    undisplaced one)."""
    stamps, y = phantom_at(25.0, 10.0)
    moved = y.copy()
    moved[stamps >= 6_000_000_000] += np.array([0.015, 0.0, 0.0])
    controller, result, _ = run_without_breathing(stamps, moved, 10.0)
    c = controller.counters
    assert c['outlier_samples'] == 1 and c['observer_resets'] == 1 and c['disengagements'] == 1
    assert c['engagements'] == 2 and controller.margins.candidate is not None
    assert np.all(np.isfinite(result.tau)) and c['internal_model_failures'] == 0
    _, clean, _ = run_without_breathing(stamps, y, 10.0)
    _, late = tip_error_near(result, stamps, moved, 8.5, 10.0)
    _, clean_late = tip_error_near(clean, stamps, y, 8.5, 10.0)
    assert late < 0.5 and late < 1.1 * clean_late
