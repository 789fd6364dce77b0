"""Coupled dual Fourier series of the heart POI motion, paper eq. (2), with its Jacobian.

One axis of the POI motion is

    f(t; x) = c + sum_{i=1}^{N_r} [a_{r,i} sin(i w_r t)        + b_{r,i} cos(i w_r t)]
                + sum_{j=1}^{N_c} [a_{c,j} sin(j w_c t)        + b_{c,j} cos(j w_c t)]
                + sum_{m=1}^{N_h} [a_{h1,m} sin((m w_c - w_r) t) + b_{h1,m} cos((m w_c - w_r) t)]
                + sum_{n=1}^{N_h} [a_{h2,n} sin((n w_c + w_r) t) + b_{h2,n} cos((n w_c + w_r) t)]

with t = k dT [s] and w_r, w_c [rad/s]; the paper writes the same series in the sample index k with
w dT as unknowns, which is the same function. The parameter vector follows the paper's ordering
(eq. 2's x, with w in rad/s instead of w dT):

    x = [w_r, w_c, c, a_r (N_r), a_c (N_c), a_h1 (N_h), a_h2 (N_h),
                      b_r (N_r), b_c (N_c), b_h1 (N_h), b_h2 (N_h)]

The three axes share (w_r, w_c) and each has its own linear coefficients and, if wanted, its own
orders (``heart_position``). ``design_matrix`` gives the linear part A(w) so that
f = A(w) @ x[2:]; ``fast_design_matrix`` is the same matrix by complex recurrences, which the
frequency estimator's variable projection uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class HeartModelParams:
    """Orders of the coupled dual Fourier series (eq. 2) of one axis.

    Attributes:
        n_r: respiratory harmonics N_r (>= 1).
        n_c: cardiac harmonics N_c (>= 1).
        n_h: coupled pairs N_h (m w_c - w_r and m w_c + w_r, m = 1..N_h); 0 <= N_h <= N_c (paper).
    """

    n_r: int = 2
    n_c: int = 3
    n_h: int = 1

    def __post_init__(self) -> None:
        for name in ('n_r', 'n_c', 'n_h'):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise ValueError(f'HeartModelParams.{name} must be an integer, got {value!r}')
        if self.n_r < 1:
            raise ValueError(f'HeartModelParams.n_r must be >= 1, got {self.n_r}')
        if self.n_c < 1:
            raise ValueError(f'HeartModelParams.n_c must be >= 1, got {self.n_c}')
        if not 0 <= self.n_h <= self.n_c:
            raise ValueError(
                f'HeartModelParams.n_h must be in [0, n_c={self.n_c}] (paper, eq. 2), got {self.n_h}'
            )

    @property
    def n_frequencies(self) -> int:
        """Number of sinusoids (harmonics) in the series: N_r + N_c + 2 N_h."""
        return self.n_r + self.n_c + 2 * self.n_h

    @property
    def n_linear(self) -> int:
        """Linear coefficients per axis: 1 + 2 (N_r + N_c + 2 N_h)."""
        return 1 + 2 * self.n_frequencies

    @property
    def n_parameters(self) -> int:
        """Length of one axis' x: 2 frequencies + linear coefficients."""
        return 2 + self.n_linear

    def multipliers(self) -> tuple[np.ndarray, np.ndarray]:
        """(alpha, beta) (n_frequencies,): harmonic k has frequency alpha_k w_r + beta_k w_c."""
        return self._multipliers

    @cached_property
    def _multipliers(self) -> tuple[np.ndarray, np.ndarray]:
        alpha = np.concatenate(
            [np.arange(1, self.n_r + 1), np.zeros(self.n_c), -np.ones(self.n_h), np.ones(self.n_h)]
        )
        beta = np.concatenate(
            [
                np.zeros(self.n_r),
                np.arange(1, self.n_c + 1),
                np.arange(1, self.n_h + 1),
                np.arange(1, self.n_h + 1),
            ]
        )
        alpha = alpha.astype(float)
        beta = beta.astype(float)
        alpha.flags.writeable = False
        beta.flags.writeable = False
        return alpha, beta

    def harmonic_frequencies(self, w_r: float, w_c: float) -> np.ndarray:
        """Frequencies [rad/s] of the series' sinusoids, in x's order (r, c, h1, h2)."""
        alpha, beta = self.multipliers()
        return alpha * w_r + beta * w_c


