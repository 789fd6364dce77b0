"""Observer gain design for the sampled exosystem (eqs. 16-18, 43): a steady-state discrete-time
Kalman filter, the checks every design passes before use, and the Nyquist exclusion.

The paper's observer (eq. 43) needs sigma(S - G_0 Q) in the open left half plane; the modal design
(``exosystem.observer_gain``) shifts every pole left by the same decay rate, which with one output
per axis forces gains that grow roughly like decay^(2N) (issue 9: 2.4e9 for 16 harmonics at
10 1/s). Here instead, per axis and per sensor interval T:

* Sampled exosystem: x_{k+1} = A x_k + n_k, y_k = Q x_k + v_k with A = exp(S T) (a rotation by
  Omega_i T in each oscillator plane, the constant unchanged). Designed in the scaled coordinates
  (w_i, v_i / Omega_i), where A is orthogonal, so the Riccati equation is well conditioned.
* Process noise n_k: white, isotropic in those coordinates, continuous intensity q_0 = d^2 r T for
  the constant and q_i = 2 d^2 r T per oscillator plane (d = ``decay_rate``): a constant observed
  alone would get an estimation bandwidth of d [1/s], an isolated harmonic (whose measured
  projection carries half its phasor) about the same. Measurement noise variance r = 1: only the
  ratio matters for the gain.
* Steady-state Kalman filter: P from the discrete algebraic Riccati equation (its stabilising
  solution by doubling, ``stabilising_riccati``), filter gain L = P Q^T (Q P Q^T + r)^-1, so the a-priori
  error map A (I - L Q) is stable whenever (A, Q) is observable (distinct frequencies, all below
  Nyquist) -- by construction, for every decay rate and model order -- and Q L < 1: at most the
  whole innovation is passed on, never amplified.
* Held correction: the regulator holds each sample's correction u = g e over the interval
  (``harmonic_observer``); g = F^-1 A L with F = int_0^T exp(S s) ds makes the state at the next
  sample exactly A (x + L e), the Kalman predictor.

``check_design`` computes what every design (Kalman or modal) must satisfy before use: the spectral
radius of the sampled error map E - F g Q below exp(-MIN_DECAY_RATE T) and a bounded noise gain:
the RMS of the harmonics' position-state errors per unit RMS of white measurement noise (discrete
Lyapunov equation). It is the state, not only the output, that matters: the exact internal model
maps every partial sum of the harmonics through the inverse kinematics (eq. 35), and the modal
design's huge gains make states of metres that cancel in the output (issue 9). ``nyquist_mask`` leaves out the oscillators within ``margin`` of the Nyquist frequency.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numpy as np
from scipy.linalg import LinAlgError, solve_discrete_lyapunov
from scipy.linalg.lapack import dgesv

from .exosystem import observer_gain, oscillator_flow
from .harmonic_kernels import held_gain as held_gain_kernel
from .harmonic_kernels import held_gain_and_sums, riccati_step, sparse_rows

#: Every error mode of a usable design decays at least this fast [1/s] (an unobservable pair --
#: coinciding oscillators -- sits on the unit circle and fails).
MIN_DECAY_RATE = 0.01
#: largest relative residual of the noise gain's Lyapunov solution (``check_design``)
LYAPUNOV_TOLERANCE = 1e-6
#: A failed design is retried with the decay rate halved this many times before the constant alone.
DESIGN_ATTEMPTS = 4
#: ``stabilising_riccati``: doublings at most (2^64 Riccati steps) and the relative change of the
#: last one that counts as settled
DOUBLINGS = 64
RICCATI_TOLERANCE = 1e-14
#: an error-map eigenvalue within this of the unit circle is on it (an unobservable mode is a
#: rotation: radius 1 - 2e-16 in floating point; the slowest designed mode, the drift's, ~1 - 1e-5)
UNIT_CIRCLE_MARGIN = 1e-12


class DesignError(ValueError):
    """A gain design failed or did not pass its checks (message says which)."""


@dataclass(frozen=True)
class DesignCheck:
    """What ``check_design`` measured: spectral radius of the sampled error map and the noise gain."""

    radius: float
    noise_gain: float


def nyquist_mask(omegas: np.ndarray, interval: float, margin: float) -> np.ndarray:
    """Mask (bool (N,)) of the oscillators below ``margin`` x the Nyquist frequency pi / interval."""
    return np.asarray(omegas, dtype=float) < margin * math.pi / interval


def sampled_exosystem(omegas: np.ndarray, interval: float) -> tuple[np.ndarray, np.ndarray]:
    """A = exp(S T) and Q of ONE axis in the scaled state [w_0, w_1..w_N, v_1/Omega_1..v_N/Omega_N]
    (A orthogonal: a rotation by Omega_i T in each plane)."""
    n = omegas.shape[0]
    c, s = np.cos(omegas * interval), np.sin(omegas * interval)
    a = np.zeros((2 * n + 1, 2 * n + 1))
    a[0, 0] = 1.0
    i = np.arange(n)
    a[1 + i, 1 + i] = c
    a[1 + i, 1 + n + i] = s
    a[1 + n + i, 1 + i] = -s
    a[1 + n + i, 1 + n + i] = c
    q = np.zeros((1, 2 * n + 1))
    q[0, : n + 1] = 1.0
    return a, q


#: Reference frequency of ``process_noise``'s scaling [rad/s] (1 Hz).
REFERENCE_FREQUENCY = 2.0 * math.pi


def process_noise(
    omegas: np.ndarray,
    interval: float,
    decay_rate: float,
    exponent: float = 0.0,
    drift_bandwidth: float | None = None,
) -> np.ndarray:
    """Diagonal of the per-sample process noise in the scaled state (measurement noise 1): the
    constant d^2 T^2, each oscillator plane 2 (d (Omega_i / REFERENCE_FREQUENCY)^p)^2 T^2, i.e.
    bandwidth d for the constant and d (Omega / 1 Hz)^p for a harmonic (p = ``exponent``: with
    p = 1 the bandwidth grows with the frequency, as the phase jitter of a varying heart rate does,
    j x that of the fundamental for the j-th harmonic).

    ``drift_bandwidth`` b [1/s] (not None): the LAST oscillator is the drift, a slow oscillator
    (Omega_d << b) driven in its velocity only, v' = -Omega_d^2 w + n with n of intensity b^4 T:
    nearly an integrated random walk, whose steady-state filter follows any slow motion (the
    breathing the model does not hold yet, a trend) as a critically damped second-order loop of
    natural frequency b -- lag ~ (omega / b)^2 instead of the constant's omega / b. In the scaled
    coordinate v / Omega_d that is b^4 T^2 / Omega_d^2 per sample, nothing on w."""
    base = decay_rate * decay_rate * interval * interval
    plane = 2.0 * base * (omegas / REFERENCE_FREQUENCY) ** (2.0 * exponent)
    plane_w, plane_v = plane.copy(), plane.copy()
    if drift_bandwidth is not None and omegas.shape[0]:
        b2t = drift_bandwidth * drift_bandwidth * interval
        plane_w[-1] = 0.0
        plane_v[-1] = b2t * b2t / (omegas[-1] * omegas[-1])
    return np.concatenate(([base], plane_w, plane_v))


def kalman_covariance(
    omegas: np.ndarray,
    interval: float,
    decay_rate: float,
    exponent: float = 0.0,
    drift_bandwidth: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(P, L): the a-priori steady-state covariance (DARE) and filter gain in the scaled state of
    ``sampled_exosystem``, measurement noise variance 1. Raises ``DesignError`` if the Riccati
    equation has no stabilising solution (e.g. coinciding or aliased oscillators).

    Memoized on the arguments (a design solves it for the gain, its Kalman start again for P;
    copies are returned)."""
    p, gain = _kalman_covariance_memo(
        np.asarray(omegas, dtype=float).tobytes(), interval, decay_rate, exponent, drift_bandwidth
    )
    return p.copy(), gain.copy()


