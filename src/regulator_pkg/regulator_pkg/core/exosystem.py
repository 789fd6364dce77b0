"""Exosystem of eqs. (16)-(18): a constant plus N harmonic oscillators per Cartesian axis.

State layout used throughout the regulator core (one column per axis x, y, z)::

    positions  (N + 1, 3): row 0 = w_0 (the constant), row i = w_i (harmonic i)
    velocities (N, 3):     row i - 1 = w_{N+i} = d/dt w_i

so that eq. (17) reads  dw_0/dt = 0,  dw_i/dt = w_{N+i},  dw_{N+i}/dt = -Omega_i^2 w_i,  and eq. (18)
y_ref = Q w = w_0 + w_1 + ... + w_N.

The harmonic frequencies Omega_i come from the estimated fundamentals (eq. 2):
i w_r (i = 1..N_r), j w_c (j = 1..N_c), m w_c - w_r and m w_c + w_r (m = 1..N_h), then, last, the
cardiac harmonics that run only without breathing, j w_c (j = N_c + 1..N_c0, N_c0 =
``n_cardiac_without_breathing``; not in the paper).

Also here: the closed-form flow of each oscillator over a time step (exact, no integrator), and the
observer gain G_0 of the proof of the claim (sigma(S - G_0 Q) in the open left half plane),
computed with the modal (residue) formula, which stays accurate for high model orders where
generic pole placement loses precision.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.linalg import expm

from .harmonic_kernels import propagate as _compiled_propagate


@dataclass(frozen=True)
class ExosystemParams:
    """Harmonic content of the exosystem (eq. 2 / eq. 17).

    Attributes:
        n_respiratory: N_r, respiratory harmonics i w_r, i = 1..N_r.
        n_cardiac: N_c, cardiac harmonics j w_c, j = 1..N_c.
        n_coupled: N_h, coupled pairs m w_c -+ w_r, m = 1..N_h (N_h <= N_c, as in section II).
        n_cardiac_without_breathing: N_c0, the cardiac harmonics when the heart does not breathe:
            j w_c, j = N_c + 1..N_c0, are oscillators of their own (last in the state), used only
            while the respiratory and coupled ones are out because the estimator reports no
            breathing (``frequency_selection``: ``absent``). At most N_c (0, the default): none.
        min_separation: oscillators closer than this [rad/s] (or closer than this to 0, the
            constant) are merged into one: the pair is unobservable (eq. 17 with equal Omega).
    """

    n_respiratory: int = 4
    n_cardiac: int = 6
    n_coupled: int = 3
    min_separation: float = 0.2
    n_cardiac_without_breathing: int = 0

    def __post_init__(self) -> None:
        for name in ('n_respiratory', 'n_cardiac', 'n_coupled', 'n_cardiac_without_breathing'):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise ValueError(f'ExosystemParams.{name} must be a non-negative integer, got {value!r}')
            object.__setattr__(self, name, int(value))
        if self.n_coupled > self.n_cardiac:
            raise ValueError(
                f'ExosystemParams.n_coupled ({self.n_coupled}) must not exceed n_cardiac ({self.n_cardiac}), '
                'as in section II of the paper'
            )
        if self.n_base_harmonics == 0:
            raise ValueError('ExosystemParams: n_respiratory + n_cardiac + 2 n_coupled must be at least 1')
        if not (math.isfinite(self.min_separation) and self.min_separation > 0.0):
            raise ValueError(
                f'ExosystemParams.min_separation must be a positive frequency in rad/s, got {self.min_separation!r}'
            )

    @property
    def n_base_harmonics(self) -> int:
        """N_r + N_c + 2 N_h: the oscillators of eq. (2), first in the state."""
        return self.n_respiratory + self.n_cardiac + 2 * self.n_coupled

    @property
    def n_without_breathing(self) -> int:
        """The cardiac harmonics used only without breathing: max(0, N_c0 - N_c)."""
        return max(0, self.n_cardiac_without_breathing - self.n_cardiac)

    @property
    def n_harmonics(self) -> int:
        """N = N_r + N_c + 2 N_h (+ max(0, N_c0 - N_c)): the number of oscillators per axis."""
        return self.n_base_harmonics + self.n_without_breathing

    def labels(self) -> list[str]:
        """Human-readable names of the oscillators, in state order."""
        out = [f'{i} w_r' for i in range(1, self.n_respiratory + 1)]
        out += [f'{j} w_c' for j in range(1, self.n_cardiac + 1)]
        for m in range(1, self.n_coupled + 1):
            out += [f'{m} w_c - w_r', f'{m} w_c + w_r']
        out += [f'{j} w_c' for j in range(self.n_cardiac + 1, self.n_cardiac + self.n_without_breathing + 1)]
        return out


def harmonic_frequencies(w_r: float, w_c: float, params: ExosystemParams) -> np.ndarray:
    """Omega_i [rad/s] of eq. (17) in state order (see ``ExosystemParams.labels``).

    A coupled term m w_c - w_r below zero is the same oscillator as its absolute value.
    """
    omegas = [i * w_r for i in range(1, params.n_respiratory + 1)]
    omegas += [j * w_c for j in range(1, params.n_cardiac + 1)]
    for m in range(1, params.n_coupled + 1):
        omegas += [abs(m * w_c - w_r), m * w_c + w_r]
    top = params.n_cardiac + params.n_without_breathing
    omegas += [j * w_c for j in range(params.n_cardiac + 1, top + 1)]
    return np.array(omegas, dtype=float)


def active_oscillators(omegas: np.ndarray, min_separation: float) -> np.ndarray:
    """Mask of the oscillators kept (bool (N,)): the first of each group closer than
    ``min_separation`` is kept, later ones, and any within ``min_separation`` of 0, are merged."""
    active = np.ones(omegas.shape[0], dtype=bool)
    for i, omega in enumerate(omegas):
        if omega < min_separation:
            active[i] = False
            continue
        for j in range(i):
            if active[j] and abs(omega - omegas[j]) < min_separation:
                active[i] = False
                break
    return active


def exosystem_matrices(omegas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S (2N+1, 2N+1) and Q (1, 2N+1) of eqs. (17)-(18) for ONE axis, scalar state order
    [w_0, w_1..w_N, w_{N+1}..w_{2N}] (the 3-axis matrices are kron(S, I_3), kron(Q, I_3))."""
    n = omegas.shape[0]
    s = np.zeros((2 * n + 1, 2 * n + 1))
    s[1 : n + 1, n + 1 :] = np.eye(n)
    s[n + 1 :, 1 : n + 1] = -np.diag(omegas**2)
    q = np.zeros((1, 2 * n + 1))
    q[0, : n + 1] = 1.0
    return s, q


