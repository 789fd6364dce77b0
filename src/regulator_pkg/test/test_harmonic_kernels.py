"""The observer's compiled output (harmonic_kernels.harmonic_sums) against references.

* Without a held correction the sums are the free oscillators' flow, w_i(t) = c w_i + s/Omega v_i,
  v_i(t) = -Omega s w_i + c v_i: the sum of w(t), of v(t) and of -Omega^2 w(t), to rounding
  (RTOL of each row's size: 17 terms summed in another order; measured at most 1.9e-15).
* With a correction the rows are each other's time derivatives: central differences
  (h = 1e-6 s) of rows 0 and 1 match rows 1 and 2 to 1e-8 relative (the difference quotient's
  own error, h^2 Omega^2 / 6 ~ 1e-9 at 20 Hz, and its rounding, ~1e-10).
* The numpy closed form it replaced (a basis times the stacked state) to RTOL likewise.
"""

import numpy as np

from regulator_pkg.core.harmonic_kernels import harmonic_sums

N = 17
RTOL = 5e-15  # rounding bar (module docstring: measured 1.9e-15)


def _state(rng, with_correction=True):
    omegas = 2.0 * np.pi * np.sort(rng.uniform(0.2, 20.0, N))
    pos = rng.normal(scale=1e-3, size=(N + 1, 3))
    vel = rng.normal(scale=1e-2, size=(N, 3))
    corr_pos = rng.normal(scale=1e-3, size=(N + 1, 3)) if with_correction else np.zeros((N + 1, 3))
    corr_vel = rng.normal(scale=1e-2, size=(N, 3)) if with_correction else np.zeros((N, 3))
    stacked = np.vstack((pos[1:], vel + corr_pos[1:], corr_vel))
    return omegas, stacked, pos, corr_pos, corr_vel, vel


def test_without_correction_the_sums_are_the_free_oscillators_flow():
    rng = np.random.default_rng(51)
    for _ in range(20):
        omegas, stacked, pos, corr_pos, _, vel = _state(rng, with_correction=False)
        dt = float(rng.uniform(0.0, 0.05))
        c, s = np.cos(omegas * dt)[:, None], np.sin(omegas * dt)[:, None]
        w_t = c * pos[1:] + s / omegas[:, None] * vel
        v_t = -omegas[:, None] * s * pos[1:] + c * vel
        expected = np.array([pos[0] + w_t.sum(axis=0), v_t.sum(axis=0), -(omegas**2) @ w_t])
        got = harmonic_sums(omegas, stacked, pos, corr_pos, dt)
        for row in range(3):
            np.testing.assert_allclose(
                got[row], expected[row], rtol=0, atol=RTOL * np.abs(expected[row]).max()
            )


def test_rows_are_each_others_time_derivatives_under_a_held_correction():
    rng = np.random.default_rng(52)
    h = 1e-6
    for _ in range(20):
        omegas, stacked, pos, corr_pos, _, _ = _state(rng)
        dt = float(rng.uniform(h, 0.05))
        before, at, after = (harmonic_sums(omegas, stacked, pos, corr_pos, t) for t in (dt - h, dt, dt + h))
        for row in (0, 1):
            derivative = (after[row] - before[row]) / (2.0 * h)
            np.testing.assert_allclose(derivative, at[row + 1], rtol=0, atol=1e-8 * np.abs(at[row + 1]).max())


def test_equals_the_numpy_closed_form_it_replaced_to_rounding():
    rng = np.random.default_rng(53)
    blocks = np.array([[0, 1, 2], [3, 0, 1], [4, 3, 0]])
    index = (blocks[:, :, None] * N + np.arange(N)).reshape(3, 3 * N)
    for _ in range(20):
        omegas, stacked, pos, corr_pos, _, _ = _state(rng)
        dt = float(rng.uniform(0.0, 0.05))
        c, s = np.cos(omegas * dt), np.sin(omegas * dt)
        om_sq = omegas * omegas
        basis = np.concatenate((c, s / omegas, (1.0 - c) / om_sq, -omegas * s, -om_sq * c))
        expected = basis[index] @ stacked
        expected[0] += pos[0] + dt * corr_pos[0]
        expected[1] += corr_pos[0]
        got = harmonic_sums(omegas, stacked, pos, corr_pos, dt)
        for row in range(3):
            np.testing.assert_allclose(
                got[row], expected[row], rtol=0, atol=RTOL * np.abs(expected[row]).max()
            )
