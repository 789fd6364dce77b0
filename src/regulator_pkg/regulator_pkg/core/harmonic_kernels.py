"""The harmonic observer's output at a control step, its flow between samples and its Kalman
start's Riccati step, compiled (numba, no fast-math).

``HarmonicObserver.sums_at`` evaluates the internal model's output and its two time derivatives
in closed form from the anchor state at every control step (eqs. 38-40 need y_ref, dy_ref/dt and
d2y_ref/dt2). In numpy that was a dozen small array operations and a (3, 3N) x (3N, 3) product
(~8 us, the largest single cost of the regulator's step, issue 13); here one loop over the
oscillators. The sums are accumulated oscillator by oscillator, where numpy's product leaves the
order to BLAS: the two agree to rounding (test_harmonic_observer.py: 1e-15 of the output's size).

``propagate`` moves the oscillators' state over an interval (the held correction as input),
element by element as ``exosystem.propagate_stacked``'s numpy expressions did: the same numbers
(test_exosystem.py checks it against ``propagate``).

``riccati_step`` is ``observer_design.TransientKalman.advance`` (one step of the Riccati
recursion at every heart sample while the Kalman start or the adaptive bandwidth runs) with A
applied through its two non-zeros per row (a rotation per oscillator plane): O(n^2) where the two
dense products were O(n^3); the sums are shorter, so the numbers agree to rounding
(test_observer_design.py: 1e-13 of P's size).

The rest of a heart sample's update, each the numpy it replaced element by element (the same
numbers, test_harmonic_kernels.py): ``held_gain`` (the Kalman start's new held gain, scattered to
the active oscillators) with ``gain_partial_sums`` (the exact model's gain sums in the observer's
order) as ``held_gain_and_sums``, ``stack_state`` (``harmonic_sums``' stacked state) and
``position_sum`` (Q w_hat at the anchor). In Python those were a dozen small array operations per
sample; the Riccati step's noise scaling for the adaptive bandwidth is inside ``riccati_step``.

Self-contained (numba's on-disk cache follows this file's changes only). The regulator's
``control_kernels`` inlines ``harmonic_sums`` and records this file's SHA-256 (its test fails after
a change here until that digest is updated).
"""

from __future__ import annotations

import functools
from math import cos, sin

