"""Fits of (w_r, w_c) to a window of three-axis POI samples (eq. 2), both by ``levenberg_marquardt``.

``varpro_fit``: variable projection -- LM on the free frequencies only, the linear coefficients
of all three axes solved inside by least squares (Kaufman's Jacobian of the projected residual),
Marquardt damping. ``paper_lm_fit``: section IV.A's eq. (5) over all parameters jointly (two
shared frequencies, every axis' linear coefficients), lambda I damping, zero-coefficient start.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from .heart_model import HeartModelParams, design_matrix, fast_design_matrix
from .levenberg_marquardt import CONVERGED, FAILED, levenberg_marquardt, standard_errors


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
):
    """Residual (3L,) of the best linear fit at (w_r, w_c) and Kaufman's Jacobian (3L, n_free).

    The linear coefficients C solve the normal equations (Cholesky of A^T A, A = eq. 2's design
    matrix); the Jacobian column of frequency k is -P_perp (dA/dw_k) C with P_perp = I - A A^+.
    dA/dw_k C is formed without dA: d sin(f t)/dw_k = mult_k t cos(f t), d cos(f t)/dw_k = -mult_k t sin(f t).
    Returns (None, None) if A^T A is not positive definite (coinciding harmonics).
    """
    A = fast_design_matrix(t, w_r, w_c, model)
    gram = A.T @ A
    try:
        factor = cho_factor(gram, check_finite=False)
    except np.linalg.LinAlgError:
        return None, None
    C = cho_solve(factor, A.T @ Y, check_finite=False)
    res = Y - A @ C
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
            G -= A @ cho_solve(factor, A.T @ G, check_finite=False)
            cols.append(-G.ravel(order='F'))
    return res.ravel(order='F'), np.column_stack(cols)


def varpro_fit(
    t: np.ndarray,
    Y: np.ndarray,
    w0: tuple[float, float],
    model: HeartModelParams,
    free: tuple[bool, bool] = (True, True),
    max_iterations: int = 30,
) -> FitResult:
    """LM on the free frequencies of eq. (2) with the linear coefficients projected out.

    Args:
        t: sample times [s] (L,), ideally centred on the window.
        Y: positions (L, 3) [m].
        w0: start (w_r, w_c) [rad/s]; a frequency with ``free`` False stays at its start value.
    """
    start = np.array(w0, dtype=float)
    idx = [i for i in range(2) if free[i]]

    def evaluate(x):
        w = start.copy()
        w[idx] = x
        return _projected(t, Y, w[0], w[1], model, free)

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
    return _result(w, idx, lm, model, Y.shape[1])


def projected_cost(t: np.ndarray, Y: np.ndarray, w_r: float, w_c: float, model: HeartModelParams) -> float:
    """Sum of squared residuals [m^2] of the best linear fit of eq. (2) at (w_r, w_c)."""
    r, _ = _projected(t, Y, w_r, w_c, model, (True, True), jacobian=False)
    return math.inf if r is None else float(r @ r)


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


def _result(w: np.ndarray, idx: list[int], lm, model: HeartModelParams, n_axes: int) -> FitResult:
    """FitResult of an LM fit over frequencies ``idx`` (plus the linear coefficients of every axis,
    projected out or fitted): standard errors with n - (n_linear axes + free frequencies) dof."""
    n = lm.residual.shape[0]
    dof = max(n - (model.n_linear * n_axes + len(idx)), 1)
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


__all__ = ['FitResult', 'paper_lm_fit', 'projected_cost', 'varpro_fit']
