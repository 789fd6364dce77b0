"""The default (varpro) estimator on the realistic suite's bags and the recorded phantom, from
auto-initialisation (issue 9), without rclpy.

References: the truth averaged over each frequency's fit window with the fit's weights (the mean
phase speed of the data the fit saw; the instantaneous truth 2 pi / current beat is not causal);
w_c is scored on the cycles whose window holds no beat 15 % off its median (ectopic beats are
outside what a once-per-cycle rate can follow: see benchmarks/bench_frequency_estimator.py for
all cycles). Bars sit near the values measured with benchmarks/bench_frequency_estimator.py;
where a bar exceeds the issue's target (w_c 0.05, w_r 0.1 rad/s) the target is missed and the
bar only guards the measured figure.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.core.frequency_estimator_params import FrequencyEstimatorParams
from heart_motion_pkg.core.frequency_fits import FitModel, varpro_fit
from heart_motion_pkg.core.spectral_start import fundamental
from heart_motion_pkg.heart_bag import read_heart_bag

BAGS = Path(__file__).resolve().parents[3] / 'bags'
S = 1_000_000_000
PARAMS = FrequencyEstimatorParams()
#: bag: (w_c bar, measured), (w_r bar, measured) [rad/s RMS, window reference]
BARS = {
    'benchmark_heart': ((0.0065, 0.0041), (0.008, 0.0049)),
    'human_rest': ((0.075, 0.0495), (0.075, 0.0490)),
    'pig_ventilated': (
        (0.045, 0.0349),
        (0.0025, 0.0014),
    ),  # w_c 0.0198 until its first fit came at 2 s (-0.125 off)
    'tachycardia': ((0.025, 0.0148), (0.1, 0.0653)),
    'video_rate_25hz': ((0.05, 0.0400), (0.055, 0.0343)),  # 0.0414 until its first w_c came at 3 s
    'apnoea': ((0.05, 0.0373), None),  # 0.0386 until its first w_c came at 3 s
}


def estimates_of(name):
    rec = read_heart_bag(BAGS / name)
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    est = FrequencyEstimator(PARAMS)
    est.add_samples(stamps, rec.positions)
    return rec, stamps, [est.estimate(n * S) for n in range(1, int(stamps[-1] // S) + 1)]


def mean_truth(stamps, column, end_ns, length_s, power):
    m = (stamps >= end_ns - int(round(length_s * S)) - 1) & (stamps <= end_ns)
    t = stamps[m]
    w = ((t - t[0]) / max(t[-1] - t[0], 1)) ** power
    return float(w @ column[m] / w.sum()), column[m]


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope='module', params=sorted(BARS))
def scored(request):
    name = request.param
    rec, stamps, est = estimates_of(name)
    return name, rec, stamps, est


def test_suite_frequencies_after_the_first_window_against_the_window_truth(scored):
    name, rec, stamps, est = scored
    truth = rec.truth_frequencies
    first_c = next(i for i, e in enumerate(est) if e.w_c_status == 'fitted')
    err_c, err_r = [], []
    for e in est[first_c:]:
        assert math.isfinite(e.w_c) and e.w_c > 0.0, e  # never lost once found
        ref_c, beats = mean_truth(stamps, truth[:, 1], e.stamp_ns, e.extra['window_s'], 0.0)
        if np.max(np.abs(beats / np.median(beats) - 1.0)) <= 0.15:
            err_c.append(e.w_c - ref_c)
        if e.breathing:
            power = PARAMS.recent_weight_power if 'weight_centroid_s' in e.extra else 0.0
            ref_r, _ = mean_truth(stamps, truth[:, 0], e.stamp_ns, e.extra['w_r_window_s'], power)
            if ref_r > 0.0:
                err_r.append(e.w_r - ref_r)
    (bar_c, _), bars_r = BARS[name]
    assert len(err_c) >= 0.4 * (len(est) - first_c)  # tachycardia: 4 of 8 windows hold the ectopic pair
    assert rms(err_c) <= bar_c, (name, rms(err_c))
    if bars_r is not None:
        first_r = next(i for i, e in enumerate(est) if e.w_r_status == 'fitted')
        assert len(err_r) >= 0.8 * (len(est) - first_r), name
        assert rms(err_r) <= bars_r[0], (name, rms(err_r))


def test_w_c_is_not_held_while_breathing_is_still_unclaimed():
    """Before w_r is claimed the w_c fit holds the breathing in slow polynomials: on human_rest
    its first fit comes at 3 s (at 5 s when the unmodelled breathing inflated its standard error
    past the gate) and no cycle before the claim is held (two were, 0.14-0.16 rad/s off)."""
    rec, stamps, est = estimates_of('human_rest')
    first_c = next(i for i, e in enumerate(est) if e.w_c_status == 'fitted')
    first_r = next(i for i, e in enumerate(est) if e.w_r_status == 'fitted')
    assert est[first_c].stamp <= 3.0
    assert all(e.w_c_status == 'fitted' for e in est[first_c:first_r]), [e.w_c_status for e in est]
    truth = rec.truth_frequencies[:, 1]
    err = [
        e.w_c - mean_truth(stamps, truth, e.stamp_ns, e.extra['window_s'], 0.0)[0]
        for e in est[first_c:first_r]
    ]
    assert rms(err) <= 0.055, err  # measured 0.037 rad/s over 3-8 s


def test_no_band_edge_and_no_initial_without_configured_frequencies(scored):
    _, _, _, est = scored
    for e in est:
        assert 'initial' not in (e.status, e.w_r_status, e.w_c_status), e
        assert e.w_r not in PARAMS.w_r_band and e.w_c not in PARAMS.w_c_band, e
        if e.w_r_status == 'absent':
            assert e.w_r == 0.0 and e.usable == (e.w_c_status in ('fitted', 'held'))
            assert not e.breathing


def test_w_r_claimed_only_once_the_window_spans_two_breaths(scored):
    name, rec, _, est = scored
    first = next((e for e in est if e.w_r_status == 'fitted'), None)
    assert first is not None, name
    assert first.extra['w_r_window_s'] * first.w_r / (2 * math.pi) >= 2.0 * 0.98
    assert first.stamp >= 2 * 2 * math.pi / np.max(rec.truth_frequencies[:, 0]) - 1.0


def test_apnoea_reports_absent_within_10_s_of_the_last_breath_and_keeps_it():
    rec, stamps, est = estimates_of('apnoea')
    t_stop = stamps[np.flatnonzero(rec.truth_frequencies[:, 0] == 0.0)[0]] * 1e-9
    absent = [e for e in est if e.w_r_status == 'absent']
    assert absent, [e.w_r_status for e in est]
    # measured: first absent at 14 s, 7.3 s after breathing stops at 6.67 s
    assert absent[0].stamp - t_stop <= 10.0
    assert absent[0].stamp - t_stop > PARAMS.absence_window_s - 1.0  # not before the window is clear
    later = [e for e in est if e.stamp >= absent[0].stamp]
    assert all(e.w_r_status == 'absent' and e.w_r == 0.0 and e.status == 'ok' for e in later), later
    after = [e for e in est if e.stamp > t_stop + 1.0]
    assert not any(e.w_r_status == 'fitted' for e in after), after
    # the last w_r is held at most max_held_cycles cycles, then no longer published
    assert sum(e.w_r_status == 'held' for e in after) <= PARAMS.max_held_cycles


def phantom_reference(rec) -> float:
    """w_c [rad/s] of the whole recording, offline: harmonic-sum maximum of its spectrum refined by
    a cardiac-only fit of all 30 s (9.3576 rad/s; the autocorrelation peak gives 9.327)."""
    t = (rec.stamps_ns - rec.stamps_ns[0]) * 1e-9
    tc = t - t.mean()
    w0 = fundamental(tc, rec.positions, (5.0, 20.0), 6, 0.8 * math.pi * rec.sample_rate_hz)
    return varpro_fit(tc, rec.positions, (1.0, w0), FitModel(0, 6, 0), (False, True), 50).w_c


@pytest.mark.parametrize('name', ['video_rate_25hz', 'apnoea', 'phantom_heart_p0_25hz'])
def test_a_slow_sensor_gets_its_first_w_c_at_3_s(name):
    """25-30 Hz: the first fit is cardiac-only with the slow polynomial (1 + 2 x 6 + 4 = 17
    coefficients per axis), fitted from 4 x 17 = 68 samples: at 3 s (76 samples at 25 Hz). The
    full model's 29 coefficients asked for 116 samples before it, 4.6 s at 25 Hz: the first w_c
    came at 5 s on the phantom, 4 s on apnoea, and both controllers waited for it."""
    _, _, est = estimates_of(name)
    first = next(e for e in est if math.isfinite(e.w_c))
    assert first.stamp == 3.0 and first.w_c_status == 'fitted'
    assert all(not math.isfinite(e.w_c) for e in est if e.stamp < 3.0)
    assert 68 <= first.extra['n_samples'] < 116


def test_phantom_w_c_near_its_offline_reference_and_w_r_absent():
    rec, _, est = estimates_of('phantom_heart_p0_25hz')
    w_ref = phantom_reference(rec)
    assert abs(w_ref - 9.3576) < 1e-3
    fitted = [e for e in est if math.isfinite(e.w_c)]
    assert fitted[0].stamp == 3.0  # test_a_slow_sensor_gets_its_first_w_c_at_3_s
    err = np.array([e.w_c - w_ref for e in fitted])
    # measured: RMS 0.017, max 0.037 rad/s
    assert rms(err) <= 0.03 and np.max(np.abs(err)) <= 0.06, err
    assert not any(e.breathing for e in est)
    assert all(e.w_r_status == 'absent' and e.status == 'ok' for e in est if e.stamp >= 8.0), [
        (e.stamp, e.w_r_status) for e in est
    ]
