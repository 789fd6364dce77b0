"""Observer gain design for the sampled exosystem (core/observer_design.py, issue 9), no rclpy:
the steady-state Kalman filter against scipy's Riccati solver and hand-checked cases, the held
gain's exactness, the checks, the fallback and the Nyquist exclusion."""

import math

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

from regulator_pkg.core.exosystem import (
    ExosystemParams,
    exosystem_matrices,
    harmonic_frequencies,
    observer_gain,
    propagate,
)
from regulator_pkg.core.observer_design import (
    DesignError,
    TransientKalman,
    check_design,
    design_gains,
    held_gain,
    kalman_covariance,
    kalman_gain,
    nyquist_mask,
    process_noise,
    sampled_exosystem,
    stabilising_riccati,
)

W_R, W_C = 1.1, 5.236  # issue 9's real heart (w_r chosen so that no two harmonics coincide)


def unscaled_filter_gain(omegas, interval, decay):
    """The same Kalman filter built independently: A = expm(S T) in the paper's coordinates
    (w, dw/dt), process noise q diag(1, Omega^2) per plane, scipy's DARE, L = P Q^T / (Q P Q^T + 1)."""
    s, q = exosystem_matrices(omegas)
    a = expm(s * interval)
    base = decay * decay * interval * interval
    noise = np.concatenate(([base], np.full(omegas.size, 2 * base), 2 * base * omegas**2))
    p = solve_discrete_are(a.T, q.T, np.diag(noise), np.eye(1))
    return (p @ q.T)[:, 0] / (float(q[0] @ p @ q[0]) + 1.0), a, q[0]


@pytest.mark.parametrize('interval', [1e-3, 1 / 60, 1 / 25])
@pytest.mark.parametrize('decay', [0.5, 20.0])
def test_kalman_gain_equals_scipys_dare_in_the_papers_coordinates(interval, decay):
    """Our scaled design and scipy's DARE on expm(S T) give the same filter gain (rtol 1e-6)."""
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(3, 5, 2))
    omegas = omegas[nyquist_mask(omegas, interval, 0.8)]
    _, ell = kalman_covariance(omegas, interval, decay)
    n = omegas.size
    ours = np.concatenate((ell[: n + 1], ell[n + 1 :] * omegas))  # back to (w, dw/dt)
    theirs, _, _ = unscaled_filter_gain(omegas, interval, decay)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-9 * np.max(np.abs(theirs)))


def test_constant_alone_matches_the_scalar_riccati_solution():
    """Hand-checked: a random walk (q = d^2 T^2) seen with unit noise has P^2 = q (P + 1), i.e.
    P = (q + sqrt(q^2 + 4 q)) / 2, L = P / (P + 1), and the held gain is L / T."""
    interval, decay = 0.01, 3.0
    q = (decay * interval) ** 2
    p = (q + math.sqrt(q * q + 4 * q)) / 2
    p_ours, ell = kalman_covariance(np.zeros(0), interval, decay)
    assert p_ours[0, 0] == pytest.approx(p, rel=1e-12)
    g_pos, g_vel = kalman_gain(np.zeros(0), interval, decay)
    assert g_pos[0] == pytest.approx(p / (p + 1) / interval, rel=1e-12) and g_vel.size == 0
    assert ell[0] < 1.0  # never more than the whole innovation


def test_one_oscillator_held_gain_moves_the_state_to_the_kalman_prediction():
    """Hand-checked property of g = F^-1 A L: holding g e over one interval (the regulator's
    ``propagate``) lands exactly on A (x + L e), for one oscillator plus the constant."""
    omegas, interval, decay = np.array([7.3]), 0.04, 5.0
    ell, a, q = unscaled_filter_gain(omegas, interval, decay)
    g_pos, g_vel = kalman_gain(omegas, interval, decay)
    x = np.array([0.3, -1.2, 4.0])  # w_0, w_1, dw_1/dt
    e = 0.7
    pos, vel = propagate(
        x[:2, None], x[2:, None], omegas, interval, (g_pos * e)[:, None], (g_vel * e)[:, None]
    )
    np.testing.assert_allclose(np.r_[pos[:, 0], vel[:, 0]], a @ (x + ell * e), rtol=1e-12, atol=1e-12)
    assert float(q @ ell) < 1.0