from numba import njit
import numpy as np


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def harmonic_sums(omegas, stacked, pos, corr_pos, dt):
    """Rows (sum, d/dt, d2/dt2) (3, 3) of the internal model's output at dt [s] after the anchor:
    ``stacked`` (3N, 3) is [w_1..w_N; v_1..v_N + u_w; u_v] (the oscillators' anchor state and held
    correction, ``HarmonicObserver._restack``), ``pos``/``corr_pos`` (N+1, 3) the anchor state and
    correction whose row 0 is the constant. Per oscillator, with c = cos(Omega dt), s = sin(Omega dt):

        sum w(t)   = w_0 + dt u_w0 + sum [c w + s/Omega (v + u_w) + (1 - c)/Omega^2 u_v]
        d/dt       = u_w0 + sum [-Omega s w + c (v + u_w) + s/Omega u_v]
        d2/dt2     = sum [-Omega^2 c w - Omega s (v + u_w) + c u_v]
    """
    n = omegas.shape[0]
    out = np.zeros((3, 3))
    for i in range(n):
        om = omegas[i]
        c = cos(om * dt)
        s = sin(om * dt)
        s_om = s / om
        minus_om_s = -om * s
        om_sq = om * om
        free = (1.0 - c) / om_sq
        minus_om_sq_c = -om_sq * c
        for j in range(3):
            w = stacked[i, j]
            v = stacked[n + i, j]
            u = stacked[2 * n + i, j]
            out[0, j] += c * w + s_om * v + free * u
            out[1, j] += minus_om_s * w + c * v + s_om * u
            out[2, j] += minus_om_sq_c * w + minus_om_s * v + c * u
    for j in range(3):
        out[0, j] += pos[0, j] + dt * corr_pos[0, j]
        out[1, j] += corr_pos[0, j]
    return out


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def position_sum(pos):
    """The rows of ``pos`` (N+1, 3) summed in order (Q w_hat at the anchor for the exact model),
    as 3 floats: numpy's ``pos.sum(axis=0)`` adds the rows in order too, the same numbers."""
    s1, s2, s3 = pos[0, 0], pos[0, 1], pos[0, 2]
    for i in range(1, pos.shape[0]):
        s1 += pos[i, 0]
        s2 += pos[i, 1]
        s3 += pos[i, 2]
    return s1, s2, s3


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def stack_state(pos, vel, corr_pos, corr_vel):
    """``harmonic_sums``' (3N, 3) [w_1..w_N; v_1..v_N + u_w; u_v] from the anchor state ``pos``
    (N+1, 3), ``vel`` (N, 3) and held correction ``corr_pos`` (N+1, 3), ``corr_vel`` (N, 3)."""
    n = vel.shape[0]
    stacked = np.empty((3 * n, 3))
    for i in range(n):
        for j in range(3):
            stacked[i, j] = pos[1 + i, j]
            stacked[n + i, j] = vel[i, j] + corr_pos[1 + i, j]
            stacked[2 * n + i, j] = corr_vel[i, j]
    return stacked


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def propagate(ew, ev, fw, fv, pos, vel, dt, pos_input, vel_input, held):
    """(positions (N+1, 3), velocities (N, 3)) after dt [s] of each oscillator's flow (E_w, E_v,
    F_w, F_v of ``exosystem.stacked_flow``: (2, N, 1), row 0 acting on the positions, row 1 on the
    velocities) from ``pos``/``vel``; with ``held`` the correction (``pos_input`` (N+1, 3),
    ``vel_input`` (N, 3)) is held over dt as input (F), the constant moving by dt u_w0."""
    n = vel.shape[0]
    new_pos = np.empty((n + 1, 3))
    new_vel = np.empty((n, 3))
    for j in range(3):
        new_pos[0, j] = pos[0, j] + dt * pos_input[0, j] if held else pos[0, j]
    for i in range(n):
        for j in range(3):
            w, v = pos[i + 1, j], vel[i, j]
            p = ew[0, i, 0] * w + ev[0, i, 0] * v
            q = ew[1, i, 0] * w + ev[1, i, 0] * v
            if held:
                u, a = pos_input[i + 1, j], vel_input[i, j]
                p = p + (fw[0, i, 0] * u + fv[0, i, 0] * a)
                q = q + (fw[1, i, 0] * u + fv[1, i, 0] * a)
            new_pos[i + 1, j] = p
            new_vel[i, j] = q
    return new_pos, new_vel


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def riccati_step(p, ell, q, a_index, a_value, noise, noise_factor, noise_mask, p_inf):
    """One Kalman step P <- A (P - L q P) A^T + N, then L = P q / (q P q + 1) (one output row
    ``q`` (m,), unit measurement noise), A given by its non-zeros: row r of A has
    ``a_value[r, 0]`` at column ``a_index[r, 0]`` and ``a_value[r, 1]`` at ``a_index[r, 1]`` (a
    zero value where the row has one); N = diag(noise (1 + noise_factor noise_mask)) (the
    adaptive bandwidth's scaled noise; factor 0: ``noise``). Returns (P (m, m), L (m,),
    max |P - P_inf|). P - L q P is formed row by row where A takes it, and the product's two
    triangles are symmetrised as they are formed: the same operations as the three-pass form
    (test_observer_design.py), two (m, m) temporaries fewer (every heart sample runs it)."""
    m = q.shape[0]
    qp = np.zeros(m)  # q P
    for i in range(m):
        if q[i] != 0.0:
            for j in range(m):
                qp[j] += q[i] * p[i, j]
    rows = np.empty((m, m))  # A (P - L q P)
    for i in range(m):
        c0, c1 = a_index[i, 0], a_index[i, 1]
        v0, v1 = a_value[i, 0], a_value[i, 1]
        l0, l1 = ell[c0], ell[c1]
        for j in range(m):
            rows[i, j] = v0 * (p[c0, j] - l0 * qp[j]) + v1 * (p[c1, j] - l1 * qp[j])
    new = np.empty((m, m))  # sym((A post) A^T + N)
    distance = 0.0
    for i in range(m):
        i0, i1 = a_index[i, 0], a_index[i, 1]
        u0, u1 = a_value[i, 0], a_value[i, 1]
        for j in range(i, m):
            j0, j1 = a_index[j, 0], a_index[j, 1]
            v0, v1 = a_value[j, 0], a_value[j, 1]
            upper = v0 * rows[i, j0] + v1 * rows[i, j1]  # ((A post) A^T)[i, j]
            lower = u0 * rows[j, i0] + u1 * rows[j, i1]  # [j, i]
            if i == j:
                added = noise[i] * (1.0 + noise_factor * noise_mask[i])
                upper += added
                lower += added
            value = 0.5 * (upper + lower)
            new[i, j] = value
            new[j, i] = value
            distance = max(distance, abs(value - p_inf[i, j]), abs(value - p_inf[j, i]))
    pq = np.zeros(m)
    for i in range(m):
        for j in range(m):
            pq[i] += new[i, j] * q[j]
    qpq = 0.0
    for i in range(m):
        qpq += q[i] * pq[i]
    gain = pq / (qpq + 1.0)
    return new, gain, distance


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def held_gain(ell, leading, omegas, interval, flow, index, size):
    """``observer_design.held_gain`` of the filter gain ``ell`` (``leading`` zeros before it: the
    constant not estimated) over the m active oscillators ``omegas`` (m,), with ``flow`` (7, m)
    their per-plane constants (``HeldGainMap``: cos, sin/Omega, -Omega sin, F11, F12, -F21, F22 and
    det F in row 7 folded as below), scattered to oscillators ``index`` (m,) of ``size``:
    (g_pos (size+1,), g_vel (size,)), zero where inactive. Element by element as HeldGainMap's
    numpy did: the same numbers."""
    m = omegas.shape[0]
    g_pos = np.zeros(size + 1)
    g_vel = np.zeros(size)
    g_pos[0] = (ell[0] if leading == 0 else 0.0) / interval
    for i in range(m):
        c, s_over, minus_om_s = flow[0, i], flow[1, i], flow[2, i]
        f11, f12, minus_f21, f22, det = flow[3, i], flow[4, i], flow[5, i], flow[6, i], flow[7, i]
        lw = ell[1 + i - leading]
        lv = ell[1 + m + i - leading] * omegas[i]
        aw = c * lw + s_over * lv
        av = minus_om_s * lw + c * lv
        g_pos[1 + index[i]] = (f22 * aw - f12 * av) / det
        g_vel[index[i]] = (minus_f21 * aw + f11 * av) / det
    return g_pos, g_vel


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def gain_partial_sums(g_pos, g_vel, order):
    """The exact model's partial sums of the gains (``internal_model.observer_correction``'s
    arguments) with the oscillators taken in ``order`` (N,) (the constant first): (cumsum of
    g_pos in that order (N+1,), [0, cumsum of g_vel in that order] (N+1,)), summed in sequence
    as np.cumsum does: the same numbers."""
    n = g_vel.shape[0]
    pos_sums = np.empty(n + 1)
    vel_sums = np.empty(n + 1)
    total = g_pos[0]
    pos_sums[0] = total
    vel_total = 0.0
    vel_sums[0] = 0.0
    for i in range(n):
        total += g_pos[1 + order[i]]
        pos_sums[1 + i] = total
        vel_total += g_vel[order[i]]
        vel_sums[1 + i] = vel_total
    return pos_sums, vel_sums


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def held_gain_and_sums(ell, leading, omegas, interval, flow, index, size, order):
    """``held_gain`` and its ``gain_partial_sums`` in ``order`` in one call (the Kalman start's
    new gain at every heart sample): (g_pos, g_vel, position gain sums, velocity gain sums)."""
    g_pos, g_vel = held_gain(ell, leading, omegas, interval, flow, index, size)
    pos_sums, vel_sums = gain_partial_sums(g_pos, g_vel, order)
    return g_pos, g_vel, pos_sums, vel_sums