def observer_gain(
    omegas: np.ndarray, decay_rate: float, active: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis observer gain G_0 = (g_pos (N+1,), g_vel (N,)) placing sigma(S - G_0 Q).

    Every open-loop eigenvalue mu (0 and +-j Omega_i of the active oscillators) moves to
    mu - decay_rate: the estimation error of each harmonic decays like exp(-decay_rate t).
    Inactive (merged) oscillators get zero gain and stay out of the design.

    Modal formula: in modal coordinates (eigenvector of mode i normalised so that its output
    coefficient is 1) the gain of mode i is the residue

        l_i = prod_j (mu_i - p_j) / prod_{j != i} (mu_i - mu_j)
            = decay_rate * prod_{j != i} (mu_i - mu_j + decay_rate) / (mu_i - mu_j),

    a product of O(1) ratios that neither overflows nor cancels for high orders. Mode +j Omega
    has eigenvector (w_i = 1, w_{N+i} = j Omega); the real gain is the sum over conjugate pairs.
    """
    n = omegas.shape[0]
    if active is None:
        active = np.ones(n, dtype=bool)
    if not (math.isfinite(decay_rate) and decay_rate > 0.0):
        raise ValueError(f'observer decay_rate must be positive [1/s], got {decay_rate!r}')
    idx = np.flatnonzero(active)
    mu = np.concatenate(([0.0 + 0.0j], 1j * omegas[idx], -1j * omegas[idx]))
    diff = mu[:, None] - mu[None, :]
    np.fill_diagonal(diff, 1.0)
    ratio = (diff + decay_rate) / diff
    np.fill_diagonal(ratio, 1.0)
    ell = decay_rate * np.prod(ratio, axis=1)
    g_pos = np.zeros(n + 1)
    g_vel = np.zeros(n)
    g_pos[0] = ell[0].real
    ell_plus = ell[1 : 1 + idx.size]
    g_pos[1 + idx] = 2.0 * ell_plus.real
    g_vel[idx] = 2.0 * (1j * omegas[idx] * ell_plus).real
    return g_pos, g_vel


def sampled_observer_radius(
    omegas: np.ndarray,
    g_pos: np.ndarray,
    g_vel: np.ndarray,
    interval: float,
    active: np.ndarray | None = None,
) -> float:
    """Spectral radius of the observer error map over one sensor interval [s] when the error of
    each sample is held until the next (x+ = (E - F G_0 Q) x, E = exp(S T), F = int_0^T exp(S s) ds).

    Below 1 the sampled observer converges; fast continuous poles with many harmonics can push it
    above 1 although sigma(S - G_0 Q) is in the left half plane.
    """
    if active is None:
        active = np.ones(omegas.shape[0], dtype=bool)
    idx = np.flatnonzero(active)
    s, q = exosystem_matrices(omegas[idx])
    g = np.concatenate((g_pos[np.r_[0, 1 + idx]], g_vel[idx]))[:, None]
    m = s.shape[0]
    aug = np.zeros((2 * m, 2 * m))
    aug[:m, :m] = s
    aug[:m, m:] = np.eye(m)
    flow = expm(aug * interval)
    step = flow[:m, :m] - flow[:m, m:] @ g @ q
    return float(np.max(np.abs(np.linalg.eigvals(step))))


def oscillator_flow(omegas: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    """Exact flow over ``dt`` [s] of x' = A x + u (u held constant), A = [[0, 1], [-Omega^2, 0]].

    Returns (e11, e12, e21, e22, f11, f12, f21, f22), each (N,), with
    x(dt) = E x(0) + F u,  E = exp(A dt),  F = int_0^dt exp(A s) ds.
    For the constant w_0: E = 1, F = dt.
    """
    c = np.cos(omegas * dt)
    s = np.sin(omegas * dt)
    s_over = s / omegas
    return (c, s_over, -omegas * s, c, s_over, (1.0 - c) / omegas**2, c - 1.0, s_over)


def propagate(
    positions: np.ndarray,
    velocities: np.ndarray,
    omegas: np.ndarray,
    dt: float,
    pos_input: np.ndarray | None = None,
    vel_input: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exosystem state after ``dt`` [s] (eq. 17), with an optional constant input (observer
    correction) added to dw/dt. Exact for any dt: the flow is rotation in each oscillator plane."""
    e11, e12, e21, e22, f11, f12, f21, f22 = oscillator_flow(omegas, dt)
    pw = positions[1:]
    new_pos = np.empty_like(positions)
    new_pos[0] = positions[0]
    new_pos[1:] = e11[:, None] * pw + e12[:, None] * velocities
    new_vel = e21[:, None] * pw + e22[:, None] * velocities
    if pos_input is not None:
        new_pos[0] += dt * pos_input[0]
        new_pos[1:] += f11[:, None] * pos_input[1:] + f12[:, None] * vel_input
        new_vel += f21[:, None] * pos_input[1:] + f22[:, None] * vel_input
    return new_pos, new_vel


#: ``stacked_flow``'s (E_w, E_v, F_w, F_v).
StackedFlow = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def stacked_flow(omegas: np.ndarray, dt: float) -> StackedFlow:
    """``oscillator_flow`` over ``dt`` [s] arranged for ``propagate_stacked``: (E_w, E_v, F_w, F_v),
    each (2, N, 1), row 0 acting on the positions, row 1 on the velocities (the columns of E and F)."""
    e11, e12, e21, e22, f11, f12, f21, f22 = oscillator_flow(omegas, dt)
    ew, ev, fw, fv = (np.stack(pair)[:, :, None] for pair in ((e11, e21), (e12, e22), (f11, f21), (f12, f22)))
    return ew, ev, fw, fv


def propagate_stacked(
    positions: np.ndarray,
    velocities: np.ndarray,
    flow: StackedFlow,
    dt: float,
    pos_input: np.ndarray | None = None,
    vel_input: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``propagate`` with the flow over ``dt`` given (``stacked_flow(omegas, dt)``, reused while the
    frequencies and dt stay): all oscillators in one compiled pass (``harmonic_kernels.propagate``),
    the same arithmetic element by element, so the same numbers."""
    ew, ev, fw, fv = flow
    if pos_input is None or vel_input is None:
        return _compiled_propagate(ew, ev, fw, fv, positions, velocities, dt, positions, velocities, False)
    return _compiled_propagate(ew, ev, fw, fv, positions, velocities, dt, pos_input, vel_input, True)


__all__ = [
    'ExosystemParams',
    'StackedFlow',
    'active_oscillators',
    'exosystem_matrices',
    'harmonic_frequencies',
    'observer_gain',
    'oscillator_flow',
    'propagate',
    'propagate_stacked',
    'sampled_observer_radius',
    'stacked_flow',
]
