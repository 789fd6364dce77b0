"""Adaptive observer bandwidth (core/adaptive_bandwidth.py, issue 9), no rclpy: the innovation
colour on white, outlier-ridden and smooth sequences; the scaled Riccati recursion against the
steady design it stands for and between its bounds (the regulator with it on a suite bag:
test_regulator_suite.test_accuracy_at_500_hz_tachycardia)."""

import numpy as np
import pytest

from regulator_pkg.core.adaptive_bandwidth import AdaptiveKalman, InnovationColour
from regulator_pkg.core.exosystem import ExosystemParams, harmonic_frequencies
from regulator_pkg.core.observer_design import TransientKalman, kalman_covariance, nyquist_mask

W_R, W_C = 1.1, 5.236
DRIFT_W = 0.05


def colour_of(e, rate=500.0, time_constant=0.05):
    colour = InnovationColour(time_constant)
    ratios = []
    for k, row in enumerate(e):
        colour.add(int(k * 1e9 / rate), row)
        ratios.append(colour.ratio)
    return np.array(ratios)


def test_white_innovations_have_no_colour_smooth_ones_their_power_ratio():
    """At 500 Hz over 0.05 s (25 samples): white noise (0.05 mm, 3 axes) has ratio 0.030 on
    average, at most 0.34 (measured), below the 0.5 at which the default starts to adapt; with
    1 mm outliers on 0.5 % of the samples the same (mean 0.029, max 0.34: blind to them); a smooth
    0.1 mm sine per axis at 16.8 rad/s over that noise gives its power over the noise's, 2.0
    (measured 2.07)."""
    rng = np.random.default_rng(4)
    n, rate = 5000, 500.0
    noise = 5e-5 * rng.standard_normal((n, 3))
    white = colour_of(noise, rate)[50:]
    assert white.mean() < 0.045 and white.max() < 0.45
    spiky = noise.copy()
    hits = rng.choice(n, n // 200, replace=False)
    spiky[hits] += 1e-3 * rng.choice([-1.0, 1.0], (hits.size, 3)) / np.sqrt(3.0)
    outliers = colour_of(spiky, rate)[50:]
    assert outliers.mean() < 0.045 and outliers.max() < 0.45
    t = np.arange(n) / rate
    smooth = 1e-4 * np.column_stack([np.sin(16.8 * t + phase) for phase in (0.0, 1.0, 2.0)])
    ratio = colour_of(noise + smooth, rate)[500:]
    assert abs(np.mean(ratio) - 2.0) < 0.15


def scaled_design(orders=(4, 6, 3), interval=1 / 250, drift=20.0):
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(*orders))
    omegas = np.append(omegas[nyquist_mask(omegas, interval, 0.8)], DRIFT_W)
    return omegas, interval, drift


def test_scale_one_is_the_kalman_start():
    """At scale 1 the adaptive recursion is the Kalman start's, bit for bit."""
    omegas, interval, drift = scaled_design()
    p0 = np.full(2 * omegas.size + 1, 100.0)
    plain = TransientKalman(omegas, interval, 5.0, p0, drift_bandwidth=drift)
    adaptive = AdaptiveKalman(omegas, interval, 5.0, p0, drift_bandwidth=drift)
    for _ in range(300):
        assert plain.advance() == adaptive.advance()
        np.testing.assert_array_equal(plain.p, adaptive.p)
        np.testing.assert_array_equal(np.concatenate(plain.gain()), np.concatenate(adaptive.gain()))


@pytest.mark.parametrize('drift', [None, 20.0])
@pytest.mark.parametrize('scale', [2.0, 5.0])
def test_scaled_noise_converges_to_the_design_it_stands_for(scale, drift):
    """Noise x s^2 from the steady state of decay d (100 Hz, 7 harmonics): P converges to the
    steady state of decay s d and drift bandwidth sqrt(s) b (within 4 % of its largest entry, measured 2.0-3.0 %,
    after 60 s: the drift's velocity variance is the slow one), and ``advance`` never reports the
    steady state while s > 1; back at s = 1 it returns to the design's P and reports it."""
    omegas, interval, _ = scaled_design(orders=(2, 3, 1), interval=0.01)
    if drift is None:
        omegas = omegas[:-1]
    start = AdaptiveKalman(omegas, interval, 5.0, np.zeros(2 * omegas.size + 1), drift_bandwidth=drift)
    start.scale = scale
    for _ in range(6000):
        assert not start.advance()
    k = 0 if drift is None else 1
    scaled_drift = None if drift is None else drift * np.sqrt(scale)
    target = kalman_covariance(omegas, interval, 5.0 * scale, drift_bandwidth=scaled_drift)[0][k:, k:]
    np.testing.assert_allclose(start.p, target, atol=0.04 * np.max(np.abs(target)))
    start.scale = 1.0
    assert any(start.advance() for _ in range(12000))


def test_a_varying_scale_keeps_the_covariance_between_its_bounds():
    """s drawn at random in [1, 5] for every step (held 1-50 steps): P stays between the steady
    states of s = 1 and s = 5 in the Loewner order (eigenvalues of the differences >= -1e-9 of
    the largest entry)."""
    rng = np.random.default_rng(2)
    omegas, interval, drift = scaled_design(orders=(2, 3, 1), interval=0.01)
    low = kalman_covariance(omegas, interval, 5.0, drift_bandwidth=drift)[0][1:, 1:]
    high = kalman_covariance(omegas, interval, 25.0, drift_bandwidth=drift * np.sqrt(5.0))[0][1:, 1:]
    start = AdaptiveKalman(omegas, interval, 5.0, np.zeros(2 * omegas.size + 1), drift_bandwidth=drift)
    tol = 1e-9 * np.max(np.abs(high))
    steps = 0
    while steps < 3000:
        start.scale = float(rng.uniform(1.0, 5.0))
        for _ in range(int(rng.integers(1, 50))):
            start.advance()
            steps += 1
            assert np.linalg.eigvalsh(start.p - low).min() >= -tol
            assert np.linalg.eigvalsh(high - start.p).min() >= -tol