def design_matrix(
    t: np.ndarray, w_r: float, w_c: float, params: HeartModelParams, with_derivatives: bool = False
):
    """Linear part of eq. (2): A (n, n_linear) with f(t) = A @ [c, a..., b...].

    Columns: 1, sin(w_k t) for every harmonic k, cos(w_k t) for every harmonic k.
    With ``with_derivatives`` also returns dA/dw_r and dA/dw_c (same shape).

    Args:
        t: sample times [s] (n,).
        w_r, w_c: respiratory and cardiac frequencies [rad/s].
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    alpha, beta = params.multipliers()
    freqs = alpha * w_r + beta * w_c
    phase = np.multiply.outer(t, freqs)
    s = np.sin(phase)
    c = np.cos(phase)
    nf = freqs.shape[0]
    A = _linear_columns(s, c)
    if not with_derivatives:
        return A
    tc = t[:, None] * c
    ts = t[:, None] * s
    dA_r = np.zeros_like(A)
    dA_c = np.zeros_like(A)
    dA_r[:, 1 : 1 + nf] = tc * alpha
    dA_r[:, 1 + nf :] = -ts * alpha
    dA_c[:, 1 : 1 + nf] = tc * beta
    dA_c[:, 1 + nf :] = -ts * beta
    return A, dA_r, dA_c


def fast_design_matrix(t: np.ndarray, w_r: float, w_c: float, params: HeartModelParams) -> np.ndarray:
    """``design_matrix`` by complex recurrences: two exponentials instead of 2 (N_r + N_c + 2 N_h)
    sines and cosines (z_r^i, z_c^j, z_c^m conj(z_r), z_c^m z_r); equal to it within a few 1e-15
    (tested). The frequency estimator's variable projection evaluates it at every LM trial.

    Args:
        t: sample times [s] (n,), best centred on the window (the recurrence error grows with |t|).
        w_r, w_c: respiratory and cardiac frequencies [rad/s].
    """
    n = t.shape[0]
    z_r = np.exp(1j * w_r * t)
    z_c = np.exp(1j * w_c * t)
    nf = params.n_frequencies
    Z = np.empty((n, nf), dtype=complex)
    Z[:, 0] = z_r
    for i in range(1, params.n_r):
        Z[:, i] = Z[:, i - 1] * z_r
    k = params.n_r
    Z[:, k] = z_c
    for j in range(1, params.n_c):
        Z[:, k + j] = Z[:, k + j - 1] * z_c
    z_r_conj = np.conj(z_r)
    for m in range(params.n_h):
        Z[:, k + params.n_c + m] = Z[:, k + m] * z_r_conj
        Z[:, k + params.n_c + params.n_h + m] = Z[:, k + m] * z_r
    return _linear_columns(Z.imag, Z.real)


def _linear_columns(sines: np.ndarray, cosines: np.ndarray) -> np.ndarray:
    """[1, sin(w_k t)..., cos(w_k t)...] (n, 1 + 2 n_frequencies): the column order of x[2:]."""
    n, nf = sines.shape
    A = np.empty((n, 1 + 2 * nf))
    A[:, 0] = 1.0
    A[:, 1 : 1 + nf] = sines
    A[:, 1 + nf :] = cosines
    return A


def _split(x: np.ndarray, params: HeartModelParams) -> tuple[float, float, np.ndarray]:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape[0] != params.n_parameters:
        raise ValueError(
            f'heart model: x has {x.shape[0]} entries, orders {params} need {params.n_parameters}'
        )
    return float(x[0]), float(x[1]), x[2:]


def fourier_series(t: np.ndarray, x: np.ndarray, params: HeartModelParams) -> np.ndarray:
    """f(t; x) of eq. (2) for one axis [m] at times t [s] (n,)."""
    w_r, w_c, coeffs = _split(x, params)
    return design_matrix(t, w_r, w_c, params) @ coeffs


def fourier_series_jacobian(t: np.ndarray, x: np.ndarray, params: HeartModelParams) -> np.ndarray:
    """D = df/dx (n, n_parameters) of eq. (2) for one axis: the Jacobian the LM step of eq. (5) uses."""
    w_r, w_c, coeffs = _split(x, params)
    A, dA_r, dA_c = design_matrix(t, w_r, w_c, params, with_derivatives=True)
    D = np.empty((A.shape[0], params.n_parameters))
    D[:, 0] = dA_r @ coeffs
    D[:, 1] = dA_c @ coeffs
    D[:, 2:] = A
    return D


def heart_position(t: np.ndarray, w_r: float, w_c: float, coefficients, params_per_axis) -> np.ndarray:
    """POI position (n, 3) [m] of the three-axis model: shared (w_r, w_c), per-axis coefficients/orders.

    Args:
        coefficients: three linear coefficient vectors [c, a..., b...] (x without the frequencies).
        params_per_axis: one ``HeartModelParams`` for all axes, or a sequence of three.
    """
    if isinstance(params_per_axis, HeartModelParams):
        params_per_axis = (params_per_axis,) * 3
    if len(params_per_axis) != 3 or len(coefficients) != 3:
        raise ValueError('heart_position: need three axes of coefficients and orders')
    t = np.asarray(t, dtype=float).reshape(-1)
    out = np.empty((t.shape[0], 3))
    for axis, (coeffs, params) in enumerate(zip(coefficients, params_per_axis, strict=True)):
        out[:, axis] = fourier_series(
            t, np.concatenate([[w_r, w_c], np.asarray(coeffs, dtype=float)]), params
        )
    return out