@functools.lru_cache(maxsize=8)
def _kalman_covariance_memo(
    omegas_bytes: bytes, interval: float, decay_rate: float, exponent: float, drift_bandwidth: float | None
) -> tuple[np.ndarray, np.ndarray]:
    return _kalman_covariance(np.frombuffer(omegas_bytes), interval, decay_rate, exponent, drift_bandwidth)


def _kalman_covariance(
    omegas: np.ndarray,
    interval: float,
    decay_rate: float,
    exponent: float,
    drift_bandwidth: float | None,
) -> tuple[np.ndarray, np.ndarray]:
    if not (math.isfinite(decay_rate) and decay_rate > 0.0):
        raise DesignError(f'observer decay_rate must be positive [1/s], got {decay_rate!r}')
    if not (math.isfinite(interval) and interval > 0.0):
        raise DesignError(f'sensor interval must be positive [s], got {interval!r}')
    a, q = sampled_exosystem(omegas, interval)
    noise = process_noise(omegas, interval, decay_rate, exponent, drift_bandwidth)
    k = _first_estimated(drift_bandwidth)
    a, q, noise = a[k:, k:], q[:, k:], noise[k:]
    p_red = stabilising_riccati(a, q[0], noise)
    pq = (p_red @ q.T)[:, 0]
    gain = np.zeros(k + pq.shape[0])
    gain[k:] = pq / (float(q[0] @ pq) + 1.0)
    p = np.zeros((gain.shape[0], gain.shape[0]))
    p[k:, k:] = p_red
    return p, gain