@pytest.mark.parametrize('orders', [(4, 6, 3), (8, 14, 6), (10, 20, 5)])
@pytest.mark.parametrize('interval', [1 / 250, 1 / 25])
@pytest.mark.parametrize('decay', [0.5, 6.0, 20.0])
def test_kalman_design_passes_its_checks_where_the_modal_one_explodes(orders, interval, decay):
    """Issue 9: the modal gain grows like decay^(2N); the Kalman design stays stable with a noise
    gain (RMS state error per unit noise) below 1.2 for 16-40 harmonics, decay 0.5-20 1/s, at 250
    and 25 Hz (measured at most 1.04), while the modal one fails from 6 1/s on (1e4-1e7 or unstable)."""
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(*orders))
    omegas = omegas[nyquist_mask(omegas, interval, 0.8)]
    check = check_design(omegas, *kalman_gain(omegas, interval, decay), interval, max_noise_gain=1.2)
    assert check.radius < 1.0 and check.noise_gain < 1.2
    if decay >= 6.0:
        with pytest.raises(DesignError):
            check_design(omegas, *observer_gain(omegas, decay), interval, max_noise_gain=1e3)


def test_a_failing_design_falls_back_and_says_why():
    """The modal design at 10 1/s with 16 harmonics at 25 Hz is unstable (issue 9: radius 5-30):
    design_gains halves the decay rate until the check passes, and lists the failures."""
    omegas = harmonic_frequencies(2.146, 12.591, ExosystemParams(4, 6, 3))
    active = nyquist_mask(omegas, 0.04, 0.8)
    design = design_gains('modal', omegas, active, 0.04, 10.0, max_noise_gain=10.0)
    assert design.failures and 'spectral radius' in design.failures[0]
    assert design.decay_rate < 10.0 or design.constant_only
    assert design.check is not None and design.check.radius < 1.0


def test_coinciding_oscillators_leave_only_the_constant():
    """Two oscillators at the same frequency are unobservable: no design can place them, so after
    the retries the constant alone is designed (constant_only), never a broken gain."""
    omegas = np.array([5.0, 5.0])
    design = design_gains('kalman', omegas, np.ones(2, dtype=bool), 0.01, 3.0, max_noise_gain=10.0)
    assert design.constant_only and design.failures
    assert np.all(design.g_pos[1:] == 0.0) and np.all(design.g_vel == 0.0) and design.g_pos[0] > 0.0


def test_nyquist_mask_leaves_out_what_the_25_hz_sensor_cannot_see():
    """Issue 9: at 25 Hz (Nyquist 78.5 rad/s) 6 x 12.591 = 75.5 rad/s sat just below Nyquist; with
    margin 0.8 (62.8 rad/s) 5 w_c and 6 w_c are left out, nothing at 257 Hz."""
    exo = ExosystemParams(4, 6, 3)
    omegas = harmonic_frequencies(2.146, 12.591, exo)
    out = ~nyquist_mask(omegas, 1 / 25, 0.8)
    assert [exo.labels()[i] for i in np.flatnonzero(out)] == ['5 w_c', '6 w_c']
    assert nyquist_mask(omegas, 1 / 257, 0.8).all()


def test_kalman_start_decreases_to_the_steady_state():
    """From a large prior the Riccati recursion decreases monotonically (trace) to P_inf, with
    Q L < 1 at every step, and reports convergence."""
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(2, 3, 1))
    m = 2 * omegas.size + 1
    start = TransientKalman(omegas, 0.01, 5.0, np.full(m, 100.0))
    traces, converged = [np.trace(start.p)], False
    for _ in range(5000):
        gain_pos, _ = start.gain()
        assert np.all(np.isfinite(gain_pos))
        converged = start.advance()
        traces.append(np.trace(start.p))
        if converged:
            break
    assert converged
    assert np.all(np.diff(traces) <= 1e-12 * traces[0])
    np.testing.assert_allclose(start.p, start.p_inf, atol=0.011 * np.max(np.abs(start.p_inf)))


def test_held_gain_of_the_steady_state_filter_is_kalman_gain():
    omegas = np.array([3.0, 7.0])
    _, ell = kalman_covariance(omegas, 0.02, 4.0)
    np.testing.assert_array_equal(
        np.concatenate(held_gain(omegas, 0.02, ell)), np.concatenate(kalman_gain(omegas, 0.02, 4.0))
    )


