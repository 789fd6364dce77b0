"""What real hearts do, against analytic expectations: heart-rate variability, breath-to-breath
period and depth variation, a sharp systole, ectopic beats, apnoea and pauses, sensor rates,
outliers, trends; and the realistic scenarios of config/scenarios/."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.special import jv
import yaml

from heart_motion_pkg.core.rhythm import Rhythm, cycle_train, track
from heart_motion_pkg.core.synthesizer import rhythm_tracks, scenario_from_dict, synthesize
from heart_motion_pkg.scenario_file import load_scenario

SCENARIOS = Path(__file__).resolve().parents[3] / 'config' / 'scenarios'
TWO_PI = 2.0 * math.pi


def scenario(duration=20.0, rate=100.0, respiratory=None, cardiac=None, **extra) -> dict:
    """A scenario mapping: one cardiac harmonic, optional breathing, no noise unless given."""
    s = {
        'name': 'test',
        'duration_s': duration,
        'sample_rate_hz': rate,
        'noise_std_m': 0.0,
        'seed': 11,
        'respiratory': 'none' if respiratory is None else respiratory,
        'cardiac': cardiac or {'rate_rad_s': TWO_PI, 'amplitudes_m': [[1e-3, 2e-3, 1.5e-3]]},
    }
    s.update(extra)
    return {'scenario': s}


def rng(i):
    return np.random.default_rng(i)


def spectrum(t, y):
    """(omega [rad/s], Hann-windowed amplitude) of a uniformly sampled series (mean removed)."""
    w = np.hanning(t.size)
    amp = 2.0 * np.abs(np.fft.rfft((y - y.mean()) * w)) / w.sum()
    return TWO_PI * np.fft.rfftfreq(t.size, t[1] - t[0]), amp


# -- heart-rate variability ------------------------------------------------------------------
@pytest.mark.parametrize(('sigma', 'rho'), [(0.04, 0.0), (0.03, 0.6)])
def test_heart_rate_variability_has_the_configured_std_and_correlation(sigma, rho):
    """600 beats at 60 bpm: std of T_k / T_0 - 1 within 10 % of sigma (3.4 standard errors of a
    sample std), mean within 3 sigma / sqrt(N), lag-1 autocorrelation within 0.1 of rho."""
    d = scenario(duration=600.0, rate=50.0)
    d['scenario']['cardiac'] |= {'period_variability': sigma, 'variability_correlation': rho}
    sc = scenario_from_dict(d)
    m = synthesize(sc)
    _, card = rhythm_tracks(sc, m.stamps_ns * 1e-9)
    lengths = card.cycles.cycle_lengths_s[:-1]  # the last cycle runs past the end
    ratio = lengths / 1.0 - 1.0
    assert lengths.size >= 590
    assert abs(ratio.std() / sigma - 1.0) < 0.10, ratio.std()
    assert abs(ratio.mean()) < 3 * sigma / math.sqrt(lengths.size)
    lag1 = np.corrcoef(ratio[1:], ratio[:-1])[0, 1]
    assert abs(lag1 - rho) < 0.1, lag1
    # /heart/frequencies_truth: w_c = 2 pi / T_k within beat k, w_r = 0 (no breathing).
    t = m.stamps_ns * 1e-9
    k = np.searchsorted(card.cycles.starts_s, t, side='right') - 1
    np.testing.assert_allclose(m.frequencies[:, 1], TWO_PI / card.cycles.lengths_s[k], rtol=1e-12)
    assert np.all(m.frequencies[:, 0] == 0.0)
    # The motion follows that phase: truth = A sin(phi_c + psi) exactly (least squares residual ~ 0).
    basis = np.column_stack([np.sin(card.phase), np.cos(card.phase)])
    coeffs, *_ = np.linalg.lstsq(basis, m.truth_positions, rcond=None)
    np.testing.assert_allclose(basis @ coeffs, m.truth_positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(*coeffs), [1e-3, 2e-3, 1.5e-3], rtol=1e-9)


def test_each_cycle_holds_exactly_one_period():
    r = Rhythm(7.0, 0.2, 20.0, period_variability=0.05, sharpness=0.4, premature_at_s=(3.0,))
    train = cycle_train(r, 15.0, rng(1), rng(2))
    tr = track(r, train.starts_s, 15.0, rng(1), rng(2))
    np.testing.assert_allclose(tr.phase, TWO_PI * np.arange(train.starts_s.size), rtol=0, atol=1e-9)
    assert train.starts_s[0] == 0.0
    np.testing.assert_allclose(np.diff(train.starts_s), train.lengths_s[:-1], rtol=1e-12)


# -- sharp systole -----------------------------------------------------------------------------
def test_sharp_systole_is_the_documented_phase_warp_with_bessel_harmonics():
    """phi = w t + b sin(w t) at a constant rate; one harmonic A sin(phi + psi) then holds harmonic
    m with the Jacobi-Anger amplitude |J_{m-1}(b) e^{i psi} + (-1)^m J_{m+1}(b) e^{-i psi}| A and an
    offset -J_1(b) sin(psi) A."""
    b, w = 0.35, TWO_PI * 1.25
    d = scenario(duration=16.0, rate=200.0)
    d['scenario']['cardiac'] = {'rate_rad_s': w, 'sharpness': b, 'amplitudes_m': [[1e-3, 2e-3, 1.5e-3]]}
    sc = scenario_from_dict(d)
    m = synthesize(sc)
    t = m.stamps_ns * 1e-9
    psi = np.random.default_rng(sc.seed).uniform(0.0, TWO_PI, size=(1, 3))[0]
    expected = np.sin((w * t + b * np.sin(w * t))[:, None] + psi[None, :]) * np.array([1e-3, 2e-3, 1.5e-3])
    np.testing.assert_allclose(m.truth_positions, expected, rtol=0, atol=1e-12)
    # Phase speed (1 + b) x mean at the start of each beat, (1 - b) at mid beat.
    _, card = rhythm_tracks(sc, np.array([1.6 - 1e-6, 1.6 + 1e-6, 2.0 - 1e-6, 2.0 + 1e-6]))
    assert abs((card.phase[1] - card.phase[0]) / 2e-6 / (w * (1 + b)) - 1) < 1e-6  # t = 1.6 s: beat 2 starts
    assert abs((card.phase[3] - card.phase[2]) / 2e-6 / (w * (1 - b)) - 1) < 1e-6  # mid beat
    # Harmonics by least squares over 20 whole beats.
    A = np.column_stack([f(h * w * t) for h in range(1, 12) for f in (np.sin, np.cos)] + [np.ones_like(t)])
    coeffs, *_ = np.linalg.lstsq(A, m.truth_positions, rcond=None)
    np.testing.assert_allclose(
        coeffs[-1], -jv(1, b) * np.sin(psi) * [1e-3, 2e-3, 1.5e-3], atol=1e-12
    )  # n = -1
    for h in range(1, 5):
        fitted = np.hypot(coeffs[2 * h - 2], coeffs[2 * h - 1])
        analytic = np.abs(jv(h - 1, b) * np.exp(1j * psi) + (-1) ** h * jv(h + 1, b) * np.exp(-1j * psi))
        np.testing.assert_allclose(fitted, analytic * [1e-3, 2e-3, 1.5e-3], rtol=1e-6, atol=1e-12)
    assert np.all(np.hypot(coeffs[2], coeffs[3]) > 0.15e-3)  # a real second harmonic (J_1(0.35) = 0.17)


# -- ectopic beats -----------------------------------------------------------------------------
def test_an_ectopic_beat_shortens_exactly_one_interval_and_the_pause_compensates():
    w = TWO_PI * 1.2
    T = 1.0 / 1.2
    d = scenario(duration=12.0, rate=100.0)
    d['scenario']['cardiac'] = {
        'rate_rad_s': w,
        'premature_at_s': [5.1],
        'prematurity': 0.6,
        'amplitudes_m': [[1e-3, 1e-3, 1e-3]],
    }
    sc = scenario_from_dict(d)
    m = synthesize(sc)
    _, card = rhythm_tracks(sc, m.stamps_ns * 1e-9)
    lengths = card.cycles.cycle_lengths_s
    short = np.flatnonzero(lengths < 0.99 * T)
    assert short.tolist() == [7]  # first beat starting at or after 5.1 s: 7 T = 5.83 s
    assert card.cycles.premature.tolist().count(True) == 1 and card.cycles.premature[7]
    np.testing.assert_allclose(lengths[7], 0.6 * T, rtol=1e-12)
    np.testing.assert_allclose(lengths[8], 1.4 * T, rtol=1e-12)  # full compensatory pause
    others = np.delete(lengths, [7, 8])
    np.testing.assert_allclose(others, T, rtol=1e-12)
    np.testing.assert_allclose(card.cycles.starts_s[9:], T * np.arange(9, lengths.size), rtol=1e-12)
    # The truth rate is w / 0.6 for the premature beat's samples and w / 1.4 for the pause.
    fast = np.flatnonzero(m.frequencies[:, 1] > 1.01 * w)
    assert abs(fast.size / 100.0 - 0.6 * T) <= 0.011
    np.testing.assert_allclose(m.frequencies[fast, 1], w / 0.6, rtol=1e-12)


# -- breathing: variation, apnoea, pauses ------------------------------------------------------
def test_breath_to_breath_period_and_depth_variation():
    r = Rhythm(TWO_PI / 4.0, period_variability=0.1, depth_variability=0.15)
    train = cycle_train(r, 2400.0, rng(5), rng(6))
    ratio = train.cycle_lengths_s * r.rate_rad_s / TWO_PI - 1.0
    assert ratio.size >= 590
    assert abs(ratio.std() / 0.1 - 1.0) < 0.1 and abs(ratio.mean()) < 3 * 0.1 / math.sqrt(ratio.size)
    assert abs(train.depth.std() / 0.15 - 1.0) < 0.1 and abs(train.depth.mean() - 1.0) < 0.02
    # Depth is continuous and C1 across breath boundaries (smoothstep blend).
    edges = train.starts_s[1:50]
    h = 1e-6
    tr = track(r, np.concatenate([edges - h, edges, edges + h]), 2400.0, rng(5), rng(6))
    left, mid, right = np.split(tr.depth, 3)
    np.testing.assert_allclose(left, mid, atol=1e-9)
    np.testing.assert_allclose(right, mid, atol=1e-9)
    np.testing.assert_allclose(mid, train.depth[1:50], rtol=1e-12)
    # The respiratory motion carries that depth: truth = D_r(t) A sin(phi_r + psi).
    d = scenario(
        duration=60.0,
        rate=50.0,
        respiratory={
            'rate_rad_s': TWO_PI / 4.0,
            'period_variability': 0.1,
            'depth_variability': 0.15,
            'amplitudes_m': [[1e-3, 4e-3, 2e-3]],
        },
        cardiac={'rate_rad_s': 8.0, 'amplitudes_m': [[0.0, 0.0, 0.0]]},
    )
    sc = scenario_from_dict(d)
    m = synthesize(sc)
    resp, _ = rhythm_tracks(sc, m.stamps_ns * 1e-9)
    psi = np.random.default_rng(sc.seed).uniform(0.0, TWO_PI, size=(2, 3))[0]
    expected = np.sin(resp.phase[:, None] + psi[None, :]) * (
        resp.depth[:, None] * np.array([[1e-3, 4e-3, 2e-3]])
    )
    np.testing.assert_allclose(m.truth_positions, expected, rtol=0, atol=1e-15)


def test_apnoea_has_no_energy_below_3_rad_s_and_w_r_is_zero():
    d = scenario(duration=20.0, rate=100.0)
    d['scenario']['cardiac'] = {
        'rate_rad_s': 7.5,
        'period_variability': 0.04,
        'sharpness': 0.3,
        'amplitudes_m': [[1e-3, 2e-3, 1.5e-3], [5e-4, 1e-3, 7e-4]],
    }
    m = synthesize(scenario_from_dict(d))
    assert np.all(m.frequencies[:, 0] == 0.0)
    t = m.stamps_ns * 1e-9
    for axis in range(3):
        omega, amp = spectrum(t, m.truth_positions[:, axis])
        assert amp[(omega > 0) & (omega < 3.0)].max() < 0.01 * amp.max()


def test_a_ventilator_pause_stops_breathing_and_reports_w_r_zero():
    """Breaths of 4 s; pause [5, 25] starts at the end of the breath in progress (8 s) for 20 s."""
    d = scenario(
        duration=30.0,
        rate=50.0,
        respiratory={
            'rate_rad_s': TWO_PI / 4.0,
            'pauses_s': [[5.0, 25.0]],
            'amplitudes_m': [[2e-3, 5e-3, 3e-3]],
        },
        cardiac={'rate_rad_s': 8.0, 'amplitudes_m': [[1e-3, 2e-3, 1.5e-3]]},
    )
    sc = scenario_from_dict(d)
    m = synthesize(sc)
    t = m.stamps_ns * 1e-9
    resp, _ = rhythm_tracks(sc, t)
    paused = (t >= 8.0) & (t < 28.0)
    assert np.all(m.frequencies[paused, 0] == 0.0)
    np.testing.assert_allclose(m.frequencies[~paused, 0], TWO_PI / 4.0, rtol=1e-12)
    assert np.all(resp.phase[paused] == resp.phase[paused][0]) and resp.phase[paused][0] == pytest.approx(
        2 * TWO_PI
    )
    omega, amp = spectrum(t[paused], m.truth_positions[paused, 1])
    assert amp[(omega > 0) & (omega < 3.0)].max() < 0.01 * amp.max()
    omega, amp = spectrum(t[t < 8.0], m.truth_positions[t < 8.0, 1])
    assert amp[(omega > 0) & (omega < 3.0)].max() > 0.5 * amp.max()  # breathing before the pause


# -- sensor rates, outliers, trend --------------------------------------------------------------
def test_the_motion_does_not_depend_on_the_sensor_rate():
    base = scenario(duration=10.0, rate=25.0)
    base['scenario']['respiratory'] = {
        'rate_rad_s': 1.3,
        'period_variability': 0.08,
        'depth_variability': 0.1,
        'amplitudes_m': [[2e-3, 4e-3, 3e-3]],
    }
    base['scenario']['cardiac'] |= {'rate_rad_s': 8.0, 'period_variability': 0.03, 'sharpness': 0.25}
    at_seconds = []
    for fs in (25.0, 30.0, 60.0, 100.0, 257.0, 500.0):
        d = copy.deepcopy(base)
        d['scenario']['sample_rate_hz'] = fs
        m = synthesize(scenario_from_dict(d))
        assert m.stamps_ns.size == int(10 * fs) + 1 and m.stamps_ns[-1] == 10_000_000_000
        whole = np.flatnonzero(m.stamps_ns % 1_000_000_000 == 0)
        assert whole.size == 11
        at_seconds.append((m.truth_positions[whole], m.frequencies[whole]))
    for truth, freqs in at_seconds[1:]:
        np.testing.assert_allclose(truth, at_seconds[0][0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(freqs, at_seconds[0][1], rtol=1e-12)


def test_sparse_outliers_of_the_configured_magnitude():
    d = scenario(duration=200.0, rate=100.0, outliers={'fraction': 0.01, 'magnitude_m': 1e-3})
    m = synthesize(scenario_from_dict(d))
    assert int(m.outlier_samples.sum()) == round(0.01 * 20001) == 200
    # Spread over the recording, not clustered: about a tenth of them in each tenth.
    counts = np.bincount(np.flatnonzero(m.outlier_samples) * 10 // 20001, minlength=10)
    assert counts.min() >= 20 - 4 * math.sqrt(20) and counts.max() <= 20 + 4 * math.sqrt(20)
    jump = np.linalg.norm(m.positions - m.truth_positions, axis=1)
    np.testing.assert_allclose(jump[m.outlier_samples], 1e-3, rtol=1e-9)
    assert np.all(jump[~m.outlier_samples] == 0.0)
    clean = synthesize(scenario_from_dict(scenario(duration=200.0, rate=100.0)))
    np.testing.assert_array_equal(clean.truth_positions, m.truth_positions)  # truth unaffected


def test_trend_is_integrated_exactly():
    r = Rhythm(2.0, 0.1, 10.0, 0.3, trend_rad_s2=0.01)
    t = np.linspace(0.0, 30.0, 301)
    h = 1e-5
    np.testing.assert_allclose((r.phase(t + h) - r.phase(t - h)) / (2 * h), r.rate(t), rtol=0, atol=1e-7)
    np.testing.assert_allclose(r.rate(t) - Rhythm(2.0, 0.1, 10.0, 0.3).rate(t), 0.01 * t, atol=1e-12)


# -- validation --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ('block', 'extra', 'message'),
    [
        ('cardiac', {'period_variability': 0.5}, r'cardiac\.period_variability must be in \[0, 0\.3\]'),
        ('cardiac', {'sharpness': 1.0}, r'cardiac\.sharpness'),
        ('cardiac', {'prematurity': 1.2}, r'cardiac\.prematurity'),
        ('cardiac', {'premature_at_s': [3.0, 1.0]}, r'cardiac\.premature_at_s'),
        ('cardiac', {'pauses_s': [[5.0, 3.0]]}, r'cardiac\.pauses_s\[0\]'),
        ('cardiac', {'pauses_s': [5.0]}, r'cardiac\.pauses_s must be a list'),
        ('cardiac', {'variability_correlation': 1.0}, 'variability_correlation'),
        ('cardiac', {'trend_rad_s2': -1.0}, r'trend_rad_s2 = -1\.0 takes the rate'),
        ('cardiac', {'beat_shape': 1.0}, r"cardiac: unknown keys \['beat_shape'\]"),
        ('cardiac', {'sharpness': 'high'}, r'cardiac\.sharpness must be a number'),
    ],
)
def test_bad_variation_settings_name_the_field(block, extra, message):
    d = scenario()
    d['scenario'][block] |= extra
    with pytest.raises(ValueError, match=message):
        scenario_from_dict(d, 'bad.yaml')


def test_bad_breathing_and_outlier_settings_name_the_field():
    d = scenario(coupled={'plus_amplitudes_m': [[1e-4, 1e-4, 1e-4]]})
    with pytest.raises(ValueError, match='no breathing'):
        scenario_from_dict(d)
    d = scenario()
    del d['scenario']['respiratory']
    with pytest.raises(ValueError, match='respiratory: none'):
        scenario_from_dict(d)
    for outliers, message in (
        ({'fraction': 0.5, 'magnitude_m': 1e-3}, r'outliers\.fraction'),
        ({'fraction': 0.01}, 'exactly fraction and magnitude_m'),
        ({'fraction': 0.01, 'magnitude_m': -1.0}, r'outliers\.magnitude_m'),
    ):
        with pytest.raises(ValueError, match=message):
            scenario_from_dict(scenario(outliers=outliers))
    # A sharp, variable heart needs its fastest instantaneous harmonic below Nyquist.
    d = scenario(rate=25.0)
    d['scenario']['cardiac'] = {
        'rate_rad_s': 9.0,
        'sharpness': 0.4,
        'period_variability': 0.05,
        'amplitudes_m': [[1e-3, 1e-3, 1e-3]] * 6,  # 6 x 9 = 54 < 78.5 rad/s, but 6 x 9 x 1.4 / 0.85 > 78.5
    }
    with pytest.raises(ValueError, match='Nyquist'):
        scenario_from_dict(d)


# -- the realistic scenarios --------------------------------------------------------------------
SUITE = {  # name: (rate [Hz], duration [s], bpm range, breaths/min range or None (apnoea from t_a))
    'human_rest': (100.0, 20.0, (60, 80), (12, 16)),
    'pig_ventilated': (60.0, 20.0, (100, 130), (12, 20)),
    'tachycardia': (500.0, 10.0, (150, 180), (16, 24)),
    'apnoea': (30.0, 20.0, (90, 110), (16, 20)),
    'video_rate_25hz': (25.0, 20.0, (70, 90), (10, 14)),
}


@pytest.mark.parametrize('name', sorted(SUITE))
def test_realistic_scenarios_have_their_documented_rates(name):
    rate, duration, bpm, breaths = SUITE[name]
    sc = load_scenario(SCENARIOS / f'{name}.yaml')
    assert sc.name == name and sc.sample_rate_hz == rate and sc.duration_s == duration
    m = synthesize(sc)
    w_r, w_c = m.frequencies.T
    assert bpm[0] <= np.mean(w_c) * 60 / TWO_PI <= bpm[1]
    breathing = w_r > 0
    assert breaths[0] <= np.mean(w_r[breathing]) * 60 / TWO_PI <= breaths[1]
    if name == 'apnoea':
        t = m.stamps_ns * 1e-9
        assert np.all(w_r[t > 7.0] == 0.0) and np.all(w_r[t < 5.0] > 0.0)
    ptp_mm = np.ptp(m.truth_positions, axis=0) * 1e3
    assert 5.0 <= ptp_mm.max() <= 16.0, ptp_mm
    assert yaml.safe_load((SCENARIOS / f'{name}.yaml').read_text())['scenario']['name'] == name