def sparse_rows(a):
    """``riccati_step``'s (a_index, a_value) of a matrix with at most two non-zeros per row."""
    m = a.shape[0]
    index = np.zeros((m, 2), dtype=np.int64)
    value = np.zeros((m, 2))
    for r in range(m):
        (columns,) = np.nonzero(a[r])
        if columns.size > 2:
            raise ValueError(f'sparse_rows: row {r} of A has {columns.size} non-zeros (at most 2)')
        for slot, c in enumerate(columns.tolist()):
            index[r, slot], value[r, slot] = c, a[r, c]
        if columns.size == 1:
            index[r, 1] = columns[0]
    return index, value


@functools.cache
def warm_up() -> None:
    """Compile the kernels (or load them from numba's cache) for the observer's argument types,
    once per process (the observer calls it when built: no control step pays for it)."""
    rows = np.zeros((3, 3))
    harmonic_sums(np.ones(1), rows, rows, rows, 0.0)
    stack_state(rows[:2], rows[:1], rows[:2], rows[:1])
    position_sum(rows)
    flow = np.zeros((2, 1, 1))
    propagate(flow, flow, flow, flow, rows[:2], rows[:1], 0.0, rows[:2], rows[:1], True)
    index, value = sparse_rows(np.eye(3))
    riccati_step(np.eye(3), np.zeros(3), np.ones(3), index, value, np.zeros(3), 0.0, np.ones(3), np.eye(3))
    g_pos, g_vel = held_gain(np.zeros(3), 0, np.ones(1), 1.0, np.ones((8, 1)), np.zeros(1, np.int64), 1)
    gain_partial_sums(g_pos, g_vel, np.zeros(1, np.int64))
    held_gain_and_sums(
        np.zeros(3), 0, np.ones(1), 1.0, np.ones((8, 1)), np.zeros(1, np.int64), 1, np.zeros(1, np.int64)
    )


__all__ = [
    'gain_partial_sums',
    'harmonic_sums',
    'held_gain',
    'held_gain_and_sums',
    'position_sum',
    'propagate',
    'riccati_step',
    'sparse_rows',
    'stack_state',
    'warm_up',
]
