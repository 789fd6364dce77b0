"""Core metrics against analytic references (no rclpy)."""

import math

import numpy as np
import pytest

from heart_tracking_bringup.core.metrics import (
    MetricsParams,
    amplitude_spectrum,
    effort_score,
    estimator_score,
    hermite_interpolate,
    tracking_score,
)
from robot_sim_pkg.core.kinematics import forward_kinematics, jacobian
from robot_sim_pkg.core.phantom_model import DEFAULT_PARAMS, gravity_vector


def test_hermite_is_exact_for_cubics():
    """A cubic with its exact derivative is reproduced to rounding (Hermite is exact to degree 3)."""
    rng = np.random.default_rng(1)
    coeffs = rng.normal(size=(4, 3))
    t = np.sort(rng.uniform(0.0, 2.0, 9))

    def f(x):
        return np.stack([np.polyval(coeffs[:, j], x) for j in range(3)], axis=-1)

    def df(x):
        return np.stack([np.polyval(np.polyder(coeffs[:, j]), x) for j in range(3)], axis=-1)

    query = np.linspace(t[0], t[-1], 101)
    np.testing.assert_allclose(hermite_interpolate(t, f(t), df(t), query), f(query), rtol=0, atol=1e-12)


def test_hermite_rejects_queries_outside_and_bad_knots():
    with pytest.raises(ValueError, match='outside'):
        hermite_interpolate([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.0]], [1.5])
    with pytest.raises(ValueError, match='increasing'):
        hermite_interpolate([0.0, 0.0], [[0.0], [1.0]], [[0.0], [0.0]], [0.0])


def test_tracking_score_for_smooth_joint_motion_matches_direct_kinematics():
    """Joint motion theta(t) = a sin(w t): sampled at 1 kHz with exact velocities, the interpolated
    tip at 257 Hz truth times equals p(theta(t)) to well below a micrometre (Hermite error
    ~ h^4 |theta''''| / 384 = 1e-12 * 0.2 * 12^4 / 384 ~ 1e-11 rad)."""
    a = np.array([0.1, 0.15, -0.2])
    w = 12.0
    t_joint = np.arange(0, 3001) * 1e-3
    theta = a * np.sin(w * t_joint[:, None])
    dtheta = a * w * np.cos(w * t_joint[:, None])
    t_truth = np.arange(0, 771) / 257.0
    offset = np.array([1e-3, -2e-3, 0.5e-3])  # truth = tip - offset  =>  error = offset
    tip_exact = np.array([forward_kinematics(a * np.sin(w * t)) for t in t_truth])
    score = tracking_score(
        t_joint, theta, dtheta, t_truth, tip_exact - offset, MetricsParams(transient_s=2.0)
    )
    np.testing.assert_allclose(score.error, np.tile(offset, (t_truth.size, 1)), atol=1e-9)
    norm_mm = np.linalg.norm(offset) * 1e3
    assert score.rms_mm == pytest.approx(norm_mm, rel=1e-6)
    assert score.peak_after_mm == pytest.approx(norm_mm, rel=1e-6)
    assert score.times[0] == 0.0 and score.times[-1] <= 3.0


def test_tracking_score_uses_velocities_between_steps():
    """Linear interpolation of positions would be off by ~h^2/8 |theta''|; Hermite with velocities
    is not: theta(t) = c t^2 (cubic-exact) at a coarse 10 ms step."""
    c = np.array([0.2, -0.1, 0.3])
    t_joint = np.arange(0, 101) * 0.01
    theta = c * t_joint[:, None] ** 2
    dtheta = 2 * c * t_joint[:, None]
    t_truth = np.array([0.005, 0.505, 0.995])
    truth = np.array([forward_kinematics(c * t**2) for t in t_truth])
    score = tracking_score(t_joint, theta, dtheta, t_truth, truth)
    assert score.peak_mm < 1e-9
    # Sanity: the tip moves enough that a position-only interpolation would show an error.
    assert np.linalg.norm(jacobian(c * 0.25) @ c) > 0.01


def test_tracking_score_after_transient_is_nan_without_samples():
    t_joint = np.array([0.0, 1.0])
    zero = np.zeros((2, 3))
    score = tracking_score(
        t_joint, zero, zero, np.array([0.5]), np.zeros((1, 3)), MetricsParams(transient_s=2.0)
    )
    assert math.isnan(score.rms_after_mm)
    assert score.rms_mm == 0.0


def test_effort_score_removes_gravity():
    """tau = N(theta) + d: the dynamic torque is exactly d."""
    rng = np.random.default_rng(2)
    theta = rng.uniform(-0.3, 0.3, (50, 3))
    d = rng.normal(scale=0.05, size=(50, 3))
    tau = np.array([gravity_vector(q) for q in theta]) + d
    score = effort_score(theta, tau)
    assert score.dynamic_rms == pytest.approx(math.sqrt(np.mean(np.sum(d**2, axis=1))), rel=1e-12)
    np.testing.assert_allclose(score.dynamic_rms_per_joint, np.sqrt(np.mean(d**2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(score.peak_per_joint, np.max(np.abs(tau), axis=0))
    np.testing.assert_allclose(score.continuous_limit, DEFAULT_PARAMS.torque_continuous)
    assert score.over_continuous_fraction == 0.0


def test_effort_score_counts_steps_over_continuous_limit():
    theta = np.zeros((4, 3))
    tau = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.0, -0.4], [0.1, 0.1, 0.1]])
    assert effort_score(theta, tau).over_continuous_fraction == 0.5


def test_estimator_score_takes_the_nearest_truth_sample():
    t_truth = np.arange(0, 1000) / 257.0
    w_truth = np.stack([2.0 + 0.01 * t_truth, 12.5 + 0.0 * t_truth], axis=1)
    t_est = np.array([1.0, 2.0, 3.0])
    w_est = np.array([[2.1, 12.6], [np.nan, np.nan], [2.0, 12.4]])
    score = estimator_score(t_est, w_est, t_truth, w_truth)
    assert score.count == 2 and score.unavailable == 1
    j1, j3 = round(1.0 * 257), round(3.0 * 257)
    np.testing.assert_allclose(
        score.error, [[2.1 - w_truth[j1, 0], 0.1], [2.0 - w_truth[j3, 0], -0.1]], atol=1e-12
    )
    assert score.rms_w_c == pytest.approx(0.1, rel=1e-9)


def test_amplitude_spectrum_finds_a_sinusoid():
    t = np.arange(0, 257 * 20) / 257.0
    y = np.stack([3e-3 * np.sin(12.591 * t), 1e-3 * np.sin(2.146 * t), 0 * t], axis=1)
    omega, amp = amplitude_spectrum(t, y)
    k = np.argmax(amp[:, 0])
    assert omega[k] == pytest.approx(12.591, abs=2 * math.pi / 20)
    assert amp[k, 0] == pytest.approx(3e-3, rel=0.15)  # Hann window scalloping < 15 %


def test_metrics_params_validation():
    with pytest.raises(ValueError, match='transient_s'):
        MetricsParams(transient_s=-1.0)
