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

Self-contained (numba's on-disk cache follows this file's changes only).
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
def riccati_step(p, ell, q, a_index, a_value, noise, p_inf):
    """One Kalman step P <- A (P - L q P) A^T + diag(noise), then L = P q / (q P q + 1) (one
    output row ``q`` (m,), unit measurement noise), A given by its non-zeros: row r of A has
    ``a_value[r, 0]`` at column ``a_index[r, 0]`` and ``a_value[r, 1]`` at ``a_index[r, 1]`` (a
    zero value where the row has one). Returns (P (m, m), L (m,), max |P - P_inf|)."""
    m = q.shape[0]
    qp = np.zeros(m)  # q P
    for i in range(m):
        if q[i] != 0.0:
            for j in range(m):
                qp[j] += q[i] * p[i, j]
    post = np.empty((m, m))  # P - L (q P)
    for i in range(m):
        for j in range(m):
            post[i, j] = p[i, j] - ell[i] * qp[j]
    rows = np.empty((m, m))  # A post
    for i in range(m):
        c0, c1 = a_index[i, 0], a_index[i, 1]
        v0, v1 = a_value[i, 0], a_value[i, 1]
        for j in range(m):
            rows[i, j] = v0 * post[c0, j] + v1 * post[c1, j]
    out = np.empty((m, m))  # (A post) A^T
    for j in range(m):
        c0, c1 = a_index[j, 0], a_index[j, 1]
        v0, v1 = a_value[j, 0], a_value[j, 1]
        for i in range(m):
            out[i, j] = v0 * rows[i, c0] + v1 * rows[i, c1]
    for i in range(m):
        out[i, i] += noise[i]
    new = np.empty((m, m))
    distance = 0.0
    for i in range(m):
        for j in range(m):
            value = 0.5 * (out[i, j] + out[j, i])
            new[i, j] = value
            distance = max(distance, abs(value - p_inf[i, j]))
    pq = np.zeros(m)
    for i in range(m):
        for j in range(m):
            pq[i] += new[i, j] * q[j]
    qpq = 0.0
    for i in range(m):
        qpq += q[i] * pq[i]
    gain = pq / (qpq + 1.0)
    return new, gain, distance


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
    flow = np.zeros((2, 1, 1))
    propagate(flow, flow, flow, flow, rows[:2], rows[:1], 0.0, rows[:2], rows[:1], True)
    index, value = sparse_rows(np.eye(3))
    riccati_step(np.eye(3), np.zeros(3), np.ones(3), index, value, np.zeros(3), np.eye(3))


__all__ = ['harmonic_sums', 'propagate', 'riccati_step', 'sparse_rows', 'warm_up']
