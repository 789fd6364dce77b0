"""Exosystem of eqs. (16)-(18) and the observer gain G_0 of the claim's proof (no rclpy)."""

import numpy as np
import pytest
from scipy.linalg import expm

from regulator_pkg.core.exosystem import (
    ExosystemParams,
    active_oscillators,
    exosystem_matrices,
    harmonic_frequencies,
    observer_gain,
    propagate,
    propagate_stacked,
    stacked_flow,
)


def test_harmonic_frequencies_follow_eq_2():
    exo = ExosystemParams(n_respiratory=2, n_cardiac=3, n_coupled=2)
    omegas = harmonic_frequencies(2.0, 12.0, exo)
    np.testing.assert_array_equal(omegas, [2.0, 4.0, 12.0, 24.0, 36.0, 10.0, 14.0, 22.0, 26.0])
    assert exo.n_harmonics == 9
    assert exo.labels()[5] == '1 w_c - w_r'


def test_cardiac_harmonics_without_breathing_come_last():
    """N_c0 = 5 with N_c = 3: 4 w_c and 5 w_c follow the coupled pairs; N_c0 <= N_c adds none."""
    exo = ExosystemParams(n_respiratory=2, n_cardiac=3, n_coupled=2, n_cardiac_without_breathing=5)
    omegas = harmonic_frequencies(2.0, 12.0, exo)
    np.testing.assert_array_equal(omegas, [2.0, 4.0, 12.0, 24.0, 36.0, 10.0, 14.0, 22.0, 26.0, 48.0, 60.0])
    assert exo.n_without_breathing == 2 and exo.n_harmonics == 11
    assert exo.labels()[-2:] == ['4 w_c', '5 w_c']
    fewer = ExosystemParams(n_respiratory=2, n_cardiac=3, n_coupled=2, n_cardiac_without_breathing=2)
    assert fewer.n_without_breathing == 0 and fewer.n_harmonics == 9


def test_paper_mode_has_seven_harmonics():
    from regulator_pkg.core.regulator_params import PAPER_EXOSYSTEM

    assert PAPER_EXOSYSTEM.n_harmonics == 7


@pytest.mark.parametrize(
    'field,value',
    [('n_respiratory', -1), ('n_cardiac', 1.5), ('min_separation', 0.0), ('n_cardiac_without_breathing', -2)],
)
def test_invalid_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ExosystemParams(**{field: value})


def test_coupled_order_may_not_exceed_cardiac_order():
    with pytest.raises(ValueError, match='n_coupled'):
        ExosystemParams(n_respiratory=1, n_cardiac=1, n_coupled=2)


@pytest.mark.parametrize('orders', [(2, 3, 1), (3, 5, 2), (5, 7, 4)])
@pytest.mark.parametrize('decay', [0.5, 2.0, 5.0])
def test_observer_gain_places_every_pole(orders, decay):
    """sigma(S - G_0 Q) = sigma(S) - decay (to 1e-6 relative), up to 21 harmonics."""
    omegas = harmonic_frequencies(2.146, 12.591, ExosystemParams(*orders))
    g_pos, g_vel = observer_gain(omegas, decay)
    s, q = exosystem_matrices(omegas)
    g = np.concatenate((g_pos, g_vel))[:, None]
    placed = np.linalg.eigvals(s - g @ q)
    placed = placed[np.argsort(placed.imag)]
    wanted = np.concatenate(([-decay], -decay + 1j * omegas, -decay - 1j * omegas))
    wanted = wanted[np.argsort(wanted.imag)]
    np.testing.assert_allclose(placed, wanted, rtol=0.0, atol=1e-6 * (decay + omegas.max()))


@pytest.mark.parametrize('decay', [20.0, 50.0])
def test_observer_gain_for_fast_poles_zeroes_the_characteristic_function(decay):
    """For fast poles the eigenvalues of S - G_0 Q are too ill-conditioned to compute, so check the
    defining identity instead: det(sI - S + G_0 Q) / det(sI - S) = 1 + Q (sI - S)^-1 G_0 vanishes at
    every desired pole s = mu - decay (relative to the size of its terms: 1e-9)."""
    omegas = harmonic_frequencies(2.146, 12.591, ExosystemParams(5, 7, 4))
    g_pos, g_vel = observer_gain(omegas, decay)
    for s in np.concatenate(([-decay], -decay + 1j * omegas)):
        terms = np.concatenate(([g_pos[0] / s], (g_pos[1:] * s + g_vel) / (s * s + omegas**2)))
        assert abs(1.0 + terms.sum()) <= 1e-9 * (1.0 + np.abs(terms).sum())


def test_inactive_oscillators_get_no_gain_and_the_rest_is_placed():
    omegas = np.array([2.0, 4.0, 4.0, 6.0])
    active = active_oscillators(omegas, 0.2)
    np.testing.assert_array_equal(active, [True, True, False, True])
    g_pos, g_vel = observer_gain(omegas, 1.5, active)
    assert g_pos[3] == 0.0 and g_vel[2] == 0.0
    keep = np.flatnonzero(active)
    s, q = exosystem_matrices(omegas[keep])
    g = np.concatenate((g_pos[np.r_[0, 1 + keep]], g_vel[keep]))[:, None]
    assert np.max(np.linalg.eigvals(s - g @ q).real) == pytest.approx(-1.5, abs=1e-9)


def test_oscillators_at_zero_are_merged_into_the_constant():
    assert not active_oscillators(np.array([0.05, 3.0]), 0.2)[0]


def test_propagate_matches_matrix_exponential_with_held_input():
    """Closed-form flow of eq. (17) with a constant input equals expm of the augmented system."""
    rng = np.random.default_rng(3)
    omegas = np.array([2.1, 12.6, 25.2])
    n = omegas.size
    pos, vel = rng.normal(size=(n + 1, 3)), rng.normal(size=(n, 3))
    upos, uvel = rng.normal(size=(n + 1, 3)), rng.normal(size=(n, 3))
    dt = 0.0137
    new_pos, new_vel = propagate(pos, vel, omegas, dt, upos, uvel)
    s, _ = exosystem_matrices(omegas)
    m = 2 * n + 1
    aug = np.zeros((2 * m, 2 * m))
    aug[:m, :m] = s
    aug[:m, m:] = np.eye(m)
    phi = expm(aug * dt)
    for axis in range(3):
        x0 = np.concatenate((pos[:, axis], vel[:, axis]))
        u = np.concatenate((upos[:, axis], uvel[:, axis]))
        x1 = phi[:m, :m] @ x0 + phi[:m, m:] @ u
        np.testing.assert_allclose(np.concatenate((new_pos[:, axis], new_vel[:, axis])), x1, atol=1e-12)


def test_compiled_stacked_flow_equals_propagate_bit_for_bit():
    """propagate_stacked (the observer's per-sample flow, compiled: harmonic_kernels.propagate)
    gives propagate's numbers exactly, free and with the held correction as input."""
    rng = np.random.default_rng(4)
    for n in (1, 17):
        omegas = np.sort(rng.uniform(1.0, 120.0, n))
        pos, vel = rng.normal(size=(n + 1, 3)), rng.normal(size=(n, 3))
        upos, uvel = rng.normal(size=(n + 1, 3)), rng.normal(size=(n, 3))
        for dt in (0.0, 0.001, 0.0389):
            flow = stacked_flow(omegas, dt)
            for inputs in ((), (upos, uvel)):
                got = propagate_stacked(pos, vel, flow, dt, *inputs)
                expected = propagate(pos, vel, omegas, dt, *inputs)
                assert np.array_equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])
