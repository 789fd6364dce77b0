"""The observer's compiled kernels (harmonic_kernels) against references: harmonic_sums (its output)
below; the per-sample kernels (the held gain, its partial sums, the stacked state, the output
position) against the numpy forms they replaced, bit for bit, at the end.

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


# -- the per-sample kernels (issue 13): each against the numpy form it replaced, exactly ------------
def _numpy_held_gain(omegas, interval, ell):
    """The held gain as HeldGainMap's numpy computed it before it was compiled: g = F^-1 A L."""
    from regulator_pkg.core.exosystem import oscillator_flow

    n = omegas.shape[0]
    c, s = np.cos(omegas * interval), np.sin(omegas * interval)
    _, _, _, _, f11, f12, f21, f22 = oscillator_flow(omegas, interval)
    det = f11 * f22 - f12 * f21
    lw, lv = ell[1 : n + 1], ell[n + 1 :] * omegas
    aw = c * lw + s / omegas * lv
    av = -omegas * s * lw + c * lv
    g_pos = np.empty(n + 1)
    g_pos[0] = ell[0] / interval
    g_pos[1:] = (f22 * aw - f12 * av) / det
    return g_pos, (-f21 * aw + f11 * av) / det


def test_held_gain_scatters_the_numpy_held_gain_to_the_active_oscillators_exactly():
    """harmonic_kernels.held_gain (the Kalman start's gain at every sample): the numpy g = F^-1 A L
    bit for bit, at the active oscillators' places (zero elsewhere), with or without the constant
    (``leading``: its gain is 0 when the drift design does not estimate it)."""
    from regulator_pkg.core.harmonic_kernels import held_gain
    from regulator_pkg.core.observer_design import HeldGainMap

    rng = np.random.default_rng(54)
    for _ in range(20):
        size = int(rng.integers(3, 21))
        index = np.sort(rng.choice(size, size=int(rng.integers(1, size + 1)), replace=False))
        omegas = 2.0 * np.pi * np.sort(rng.uniform(0.2, 20.0, index.size))
        interval = float(rng.uniform(1e-3, 0.04))
        leading = int(rng.integers(0, 2))
        ell = rng.normal(size=2 * index.size + 1 - leading)
        full = np.concatenate((np.zeros(leading), ell))
        want_pos, want_vel = _numpy_held_gain(omegas, interval, full)
        m = HeldGainMap(omegas, interval)
        g_pos, g_vel = held_gain(ell, leading, omegas, interval, m.flow, index, size)
        assert np.array_equal(g_pos[0], want_pos[0]) and np.array_equal(g_pos[1 + index], want_pos[1:])
        assert np.array_equal(g_vel[index], want_vel)
        inactive = np.setdiff1d(np.arange(size), index)
        assert not g_pos[1 + inactive].any() and not g_vel[inactive].any()
        assert np.array_equal(np.concatenate(m(full)), np.concatenate((want_pos, want_vel)))


def test_gain_partial_sums_are_the_cumsums_in_the_given_order_exactly():
    """gain_partial_sums (the exact model's gain sums): np.cumsum of the gains with the
    oscillators permuted (the constant first), and [0, cumsum] of the velocity gains."""
    from regulator_pkg.core.harmonic_kernels import gain_partial_sums, held_gain, held_gain_and_sums
    from regulator_pkg.core.observer_design import HeldGainMap

    rng = np.random.default_rng(55)
    for _ in range(20):
        n = int(rng.integers(1, 30))
        g_pos, g_vel = rng.normal(size=n + 1), rng.normal(size=n)
        order = rng.permutation(n)
        pos_sums, vel_sums = gain_partial_sums(g_pos, g_vel, order)
        assert np.array_equal(pos_sums, np.cumsum(g_pos[np.r_[0, 1 + order]]))
        assert np.array_equal(vel_sums, np.concatenate(([0.0], np.cumsum(g_vel[order]))))
    # held_gain_and_sums: the two in one call
    omegas = 2.0 * np.pi * np.array([1.0, 2.0, 3.5])
    flow = HeldGainMap(omegas, 0.01).flow
    ell, index, order = rng.normal(size=7), np.array([0, 2, 3]), np.array([3, 0, 1, 2])
    got = held_gain_and_sums(ell, 0, omegas, 0.01, flow, index, 4, order)
    g_pos, g_vel = held_gain(ell, 0, omegas, 0.01, flow, index, 4)
    for a, b in zip(got, (g_pos, g_vel, *gain_partial_sums(g_pos, g_vel, order)), strict=True):
        assert np.array_equal(a, b)


def test_stack_state_and_position_sum_equal_numpy_exactly():
    """stack_state = np.vstack((w, v + u_w, u_v)) and position_sum = pos.sum(axis=0) (numpy adds
    the rows in order too), bit for bit."""
    from regulator_pkg.core.harmonic_kernels import position_sum, stack_state

    rng = np.random.default_rng(56)
    for _ in range(20):
        _, stacked, pos, corr_pos, corr_vel, vel = _state(rng)
        assert np.array_equal(stack_state(pos, vel, corr_pos, corr_vel), stacked)
        assert position_sum(pos) == tuple(pos.sum(axis=0).tolist())
