"""Fits of (w_r, w_c) to a window of three-axis POI samples (eq. 2), both by ``levenberg_marquardt``.

``varpro_fit``: variable projection -- LM on the free frequencies only, the linear coefficients
of all three axes solved inside by least squares (Kaufman's Jacobian of the projected residual),
Marquardt damping. ``paper_lm_fit``: section IV.A's eq. (5) over all parameters jointly (two
shared frequencies, every axis' linear coefficients), lambda I damping, zero-coefficient start.

Helpers of the varpro tracker: ``FitModel`` (eq. 2's orders, N_r = N_h = 0 allowed: the
cardiac-only model of a heart without breathing), ``linear_fit`` (the best linear coefficients and
cost at fixed frequencies), ``harmonic_amplitudes`` and ``block_average`` (decimation).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from .heart_model import HeartModelParams, design_matrix, fast_design_matrix
from .levenberg_marquardt import CONVERGED, FAILED, levenberg_marquardt, standard_errors


@dataclass(frozen=True)
class FitModel(HeartModelParams):
    """Orders of a fitted eq. (2) model; unlike ``HeartModelParams`` N_r may be 0 (then N_h = 0):
    the cardiac-only model, fitted when there is no breathing. ``fast_design_matrix`` builds
    its columns unchanged (without respiratory and coupled columns)."""

    def __post_init__(self) -> None:
        if self.n_r == 0 and self.n_h == 0 and isinstance(self.n_c, (int, np.integer)) and self.n_c >= 1:
            return
        super().__post_init__()

    @property
    def cardiac_only(self) -> FitModel:
        """The same cardiac order without breathing (N_r = N_h = 0)."""
        return FitModel(0, self.n_c, 0)

    def limited(self, w_r: float, w_c: float, w_max: float) -> FitModel:
        """The largest model of these orders whose sinusoids all stay below ``w_max`` [rad/s] (a
        fraction of the Nyquist frequency of the fitted samples): N_c, N_h, N_r reduced as needed."""
        n_c = max(1, min(self.n_c, int(w_max // max(w_c, 1e-9))))
        if self.n_r == 0:
            return FitModel(0, n_c, 0)
        n_h = min(self.n_h, n_c, max(0, int((w_max - w_r) // max(w_c, 1e-9))))
        n_r = max(1, min(self.n_r, int(w_max // max(w_r, 1e-9))))
        return self if (n_r, n_c, n_h) == (self.n_r, self.n_c, self.n_h) else FitModel(n_r, n_c, n_h)


@dataclass(frozen=True)
class FitResult:
    """One fit of a window: frequencies [rad/s], their standard errors, RMS residual [m], and the
    LM iterations and status ('converged' | 'max_iterations' | 'failed')."""

    w_r: float
    w_c: float
    w_r_std: float
    w_c_std: float
    residual: float
    iterations: int
    status: str

    @property
    def converged(self) -> bool:
        return self.status == CONVERGED


def _failed() -> FitResult:
    return FitResult(math.nan, math.nan, math.inf, math.inf, math.nan, 0, FAILED)


# -- variable projection ----------------------------------------------------------------------
def _projected(
    t: np.ndarray,
    Y: np.ndarray,
    w_r: float,
    w_c: float,
    model: HeartModelParams,
    free: tuple[bool, bool],
    jacobian: bool = True,
    sqrt_weights: np.ndarray | None = None,
    slow: np.ndarray | None = None,
):
    """Residual (3L,) of the best linear fit at (w_r, w_c) and Kaufman's Jacobian (3L, n_free).

    The linear coefficients C solve the normal equations (Cholesky of A^T A, A = eq. 2's design
    matrix); the Jacobian column of frequency k is -P_perp (dA/dw_k) C with P_perp = I - A A^+.
    dA/dw_k C is formed without dA: d sin(f t)/dw_k = mult_k t cos(f t), d cos(f t)/dw_k = -mult_k t sin(f t).
    Returns (None, None) if A^T A is not positive definite (coinciding harmonics). With
    ``sqrt_weights`` s (L,) every row of A (and so of dA/dw) is scaled by s: weighted least
    squares when Y's rows are scaled by s too (the caller's job). With ``slow`` Q (L, d), an
    orthonormal basis of extra frequency-free columns (``slow_basis``, scaled by s too), the fit
    holds them as well: A and dA/dw C are projected off Q (Y must already be: the caller's job),
    which gives the residual and Jacobian of the fit with [A, Q] (Frisch-Waugh-Lovell).
    """
    A = fast_design_matrix(t, w_r, w_c, model)
    if sqrt_weights is not None:
        A = A * sqrt_weights[:, None]
    Ap = A if slow is None else A - slow @ (slow.T @ A)
    gram = Ap.T @ Ap
    try:
        factor = cho_factor(gram, check_finite=False)
    except np.linalg.LinAlgError:
        return None, None
    C = cho_solve(factor, Ap.T @ Y, check_finite=False)
    res = Y - Ap @ C
    if not jacobian:
        return res.ravel(order='F'), None
    nf = model.n_frequencies
    S = A[:, 1 : 1 + nf]
    Co = A[:, 1 + nf :]
    Cs = C[1 : 1 + nf]
    Cc = C[1 + nf :]
    cols = []
    for is_free, mult in zip(free, model.multipliers(), strict=True):
        if is_free:
            G = t[:, None] * (Co @ (mult[:, None] * Cs) - S @ (mult[:, None] * Cc))
            if slow is not None:
                G -= slow @ (slow.T @ G)
            G -= Ap @ cho_solve(factor, Ap.T @ G, check_finite=False)
            cols.append(-G.ravel(order='F'))
    return res.ravel(order='F'), np.column_stack(cols)


def varpro_fit(
    t: np.ndarray,
    Y: np.ndarray,
    w0: tuple[float, float],
    model: HeartModelParams,
    free: tuple[bool, bool] = (True, True),
    max_iterations: int = 30,
    weights: np.ndarray | None = None,
    slow_degree: int = 0,
) -> FitResult:
    """LM on the free frequencies of eq. (2) with the linear coefficients projected out.

    Args:
        t: sample times [s] (L,), ideally centred on the window.
        Y: positions (L, 3) [m].
        w0: start (w_r, w_c) [rad/s]; a frequency with ``free`` False stays at its start value.
        weights: optional per-sample weights (L,) >= 0 (weighted least squares; the residual and
            standard errors are those of the weighted problem).
        slow_degree: d > 0 adds polynomials of degree 1..d over the window to the linear part
            (``slow_basis``): slow motion the model does not hold (breathing not yet found)
            is fitted instead of biasing the frequencies and inflating their standard errors.
    """
    start = np.array(w0, dtype=float)
    idx = [i for i in range(2) if free[i]]
    sw = None if weights is None else np.sqrt(weights)
    Yw = Y if sw is None else Y * sw[:, None]
    Q = slow_basis(t, slow_degree, sw) if slow_degree > 0 else None
    if Q is not None:
        Yw = Yw - Q @ (Q.T @ Yw)

    def evaluate(x):
        w = start.copy()
        w[idx] = x
        return _projected(t, Yw, w[0], w[1], model, free, sqrt_weights=sw, slow=Q)

    lm = levenberg_marquardt(
        evaluate,
        start[idx],
        max_iterations=max_iterations,
        damping='marquardt',
        initial_damping=1e-3,
        min_damping=1e-12,
        max_damping=1e12,
        step_tolerance=1e-9,
        relative_tolerance=1e-12,
    )
    if lm.status == FAILED:
        return _failed()
    w = start.copy()
    w[idx] = lm.x
    return _result(w, idx, lm, model, Y.shape[1], slow_degree)


def slow_basis(t: np.ndarray, degree: int, sqrt_weights: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis (L, degree) of the Legendre polynomials P_1 .. P_degree over the window
    (t mapped onto [-1, 1]; rows scaled by ``sqrt_weights``). The constant is left out: eq. (2)'s
    design matrix holds it. Over a window of W s, P_d oscillates at most about pi d / W rad/s:
    slow motion, well below the cardiac band for the degrees and windows used."""
    u = 2.0 * (t - t[0]) / max(float(t[-1] - t[0]), 1e-12) - 1.0
    P = np.polynomial.legendre.legvander(u, degree)[:, 1:]
    if sqrt_weights is not None:
        P = P * sqrt_weights[:, None]
    Q, _ = np.linalg.qr(P)
    return Q


def projected_cost(t: np.ndarray, Y: np.ndarray, w_r: float, w_c: float, model: HeartModelParams) -> float:
    """Sum of squared residuals [m^2] of the best linear fit of eq. (2) at (w_r, w_c)."""
    r, _ = _projected(t, Y, w_r, w_c, model, (True, True), jacobian=False)
    return math.inf if r is None else float(r @ r)


def linear_fit(
    t: np.ndarray, Y: np.ndarray, w_r: float, w_c: float, model: HeartModelParams
) -> tuple[np.ndarray, float]:
    """Best linear coefficients C (n_linear, axes) of eq. (2) at (w_r, w_c) and their cost (sum of
    squared residuals [m^2]); C of NaN and cost inf if the design is singular."""
    A = fast_design_matrix(t, w_r, w_c, model)
    try:
        factor = cho_factor(A.T @ A, check_finite=False)
    except np.linalg.LinAlgError:
        return np.full((model.n_linear, Y.shape[1]), math.nan), math.inf
    C = cho_solve(factor, A.T @ Y, check_finite=False)
    res = Y - A @ C
    return C, float(np.sum(res * res))


def harmonic_amplitudes(C: np.ndarray, model: HeartModelParams) -> np.ndarray:
    """3-D amplitude [m] of each sinusoid of eq. (2) (x's order: r, c, h1, h2) from ``linear_fit``'s C."""
    nf = model.n_frequencies
    return np.sqrt(np.sum(C[1 : 1 + nf] ** 2 + C[1 + nf :] ** 2, axis=1))


def block_average(t: np.ndarray, Y: np.ndarray, factor: int) -> tuple[np.ndarray, np.ndarray]:
    """Means of consecutive blocks of ``factor`` samples (times and positions; a trailing partial
    block is dropped from the start, so the newest sample is always in a full block).

    A block mean of a sinusoid of frequency w sampled at rate fs is the sinusoid at the block's
    mean time scaled by sin(w D / 2 fs) / (D sin(w / 2 fs)): frequencies are unchanged, amplitudes
    (absorbed by the linear coefficients) shrink slightly; white noise shrinks by sqrt(D).
    """
    if factor <= 1:
        return t, Y
    n = (t.shape[0] // factor) * factor
    start = t.shape[0] - n
    tb = t[start:].reshape(-1, factor).mean(axis=1)
    Yb = Y[start:].reshape(-1, factor, Y.shape[1]).mean(axis=1)
    return tb, Yb


# -- paper mode: eq. (5) over all parameters --------------------------------------------------
def paper_lm_fit(
    t: np.ndarray, Y: np.ndarray, w0: tuple[float, float], model: HeartModelParams, max_iterations: int = 200
) -> FitResult:
    """Eq. (5) with D the Jacobian of F over x = [w_r, w_c, coefficients of x, y, z], zero start."""
    L, n_axes = Y.shape
    p = model.n_linear
    x0 = np.zeros(2 + n_axes * p)
    x0[:2] = w0
    y = Y.ravel(order='F')

    def evaluate(x):
        """r = F(x) - Y and D = dF/dx (so the LM step is eq. 5's)."""
        A, dA_r, dA_c = design_matrix(t, x[0], x[1], model, with_derivatives=True)
        C = x[2:].reshape(n_axes, p).T  # (p, axes)
        F = (A @ C).ravel(order='F')
        D = np.zeros((L * n_axes, x.shape[0]))
        D[:, 0] = (dA_r @ C).ravel(order='F')
        D[:, 1] = (dA_c @ C).ravel(order='F')
        for axis in range(n_axes):
            D[axis * L : (axis + 1) * L, 2 + axis * p : 2 + (axis + 1) * p] = A
        return F - y, D

    lm = levenberg_marquardt(
        evaluate,
        x0,
        max_iterations=max_iterations,
        damping='levenberg',
        initial_damping=1e-3,
        max_damping=math.inf,
        max_tries=30,
        relative_tolerance=1e-12,
    )
    return _result(lm.x[:2], [0, 1], lm, model, n_axes)


def _result(
    w: np.ndarray, idx: list[int], lm, model: HeartModelParams, n_axes: int, extra_linear: int = 0
) -> FitResult:
    """FitResult of an LM fit over frequencies ``idx`` (plus the linear coefficients of every axis,
    projected out or fitted, and ``extra_linear`` more per axis): standard errors with
    n - ((n_linear + extra_linear) axes + free frequencies) dof."""
    n = lm.residual.shape[0]
    dof = max(n - ((model.n_linear + extra_linear) * n_axes + len(idx)), 1)
    std = np.zeros(2)
    std[idx] = standard_errors(lm.jacobian, lm.cost, dof)[: len(idx)]
    return FitResult(
        float(w[0]),
        float(w[1]),
        float(std[0]),
        float(std[1]),
        math.sqrt(lm.cost / n),
        lm.iterations,
        lm.status,
    )


__all__ = [
    'FitModel',
    'FitResult',
    'block_average',
    'harmonic_amplitudes',
    'linear_fit',
    'paper_lm_fit',
    'projected_cost',
    'slow_basis',
    'varpro_fit',
]
