"""Frequency estimator (eq. 5) against the benchmark bag's truth in both modes, against exact
eq. (2) signals, and its gating, statuses, determinism and input validation (no rclpy)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.core.frequency_estimator_params import FrequencyEstimatorParams, preset_params
from heart_motion_pkg.core.frequency_fits import FitModel, varpro_fit
from heart_motion_pkg.core.heart_model import HeartModelParams, fourier_series
from heart_motion_pkg.core.spectral_start import spectral_candidates
from heart_motion_pkg.core.synthesizer import sample_stamps_ns, scenario_from_dict, synthesize
from heart_motion_pkg.heart_bag import read_heart_bag

WORKSPACE = Path(__file__).resolve().parents[3]
BENCHMARK_BAG = WORKSPACE / 'bags' / 'benchmark_heart'
SCENARIOS = WORKSPACE / 'config' / 'scenarios'
S = 1_000_000_000
#: Issue 2 targets for the default mode (RMS over cycles after the first window).
W_R_RMS_TARGET = 0.05
W_C_RMS_TARGET = 0.02
#: What the tests guard: the measured RMS errors [rad/s] times about 1.5, so a 2x regression fails
#: (benchmark bag, default mode: w_r 0.0107, w_c 0.0078 measured; printed by
#: benchmarks/bench_frequency_estimator.py).
W_R_RMS_BAR = 0.016
W_C_RMS_BAR = 0.012


#: varpro: w_r is first claimed from two breaths: 2 x 2.93 s on the benchmark -> t_b = 6 s.
FIRST_CLAIM_S = 6


def run(stamps, positions, truth, params, first_cycle=None):
    """Estimates at every boundary n * 1 s and their errors against the truth at t_b (from
    ``first_cycle``: paper mode ceil(window_s), varpro the first claim of w_r)."""
    est = FrequencyEstimator(params)
    est.add_samples(stamps, positions)
    n_cycles = int(stamps[-1] // S)
    estimates = [est.estimate(n * S) for n in range(1, n_cycles + 1)]
    default = int(math.ceil(params.window_s)) if params.mode == 'paper' else FIRST_CLAIM_S
    first = first_cycle if first_cycle is not None else default
    scored = [e for e in estimates if e.stamp_ns >= first * S]
    idx = [int(np.searchsorted(stamps, e.stamp_ns)) for e in scored]
    err_r = np.array([e.w_r for e in scored]) - truth[idx, 0]
    err_c = np.array([e.w_c for e in scored]) - truth[idx, 1]
    return estimates, err_r, err_c


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


@pytest.fixture(scope='module')
def benchmark():
    rec = read_heart_bag(BENCHMARK_BAG)
    return rec.stamps_ns - rec.stamps_ns[0], rec.positions, rec.truth_frequencies


def test_default_mode_meets_the_issue_targets_on_the_benchmark_bag(benchmark):
    stamps, positions, truth = benchmark
    params = FrequencyEstimatorParams()
    estimates, err_r, err_c = run(stamps, positions, truth, params)
    assert len(estimates) == 30
    assert all(e.status == 'ok' for e in estimates[FIRST_CLAIM_S - 1 :]), [e.status for e in estimates]
    assert rms(err_r) <= min(W_R_RMS_BAR, W_R_RMS_TARGET), err_r
    assert rms(err_c) <= min(W_C_RMS_BAR, W_C_RMS_TARGET), err_c
    # Issue 9: no worse than the issue-2 figures (0.011 / 0.008 rad/s; measured 0.0104 / 0.0073
    # against the instantaneous truth at t_b, w_c scored from its first fit at 3 s).
    _, _, err_c3 = run(stamps, positions, truth, params, first_cycle=3)
    assert rms(err_r) <= 0.011 and rms(err_c3) <= 0.008, (rms(err_r), rms(err_c3))
    # Before 2 s of data there is no fit and (no initial frequencies given) nothing to publish;
    # w_c is fitted from 2 s (a short window, well determined: std 0.009 rad/s), w_r is not
    # claimed before the window spans two breaths.
    assert estimates[0].status == 'unavailable' and math.isnan(estimates[0].w_c)
    assert all(math.isnan(e.w_r) for e in estimates[:2])
    assert all(e.w_c_status == 'fitted' for e in estimates[1:])
    assert estimates[1].extra['w_c_std'] <= params.short_window_max_w_c_std
    assert all(e.w_r_status == 'unavailable' and math.isnan(e.w_r) for e in estimates[1 : FIRST_CLAIM_S - 1])


def test_a_short_window_claims_w_c_only_when_it_is_well_determined():
    """The first w_c from 2 s of data: tachycardia (HRV 1 %, breathing 5 %) fits it with a standard
    error of 0.032 rad/s and an error of 0.12 rad/s against the rate over those 2 s; the gate
    (``short_window_max_w_c_std`` 0.02) leaves it to the 3 s window, which errs 0.02."""
    rec = read_heart_bag(WORKSPACE / 'bags' / 'tachycardia')
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    truth_2s = float(np.mean(rec.truth_frequencies[(stamps > 0) & (stamps <= 2_000_000_000), 1]))
    truth_3s = float(np.mean(rec.truth_frequencies[(stamps > 0) & (stamps <= 3_000_000_000), 1]))
    outcomes = {}
    for limit in (FrequencyEstimatorParams().short_window_max_w_c_std, 0.05):
        est = FrequencyEstimator(FrequencyEstimatorParams(short_window_max_w_c_std=limit))
        est.add_samples(stamps, rec.positions)
        outcomes[limit] = [est.estimate(k * 1_000_000_000) for k in (1, 2, 3)]
    gated, open_gate = outcomes[0.02], outcomes[0.05]
    assert [e.w_c_status for e in gated] == ['unavailable', 'unavailable', 'fitted']
    assert 0.025 <= gated[1].extra['w_c_std'] <= 0.04  # measured 0.032: fitted, not claimed
    assert abs(gated[2].w_c - truth_3s) <= 0.05, (gated[2].w_c, truth_3s)
    # without the gate the 2 s fit is claimed, 0.12 rad/s off (the 0.05 rad/s target missed)
    assert open_gate[1].w_c_status == 'fitted'
    assert abs(open_gate[1].w_c - truth_2s) >= 0.08, (open_gate[1].w_c, truth_2s)


def test_paper_mode_on_the_benchmark_bag(benchmark):
    """Section IV.A as written: 1 s window, 7 harmonics, zero-coefficient start each cycle.

    Measured here: w_r RMS 0.37 rad/s, w_c RMS 0.155 rad/s (w_r is not identifiable from a third
    of a breathing period). The bounds guard those figures and that varpro is far better.
    """
    stamps, positions, truth = benchmark
    params = preset_params('paper')
    assert (params.window_s, params.n_r, params.n_c, params.n_h) == (1.0, 2, 3, 1)
    assert (params.w_r_init, params.w_c_init) == (2.146, 12.591)
    estimates, err_r, err_c = run(stamps, positions, truth, params, first_cycle=1)
    assert len(err_r) == 30
    assert all(e.status == 'ok' for e in estimates)
    assert 0.2 < rms(err_r) < 0.5
    assert 0.1 < rms(err_c) < 0.2
    _, var_r, var_c = run(stamps, positions, truth, FrequencyEstimatorParams(), first_cycle=FIRST_CLAIM_S)
    assert rms(var_r) < rms(err_r) / 10 and rms(var_c) < rms(err_c) / 5


def exact_signal(w_r, w_c, orders=(2, 3, 1), seconds=6, seed=5):
    rng = np.random.default_rng(seed)
    p = HeartModelParams(*orders)
    stamps = sample_stamps_ns(257 * seconds + 1, 257.0)
    t = stamps * 1e-9
    coeffs = [rng.normal(0, 1e-3, p.n_linear) for _ in range(3)]
    Y = np.column_stack([fourier_series(t, np.concatenate([[w_r, w_c], c]), p) for c in coeffs])
    return stamps, Y


def test_both_modes_recover_an_exact_eq2_signal():
    """Noise-free data from the fitted model itself: varpro exact to 1e-9 once the window spans
    two breaths (t_b >= 6 s at 2.17 rad/s), paper LM to its slow convergence (w_c 1e-6, w_r 5e-3
    rad/s after 200 iterations of eq. 5) from 3 s."""
    w_r, w_c = 2.17, 12.60
    stamps, Y = exact_signal(w_r, w_c, seconds=10)
    for mode, tol_r, tol_c, cycles in (
        ('varpro', 1e-9, 1e-9, range(6, 11)),
        ('paper', 5e-3, 1e-6, range(3, 7)),
    ):
        params = preset_params(mode, n_r=2, n_c=3, n_h=1, start='given', w_r_init=2.146, w_c_init=12.591)
        est = FrequencyEstimator(params)
        est.add_samples(stamps, Y)
        for n in cycles:
            e = est.estimate(n * S)
            assert e.status == 'ok', (mode, n, e)
            assert abs(e.w_r - w_r) < tol_r and abs(e.w_c - w_c) < tol_c, (mode, n, e.w_r, e.w_c)


def test_slow_polynomials_hold_unmodelled_breathing_in_a_cardiac_only_fit():
    """A cardiac-only fit of a heart plus breathing it does not model (3.3 s, 100 Hz, breathing
    2.5x the heart's amplitude at 1.47 rad/s): without the slow polynomials w_c is 0.42 rad/s off
    and its standard error (0.069) above the gate's 0.05 rad/s; with degree 4, measured 0.019 rad/s
    off, standard error 0.0022, residual 75 um (noise 50 um) against 2.4 mm."""
    rng = np.random.default_rng(3)
    t = np.arange(-1.65, 1.65, 0.01)
    w_c = 7.33
    heart = np.sin(w_c * t)[:, None] * [1.0e-3, 1.8e-3, 1.3e-3] + np.sin(2 * w_c * t + 1.0)[:, None] * 6e-4
    breath = np.sin(1.47 * t + 0.4)[:, None] * [1.8e-3, 4.5e-3, 2.8e-3]
    Y = heart + breath + rng.normal(0.0, 5e-5, heart.shape)
    model = FitModel(0, 6, 0)
    plain = varpro_fit(t, Y, (1.0, 7.2), model, (False, True), 30)
    slow = varpro_fit(t, Y, (1.0, 7.2), model, (False, True), 30, slow_degree=4)
    assert abs(plain.w_c - w_c) > 0.02 or plain.w_c_std > 0.05, plain
    assert abs(slow.w_c - w_c) < 0.03 and slow.w_c_std < 0.0035, slow
    assert slow.residual < 0.05 * plain.residual


@pytest.mark.parametrize(
    ('w_r', 'w_c', 'bar_r', 'bar_c'),
    # bars: measured RMS x ~1.5 (issue-9 estimator, measured w_r / w_c after two breaths:
    # 0.0151 / 0.0083, 0.0080 / 0.0067, 0.0217 / 0.0089)
    [(1.6, 9.0, 0.023, 0.013), (3.0, 15.0, 0.012, 0.010), (1.2, 7.0, 0.033, 0.014)],
)
def test_other_rates_are_found_from_the_data(w_r, w_c, bar_r, bar_c):
    """User data with other rates: no initial frequencies, spectral start, adaptive window."""
    d = yaml.safe_load((SCENARIOS / 'benchmark_heart.yaml').read_text())
    d['scenario']['respiratory']['rate_rad_s'] = w_r
    d['scenario']['cardiac']['rate_rad_s'] = w_c
    m = synthesize(scenario_from_dict(d))
    first = int(math.ceil(2 * 2 * math.pi / w_r)) + 1  # two breaths, then the next boundary
    estimates, err_r, err_c = run(
        m.stamps_ns, m.positions, m.frequencies, FrequencyEstimatorParams(), first_cycle=first
    )
    assert all(e.status == 'ok' for e in estimates[first - 1 :]), [e.status for e in estimates]
    assert rms(err_r) <= bar_r and rms(err_c) <= bar_c, (rms(err_r), rms(err_c))


def test_w_r_is_not_claimed_before_two_breaths_and_never_from_a_band_edge():
    """At 1.2 rad/s (5.2 s period) two breaths take 10.5 s: before that w_r is 'unavailable'
    (NaN, never a band edge labelled 'initial') while w_c is published (fitted without a
    breathing model: errors up to 0.104 rad/s measured at 4-7 s, bar 0.15); at 11 s w_r is
    claimed and w_c is within 0.05."""
    d = yaml.safe_load((SCENARIOS / 'benchmark_heart.yaml').read_text())
    d['scenario']['respiratory']['rate_rad_s'] = 1.2
    d['scenario']['cardiac']['rate_rad_s'] = 7.0
    d['scenario']['duration_s'] = 12.0
    m = synthesize(scenario_from_dict(d))
    est = FrequencyEstimator(FrequencyEstimatorParams())
    est.add_samples(m.stamps_ns, m.positions)
    estimates = [est.estimate(n * S) for n in range(1, 12)]
    truth_c = [m.frequencies[np.searchsorted(m.stamps_ns, e.stamp_ns), 1] for e in estimates]
    for e, w_c in zip(estimates[2:9], truth_c[2:9], strict=True):
        assert (e.status, e.w_r_status) == ('unavailable', 'unavailable'), e
        assert e.w_c_status in ('fitted', 'held') and math.isnan(e.w_r)
        assert abs(e.w_c - w_c) < 0.15
    assert estimates[9].status == 'ok' and abs(estimates[9].w_r - 1.2) < 0.1, estimates[9]
    assert abs(estimates[10].w_c - truth_c[10]) < 0.05


def test_a_rejected_frequency_is_held_a_bounded_time_then_searched_again(benchmark):
    """A jump gate too tight for the drifting w_r: w_r is held at most max_held_cycles (2) in a
    row, then searched for again in the data (no freeze, no ratchet) and stays near the truth;
    w_c stays 'fitted' every cycle and meets its target."""
    stamps, positions, truth = benchmark
    params = FrequencyEstimatorParams(max_w_r_jump=1e-6)
    estimates, err_r, err_c = run(stamps, positions, truth, params)
    tracked = estimates[FIRST_CLAIM_S - 1 :]
    statuses = ''.join(e.w_r_status[0] for e in tracked)
    assert 'hhh' not in statuses and 'h' in statuses, statuses
    assert {e.w_c_status for e in tracked} == {'fitted'}
    assert rms(err_c) <= 0.011  # measured 0.0073 rad/s
    assert len({round(e.w_r, 6) for e in tracked if e.w_r_status == 'fitted'}) > 5  # not frozen
    finite = err_r[np.isfinite(err_r)]
    assert rms(finite) <= 0.035, finite  # measured 0.0231 rad/s


def test_initial_guess_is_published_before_the_first_fit():
    params = FrequencyEstimatorParams(start='given', w_r_init=2.0, w_c_init=12.0)
    est = FrequencyEstimator(params)
    stamps, Y = exact_signal(2.17, 12.6, seconds=3)
    est.add_samples(stamps, Y)
    e = est.estimate(1 * S)
    assert (e.status, e.w_r_status, e.w_c_status, e.w_r, e.w_c) == (
        'initial',
        'initial',
        'initial',
        2.0,
        12.0,
    )
    assert math.isnan(e.residual)


def test_only_samples_up_to_the_boundary_are_used_and_chunking_does_not_matter(benchmark):
    stamps, positions, _ = benchmark
    n = int(np.searchsorted(stamps, 6 * S, side='right'))
    whole = FrequencyEstimator(FrequencyEstimatorParams())
    whole.add_samples(stamps, positions)  # includes 24 s of samples after the boundaries
    rng = np.random.default_rng(11)
    cuts = np.sort(rng.choice(np.arange(1, n), size=40, replace=False))
    chunked = FrequencyEstimator(FrequencyEstimatorParams())
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, n], strict=True):
        chunked.add_samples(stamps[a:b], positions[a:b])
    for k in range(1, 7):
        assert whole.estimate(k * S) == chunked.estimate(k * S)


def test_deterministic_across_instances(benchmark):
    stamps, positions, _ = benchmark
    outputs = []
    for _ in range(2):
        est = FrequencyEstimator(FrequencyEstimatorParams())
        est.add_samples(stamps, positions)
        outputs.append([est.estimate(k * S) for k in range(1, 11)])
    assert outputs[0] == outputs[1]


def test_spectral_candidates_ignore_leakage_at_the_band_edge():
    """A strong 3 rad/s breathing leaks into [5, 20]; the cardiac peak at 15 rad/s is still found."""
    t = np.arange(771) / 257.0
    y = 5e-3 * np.sin(3.0 * t) + 1e-3 * np.sin(15.0 * t + 0.3)
    Y = np.column_stack([y, 0.5 * y, 0.2 * y])
    assert abs(spectral_candidates(t, Y, (5.0, 20.0), 1)[0] - 15.0) < 0.2


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        (dict(mode='fast'), 'mode'),
        (dict(window_s=-1.0), 'window_s'),
        (dict(window_s=2.0, min_window_s=3.0), 'min_window_s'),
        (dict(w_r_band=(4.0, 1.0)), 'w_r_band'),
        (dict(w_c_init=50.0), 'w_c_init'),
        (dict(n_c=2, n_h=3), 'n_h'),
        (dict(max_iterations=0), 'max_iterations'),
        (dict(max_w_c_std=float('nan')), 'max_w_c_std'),
    ],
)
def test_bad_parameters_are_rejected_naming_the_field(kwargs, message):
    with pytest.raises(ValueError, match=message):
        FrequencyEstimatorParams(**kwargs)


def test_bad_samples_and_boundaries_are_rejected():
    est = FrequencyEstimator()
    with pytest.raises(ValueError, match='non-finite'):
        est.add_samples(np.array([0, 1]), np.array([[0.0, 0.0, 0.0], [math.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError, match='strictly increasing'):
        est.add_samples(np.array([5, 5]), np.zeros((2, 3)))
    est.add_samples(np.array([10]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match='strictly increasing'):
        est.add_samples(np.array([10]), np.zeros((1, 3)))
    est.estimate(2 * S)
    with pytest.raises(ValueError, match='precedes'):
        est.estimate(1 * S)


def weak_slow_breathing(scale: float):
    """human_rest with breathing at the band's lower edge (w_r = 0.6 rad/s, a 10.5 s breath) and
    its respiratory amplitudes x ``scale``: a heart that breathes, weakly and slowly (24 s)."""
    d = yaml.safe_load((SCENARIOS / 'human_rest.yaml').read_text())
    resp = d['scenario']['respiratory']
    resp['rate_rad_s'] = 0.6
    resp['amplitudes_m'] = [[a * scale for a in row] for row in resp['amplitudes_m']]
    d['scenario']['duration_s'] = 24.0
    return synthesize(scenario_from_dict(d))


@pytest.mark.parametrize('scale', [0.15, 0.3])
def test_weak_slow_breathing_is_never_reported_absent(scale):
    """'absent' is said only of a heart without breathing: over the default 8 s window the weak
    slow breath keeps its slow share above 5 % (w_r stays 'unavailable': two such breaths take
    21 s), while a 4 s window -- 0.4 of a breath -- reports it absent (measured: x 0.15 from
    4 s to the end, x 0.3 at one boundary), which is why the window is 8 s
    (docs/architecture.md, "A shorter absence window")."""
    m = weak_slow_breathing(scale)

    def statuses(params):
        est = FrequencyEstimator(params)
        est.add_samples(m.stamps_ns, m.positions)
        return [est.estimate(n * S).w_r_status for n in range(1, 24)]

    default = statuses(FrequencyEstimatorParams())
    assert 'absent' not in default, default
    assert 'absent' in statuses(FrequencyEstimatorParams(absence_window_s=4.0))