def stabilising_riccati(a: np.ndarray, c: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """P of the filter DARE P = A P A^T - A P c^T (c P c^T + 1)^-1 c P A^T + diag(noise) (one
    output row ``c``, unit measurement noise): the stabilising solution, by the structure-
    preserving doubling algorithm (Chu, Fan, Lin and Wang, 2004) on the dual control form:

        A_0 = A^T, G_0 = c^T c, H_0 = diag(noise);  W_k = I + G_k H_k,
        A_{k+1} = A_k W_k^-1 A_k,  G_{k+1} = G_k + A_k W_k^-1 G_k A_k^T,
        H_{k+1} = H_k + A_k^T H_k W_k^-1 A_k  ->  P,

    H_k being the Riccati recursion's iterate after 2^k steps from zero, so the error falls
    quadratically (a mode of closed-loop radius rho is resolved once rho^(2^k) underflows: the
    drift's 1 - 1e-5 per sample within ~25 doublings). ~10x faster than ``scipy.linalg.
    solve_discrete_are`` (QZ on a 2n pencil) here; the two agree to 1e-10 (test_observer_design.py).

    Raises ``DesignError`` when there is no stabilising solution (an unobservable pair: coinciding
    or aliased oscillators): the doubling does not settle within DOUBLINGS, leaves the finite, or
    settles on a P whose error map A (I - L c) keeps a mode on the unit circle.
    """
    n = a.shape[0]
    a_k = a.T.copy()
    g_k = np.outer(c, c)
    h_k = np.diag(noise)
    eye = np.eye(n)
    rhs = np.empty((n, 2 * n))
    for _ in range(DOUBLINGS):
        w = eye + g_k @ h_k
        rhs[:, :n], rhs[:, n:] = a_k, g_k
        # W^-1 A_k, W^-1 G_k: LAPACK's dgesv called directly (np.linalg.solve's is the same
        # routine; its wrapper and the stacking cost a third of the time at n = 34)
        _, _, solved, info = dgesv(w, rhs)
        if info != 0:
            raise DesignError(f'Kalman design failed: I + G H is singular (dgesv info {info})')
        w_a, w_g = solved[:, :n], solved[:, n:]
        h_next = h_k + w_a.T @ h_k @ a_k  # = A_k^T H_k W^-1 A_k: (W^-1)^T H = H W^-1, G and H symmetric
        g_k = g_k + a_k @ w_g @ a_k.T
        a_k = a_k @ w_a
        scale = float(np.abs(h_next).max())
        if not math.isfinite(scale):
            break
        settled = float(np.abs(h_next - h_k).max()) <= RICCATI_TOLERANCE * scale
        h_k = h_next
        if settled:
            p = 0.5 * (h_k + h_k.T)
            pc = p @ c
            closed = a - np.outer(a @ pc / (float(c @ pc) + 1.0), c)  # A (I - L c): the error map
            radius = float(np.max(np.abs(np.linalg.eigvals(closed))))
            if radius < 1.0 - UNIT_CIRCLE_MARGIN:
                return p
            raise DesignError(
                f'Kalman design failed: the Riccati solution leaves an error mode of radius {radius:.9g} '
                '(no stabilising solution: an unobservable or aliased oscillator)'
            )
    raise DesignError('Kalman design failed: the Riccati equation has no stabilising solution')


def _first_estimated(drift_bandwidth: float | None) -> int:
    """With the drift oscillator the constant is not estimated (index 1 is the first estimated
    state): the drift follows every slow deviation from it, and a constant estimated next to a
    slow oscillator would add an error mode that is all but unobservable (it decays at the drift
    frequency's pace, radius ~ 1 - 1e-5 per sample)."""
    return 0 if drift_bandwidth is None else 1


def held_gain(omegas: np.ndarray, interval: float, ell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Held-correction gain (g_pos (N+1,), g_vel (N,)) [1/s, 1/s^2 per unit error] equivalent to
    the filter gain ``ell`` (scaled state of ``sampled_exosystem``): g = F^-1 A L, so holding g e
    over one interval moves the state to A (x + L e)."""
    return HeldGainMap(omegas, interval)(ell)


class HeldGainMap:
    """``held_gain`` for fixed frequencies and interval as a function of ``ell`` alone: the
    per-plane rotation A and F^-1 are evaluated once (``TransientKalman`` maps a new ``ell`` at
    every sample; compiled, ``harmonic_kernels.held_gain``: the same arithmetic, so the same
    numbers as ``held_gain``)."""

    def __init__(self, omegas: np.ndarray, interval: float) -> None:
        self.omegas, self.interval = omegas, interval
        c, s = np.cos(omegas * interval), np.sin(omegas * interval)
        _, _, _, _, f11, f12, f21, f22 = oscillator_flow(omegas, interval)
        #: per plane: cos, sin/Omega, -Omega sin, F11, F12, -F21, F22, det F (``harmonic_kernels.held_gain``)
        self.flow = np.array([c, s / omegas, -omegas * s, f11, f12, -f21, f22, f11 * f22 - f12 * f21])
        self._all = np.arange(omegas.shape[0])

    def __call__(
        self, ell: np.ndarray, leading: int = 0, index: np.ndarray | None = None, size: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(g_pos (N+1,), g_vel (N,)) of ``ell`` (2N+1,); ``leading`` > 0: ``ell`` starts after that
        many zeros (2N+1 - leading,); ``index``/``size``: the N oscillators are those of ``size``
        at ``index``, the others get zero gain ((size+1,), (size,))."""
        if index is None:
            index, size = self._all, self._all.size
        assert size is not None
        return held_gain_kernel(ell, leading, self.omegas, self.interval, self.flow, index, size)


def kalman_gain(
    omegas: np.ndarray,
    interval: float,
    decay_rate: float,
    exponent: float = 0.0,
    drift_bandwidth: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Held-correction gain (g_pos (N+1,), g_vel (N,)) of the steady-state Kalman filter for
    sensor interval ``interval`` [s] (module docstring; ``drift_bandwidth``: ``process_noise``)."""
    _, ell = kalman_covariance(omegas, interval, decay_rate, exponent, drift_bandwidth)
    return held_gain(omegas, interval, ell)


class TransientKalman:
    """The time-varying Kalman gain from a prior covariance down to the steady state (the fast,
    optimal start after engagement or when oscillators join: with a diffuse prior the first
    seconds are a least-squares fit of everything seen since).

    ``gain()`` is the held gain for the next sample; ``advance()`` applies the Riccati step
    P <- A (P - L Q P) A^T + N and returns True once P is within ``tolerance`` (relative, max
    norm) of the steady state ``p_inf``. From a prior P_0 >= P_inf the iterates decrease
    monotonically to P_inf and Q L < 1 at every step."""

    def __init__(
        self,
        omegas: np.ndarray,
        interval: float,
        decay_rate: float,
        p0: np.ndarray,
        exponent: float = 0.0,
        tolerance: float = 0.01,
        drift_bandwidth: float | None = None,
    ) -> None:
        """``p0``: (2N+1,) prior variances of the scaled state (units of the measurement noise
        variance), or a (2N+1, 2N+1) covariance to continue from."""
        self.omegas, self.interval = omegas, interval
        k = self._k = _first_estimated(drift_bandwidth)
        a, q = sampled_exosystem(omegas, interval)
        self._q = q[0, k:]
        self._noise = process_noise(omegas, interval, decay_rate, exponent, drift_bandwidth)[k:]
        # the process noise of a step is noise (1 + factor mask) (``AdaptiveKalman`` scales it)
        self._noise_factor = 0.0
        self._noise_mask = np.ones_like(self._noise)
        self.p_inf = np.ascontiguousarray(
            kalman_covariance(omegas, interval, decay_rate, exponent, drift_bandwidth)[0][k:, k:]
        )
        self._a_rows = sparse_rows(a[k:, k:])  # A's two non-zeros per row, for the compiled step
        if p0.ndim == 2:  # carried over from a running transient (same design)
            self.p = p0.copy()
        else:  # per-state prior variances, never below the steady state
            p0 = p0[k:]
            self.p = self.p_inf + np.diag(np.maximum(p0 - np.diag(self.p_inf), 0.0))
        self._tol = tolerance * float(np.max(np.abs(self.p_inf)))
        self._ell = self._filter_gain()
        self._held_gain = HeldGainMap(omegas, interval)

    def _filter_gain(self) -> np.ndarray:
        pq = self.p @ self._q
        return pq / (float(self._q @ pq) + 1.0)

    def gain(self, index: np.ndarray | None = None, size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The held gain for the next sample (g_pos (N+1,), g_vel (N,)); ``index``/``size``: these
        oscillators are those at ``index`` of ``size`` (``HeldGainMap``)."""
        return self._held_gain(self._ell, self._k, index, size)

    def gain_and_sums(
        self, index: np.ndarray, size: int, order: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``gain(index, size)`` and its partial sums in ``order`` (``harmonic_kernels.
        gain_partial_sums``, the exact internal model's correction needs them) in one compiled call."""
        held = self._held_gain
        return held_gain_and_sums(
            self._ell, self._k, held.omegas, held.interval, held.flow, index, size, order
        )

    def advance(self) -> bool:
        # P <- A (P - L Q P) A^T + N, symmetrised, and the new L: compiled (harmonic_kernels), A by
        # its rotations' non-zeros
        a_index, a_value = self._a_rows
        self.p, self._ell, distance = riccati_step(
            self.p,
            self._ell,
            self._q,
            a_index,
            a_value,
            self._noise,
            self._noise_factor,
            self._noise_mask,
            self.p_inf,
        )
        return distance <= self._tol


def check_design(
    omegas: np.ndarray,
    g_pos: np.ndarray,
    g_vel: np.ndarray,
    interval: float,
    max_noise_gain: float,
    estimate_constant: bool = True,
) -> DesignCheck:
    """Radius of the sampled error map and noise gain of a held-correction gain (ONE axis, active
    oscillators only); ``DesignError`` if the radius is not below 1 or the noise gain exceeds
    ``max_noise_gain`` (or either is not finite). ``estimate_constant`` False (the drift design):
    the constant is not estimated (its gain must be 0) and is left out of the error map."""
    if not estimate_constant and g_pos[0] != 0.0:
        raise DesignError('a design that does not estimate the constant must give it no gain')
    if not (np.all(np.isfinite(g_pos)) and np.all(np.isfinite(g_vel))):
        raise DesignError('observer gain is not finite')
    n = omegas.shape[0]
    e11, e12, e21, e22, f11, f12, f21, f22 = oscillator_flow(omegas, interval)
    m = 2 * n + 1
    step = np.zeros((m, m))  # E = exp(S T)
    step[0, 0] = 1.0
    i = np.arange(n)
    step[1 + i, 1 + i], step[1 + i, 1 + n + i] = e11, e12
    step[1 + n + i, 1 + i], step[1 + n + i, 1 + n + i] = e21, e22
    fg = np.empty(m)  # F g: the held correction's effect over one interval per unit error
    fg[0] = interval * g_pos[0]
    fg[1 : n + 1] = f11 * g_pos[1:] + f12 * g_vel
    fg[n + 1 :] = f21 * g_pos[1:] + f22 * g_vel
    out = np.zeros(m)
    out[: n + 1] = 1.0
    error_map = step - np.outer(fg, out)
    if not estimate_constant:
        error_map, fg = error_map[1:, 1:], fg[1:]
    radius = float(np.max(np.abs(np.linalg.eigvals(error_map))))
    if not (math.isfinite(radius) and radius <= math.exp(-MIN_DECAY_RATE * interval)):
        raise DesignError(
            f'sampled observer error map has spectral radius {radius:.9g}: not below '
            f'exp(-{MIN_DECAY_RATE:g} T) (an error mode that does not decay)'
        )
    try:
        sigma = solve_discrete_lyapunov(error_map, np.outer(fg, fg))
    except (LinAlgError, ValueError) as exc:
        raise DesignError(f'noise gain not computable: {exc}') from None
    # An ill-conditioned map (a modal gain of 1e10: 35 harmonics at 6 1/s) can make the solver
    # return a covariance that does not solve the equation, even an indefinite one (seen: trace < 0,
    # read as noise gain 0): such a design is not checked, so it fails.
    q = np.outer(fg, fg)
    residual = float(np.linalg.norm(error_map @ sigma @ error_map.T - sigma + q))
    size = float(np.linalg.norm(q) + np.linalg.norm(sigma))
    positions = n + 1 if estimate_constant else n
    diagonal = np.diag(sigma)
    variance = float(np.sum(diagonal[:positions]))
    negative = float(-diagonal.min())  # a variance below 0: not a covariance
    if not (
        math.isfinite(residual)
        and residual <= LYAPUNOV_TOLERANCE * size
        and negative <= LYAPUNOV_TOLERANCE * size
    ):
        raise DesignError(
            f'noise gain not computable: the Lyapunov solution is inaccurate (residual {residual:.3g} '
            f'of {size:.3g}, smallest error variance {-negative:.3g})'
        )
    noise_gain = math.sqrt(max(variance, 0.0))
    if not (math.isfinite(noise_gain) and noise_gain <= max_noise_gain):
        raise DesignError(f'observer noise gain {noise_gain:.4g} exceeds the bound {max_noise_gain:g}')
    return DesignCheck(radius, noise_gain)


@dataclass(frozen=True)
class GainDesign:
    """A checked observer gain: ``g_pos`` (N+1,), ``g_vel`` (N,) (zero for inactive oscillators),
    the decay rate it was designed for, its check (None when the interval is still unknown), the
    failures that led to it, and ``constant_only`` when every oscillator had to be left out."""

    g_pos: np.ndarray
    g_vel: np.ndarray
    decay_rate: float
    check: DesignCheck | None
    failures: tuple[str, ...] = ()
    constant_only: bool = False


def _gain(
    method: str,
    omegas: np.ndarray,
    active: np.ndarray,
    interval: float | None,
    decay: float,
    exponent: float,
    drift_bandwidth: float | None = None,
):
    if method == 'modal' or (interval is None and not active.any()):
        return observer_gain(omegas, decay, active)  # (the constant alone: a first-order low-pass)
    if interval is None:
        raise DesignError('the Kalman design needs the sensor interval (fewer than two samples so far)')
    idx = np.flatnonzero(active)
    g_pos = np.zeros(omegas.shape[0] + 1)
    g_vel = np.zeros(omegas.shape[0])
    drift = drift_bandwidth if drift_bandwidth is not None and active[-1] else None
    gp, gv = kalman_gain(omegas[idx], interval, decay, exponent, drift)
    g_pos[0] = gp[0]
    g_pos[1 + idx] = gp[1:]
    g_vel[idx] = gv
    return g_pos, g_vel


def design_gains(
    method: str,
    omegas: np.ndarray,
    active: np.ndarray,
    interval: float | None,
    decay_rate: float,
    max_noise_gain: float,
    exponent: float = 0.0,
    drift_bandwidth: float | None = None,
) -> GainDesign:
    """The observer gain for the active oscillators, checked (``check_design``) when the sensor
    interval [s] is known; a failure is retried with the decay rate halved (``DESIGN_ATTEMPTS``
    times), then the constant alone is designed (``constant_only``). ``drift_bandwidth`` (Kalman
    only): the last oscillator is the drift (``process_noise``), when active; halved with the rest."""
    failures: list[str] = []
    decay = decay_rate
    if method == 'kalman' and interval is None:  # not a failure: the constant until it is known
        active = np.zeros_like(active)
    for use_active in (active, np.zeros_like(active)):
        for _ in range(DESIGN_ATTEMPTS if use_active.any() else 1):
            try:
                drift = None if drift_bandwidth is None else drift_bandwidth * decay / decay_rate
                g_pos, g_vel = _gain(method, omegas, use_active, interval, decay, exponent, drift)
                check = None
                if interval is not None:
                    idx = np.flatnonzero(use_active)
                    check = check_design(
                        omegas[idx],
                        g_pos[np.r_[0, 1 + idx]],
                        g_vel[idx],
                        interval,
                        max_noise_gain,
                        estimate_constant=drift is None or method != 'kalman' or not use_active[-1],
                    )
                return GainDesign(g_pos, g_vel, decay, check, tuple(failures), not use_active.any())
            except (DesignError, ValueError) as exc:
                failures.append(f'{method} design at decay {decay:g} 1/s: {exc}')
                decay *= 0.5
        decay = decay_rate
    raise DesignError('; '.join(failures))


__all__ = [
    'DESIGN_ATTEMPTS',
    'MIN_DECAY_RATE',
    'REFERENCE_FREQUENCY',
    'DesignCheck',
    'DesignError',
    'GainDesign',
    'HeldGainMap',
    'TransientKalman',
    'check_design',
    'design_gains',
    'held_gain',
    'kalman_covariance',
    'kalman_gain',
    'nyquist_mask',
    'process_noise',
    'sampled_exosystem',
]