DRIFT_W = 0.05  # the drift oscillator's default frequency [rad/s]


@pytest.mark.parametrize('orders', [(4, 6, 3), (10, 20, 5)])
@pytest.mark.parametrize('interval', [1 / 250, 1 / 25])
@pytest.mark.parametrize('decay', [5.0, 20.0])
@pytest.mark.parametrize('drift', [20.0])
def test_kalman_design_with_the_drift_passes_its_checks(orders, interval, decay, drift):
    """The drift oscillator (velocity-driven, the constant not estimated) keeps the design stable
    with a bounded noise gain for 16-40 harmonics, decay 5-20 1/s, drift bandwidth 20 1/s, 250 and
    25 Hz (noise gain measured <= 1.9). (Known limit, src/regulator_pkg/README.md: with the drift
    much faster than the harmonics -- decay 0.5 1/s, or drift 150 1/s -- the low harmonics learn
    so slowly that the radius check fails and the design falls back, counted.)"""
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(*orders))
    omegas = np.append(omegas[nyquist_mask(omegas, interval, 0.8)], DRIFT_W)
    g_pos, g_vel = kalman_gain(omegas, interval, decay, drift_bandwidth=drift)
    assert g_pos[0] == 0.0  # the constant is not estimated
    check = check_design(omegas, g_pos, g_vel, interval, max_noise_gain=4.0, estimate_constant=False)
    assert check.radius < 1.0 and check.noise_gain < 4.0


@pytest.mark.parametrize('drift', [None, 20.0])
def test_the_drift_follows_the_breathing_the_model_does_not_hold(drift):
    """Cardiac harmonics modelled, a 3 mm breathing at 1.4 rad/s not (w_r not claimed yet): the
    one-sample-ahead predictor (steady-state filter, 100 Hz, 0.1 mm noise) errs 0.73 mm RMS
    without the drift and 0.076 mm with it (measured): the drift follows the breathing as a
    second-order loop."""
    rng = np.random.default_rng(9)
    interval, w_c = 0.01, 7.3
    t = np.arange(0.0, 12.0, interval)
    cardiac = sum(1.5e-3 / j * np.sin(j * w_c * t + j) for j in range(1, 7))
    y_true = 3e-3 * np.sin(1.4 * t) + 0.6e-3 * np.sin(2.8 * t + 1.0) + cardiac
    y = y_true + 1e-4 * rng.standard_normal(t.size)
    omegas = w_c * np.arange(1.0, 7.0)
    if drift is not None:
        omegas = np.append(omegas, DRIFT_W)
    a, q = sampled_exosystem(omegas, interval)
    _, ell = kalman_covariance(omegas, interval, 5.0, drift_bandwidth=drift)
    x = np.zeros(ell.size)
    errors = []
    for k in range(t.size - 1):
        x = a @ (x + ell * (y[k] - q[0] @ x))
        if t[k] >= 4.0:
            errors.append(q[0] @ x - y_true[k + 1])
    rms_mm = float(np.sqrt(np.mean(np.square(errors)))) * 1e3
    if drift is None:
        assert rms_mm > 0.5, rms_mm
    else:
        assert rms_mm < 0.15, rms_mm


def _riccati_residual(a, c, noise, p):
    """|A P A^T - P - A P c^T (c P c^T + 1)^-1 c P A^T + W| relative to |P| (max norms)."""
    apc = a @ p @ c
    residual = a @ p @ a.T - p - np.outer(apc, apc) / (float(c @ p @ c) + 1.0) + np.diag(noise)
    return float(np.abs(residual).max() / np.abs(p).max())


@pytest.mark.parametrize('orders', [(2, 3, 1), (4, 6, 3), (4, 8, 4)])
@pytest.mark.parametrize('interval', [1e-3, 1 / 257, 1 / 25])
@pytest.mark.parametrize(('decay', 'drift'), [(0.5, None), (20.0, None), (5.0, 2.0), (20.0, 2.0)])
def test_doubling_riccati_solves_the_dare_and_agrees_with_scipys(orders, interval, decay, drift):
    """stabilising_riccati (the designs' DARE) against its definition and scipy's QZ solver on the
    designs the regulator makes (orders, sensor rates, decay rates, with and without the drift).
    Measured (2026-12-25): residual <= 2.4e-14 of |P| (scipy's own: up to 5.1e-12), agreement
    with scipy <= 6.0e-9 relative (where scipy's residual is largest); bars 1e-13 and 2e-8."""
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(*orders))
    omegas = omegas[nyquist_mask(omegas, interval, 0.8)]
    if drift is not None:
        omegas = np.concatenate((omegas, [0.05]))
    k = 0 if drift is None else 1
    a, q = sampled_exosystem(omegas, interval)
    a, c = a[k:, k:], q[0, k:]
    noise = process_noise(omegas, interval, decay, 0.0, drift)[k:]
    p = stabilising_riccati(a, c, noise)
    assert _riccati_residual(a, c, noise, p) <= 1e-13
    theirs = solve_discrete_are(a.T, c[:, None], np.diag(noise), np.eye(1))
    assert np.abs(p - theirs).max() <= 2e-8 * np.abs(theirs).max()
    assert np.all(np.linalg.eigvalsh(p) > 0.0)  # a covariance


@pytest.mark.parametrize(
    ('omegas', 'interval'),
    [(np.array([5.0, 5.0]), 0.01), (np.array([2.0 * np.pi * 12.5]), 0.04)],  # coinciding; at Nyquist
)
def test_doubling_riccati_without_a_stabilising_solution_is_a_design_error(omegas, interval):
    a, q = sampled_exosystem(omegas, interval)
    with pytest.raises(DesignError, match='no stabilising solution'):
        stabilising_riccati(a, q[0], process_noise(omegas, interval, 3.0))


@pytest.mark.parametrize('drift', [None, 2.0])
@pytest.mark.parametrize('interval', [1e-3, 1 / 257, 1 / 25])
def test_compiled_riccati_step_equals_the_dense_products_to_rounding(drift, interval):
    """harmonic_kernels.riccati_step (the Kalman start's step at every sample, A through its two
    non-zeros per row, the process noise scaled as the adaptive bandwidth scales it) against
    A (P - L q P) A^T + N with numpy's dense products, on random covariances. Measured (2026-12-25): P and max|P - P_inf| within 3.3e-16 of |P|, L within
    1.2e-13 of |L| (its sums cancel on these random P); bars 1e-15 and 5e-13."""
    from regulator_pkg.core.harmonic_kernels import riccati_step, sparse_rows

    rng = np.random.default_rng(61)
    omegas = harmonic_frequencies(W_R, W_C, ExosystemParams(4, 6, 3))
    k = 0 if drift is None else 1
    if drift is not None:
        omegas = np.concatenate((omegas, [0.05]))
    a, q = sampled_exosystem(omegas, interval)
    a, q = a[k:, k:], q[0, k:]
    noise = process_noise(omegas, interval, 5.0, 0.0, drift)[k:]
    m = a.shape[0]
    for _ in range(10):
        x = rng.normal(size=(m, m))
        p = x @ x.T * rng.uniform(1e-4, 10.0)
        p_inf = 0.5 * p
        pq = p @ q
        ell = pq / (q @ pq + 1.0)
        factor, mask = rng.uniform(0.0, 3.0), rng.integers(0, 2, m).astype(float)  # the adaptive scaling
        expected = a @ (p - np.outer(ell, q @ p)) @ a.T + np.diag(noise * (1.0 + factor * mask))
        expected = 0.5 * (expected + expected.T)
        expected_ell = expected @ q / (q @ expected @ q + 1.0)
        got, got_ell, distance = riccati_step(p, ell, q, *sparse_rows(a), noise, factor, mask, p_inf)
        scale = np.abs(expected).max()
        assert np.abs(got - expected).max() <= 1e-15 * scale
        assert np.abs(got_ell - expected_ell).max() <= 5e-13 * np.abs(expected_ell).max()
        assert abs(distance - np.abs(expected - p_inf).max()) <= 1e-15 * scale


def test_sparse_rows_refuses_a_matrix_that_is_not_a_rotation_per_plane():
    from regulator_pkg.core.harmonic_kernels import sparse_rows

    with pytest.raises(ValueError, match='row 1 of A has 3 non-zeros'):
        sparse_rows(np.array([[1.0, 0.0, 0.0], [1.0, 2.0, 3.0], [0.0, 0.0, 1.0]]))
