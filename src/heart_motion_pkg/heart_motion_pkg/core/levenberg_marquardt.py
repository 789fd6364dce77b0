"""The one Levenberg-Marquardt routine of the estimator's fits (paper eq. 5).

    x(n+1) = x(n) - (J^T J + lambda M)^-1 J^T r(x(n))

with r the residual vector and J = dr/dx (for r = F(x) - Y this is eq. 5's
x(n) + (D^T D + lambda I)^-1 D^T (Y - F(x(n))) with D = J). M is the identity (``levenberg``, eq. 5
as written) or diag(J^T J) (``marquardt``, scale-invariant). A step is taken only if it lowers
r^T r; otherwise lambda grows x10 and the step is retried, and after a taken step it shrinks /10.

Why not ``scipy.optimize.least_squares``: on the benchmark bag its 'lm' (MINPACK) and 'trf'
give the variable projection the same figures at about the same fit time, but change the paper
fit (eq. 5 with lambda I from a zero start is what the paper mode reproduces): 'lm' reaches
w_r RMS 0.169 rad/s instead of 0.375 (outside the bound the paper-mode test guards) at 385 ms
instead of 152 ms per cycle, 'trf' 0.374 rad/s at 541 ms. One small routine keeps both fits and
their estimates bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

import numpy as np

#: ``LevenbergMarquardtResult.status`` values.
CONVERGED = 'converged'  # no descent left, step or relative decrease below tolerance
MAX_ITERATIONS = 'max_iterations'  # the iteration limit was reached first
FAILED = 'failed'  # the residual could not be evaluated at the start
DAMPINGS = ('levenberg', 'marquardt')

#: ``evaluate(x) -> (r, J)``: residual (m,) and Jacobian dr/dx (m, n), or (None, None) where the
#: model cannot be evaluated (treated as infinite cost).
Evaluate = Callable[[np.ndarray], tuple[np.ndarray | None, np.ndarray | None]]


@dataclass(frozen=True)
class LevenbergMarquardtResult:
    """Outcome of ``levenberg_marquardt``.

    Attributes:
        x: the last accepted parameters (the start if none was accepted).
        residual, jacobian: r and dr/dx at ``x`` (None if ``status`` is 'failed').
        cost: r^T r at ``x`` (inf if 'failed').
        iterations: iterations run (each forms one J^T J).
        status: 'converged', 'max_iterations' or 'failed'.
    """

    x: np.ndarray
    residual: np.ndarray | None
    jacobian: np.ndarray | None
    cost: float
    iterations: int
    status: str

    @property
    def converged(self) -> bool:
        return self.status == CONVERGED


def levenberg_marquardt(
    evaluate: Evaluate,
    x0: np.ndarray,
    *,
    max_iterations: int,
    damping: str = 'marquardt',
    initial_damping: float = 1e-3,
    min_damping: float = 0.0,
    max_damping: float = 1e12,
    max_tries: int | None = None,
    step_tolerance: float = 0.0,
    relative_tolerance: float = 1e-12,
) -> LevenbergMarquardtResult:
    """Minimise r(x)^T r(x) from ``x0`` (module docstring).

    Args:
        damping: 'marquardt' (lambda diag(J^T J), non-positive entries replaced by 1) or
            'levenberg' (lambda I).
        initial_damping: first lambda, relative to diag(J^T J) ('marquardt') or to its largest
            entry ('levenberg').
        min_damping: lambda never shrinks below this.
        max_damping, max_tries: per iteration, steps are retried while lambda < ``max_damping``
            and at most ``max_tries`` times (None: no limit); no lower cost found = converged.
        step_tolerance: converged when the largest |step| entry is below this.
        relative_tolerance: converged when a step lowers the cost by less than this fraction.
    """
    if damping not in DAMPINGS:
        raise ValueError(f'levenberg_marquardt: damping must be one of {DAMPINGS}, got {damping!r}')
    x = np.array(x0, dtype=float)
    r, J = evaluate(x)
    if r is None:
        return LevenbergMarquardtResult(x, None, None, math.inf, 0, FAILED)
    cost = float(r @ r)
    lam = None
    status = MAX_ITERATIONS
    iterations = 0
    for iterations in range(1, max_iterations + 1):  # noqa: B007 - reported
        assert J is not None  # ``evaluate`` returns J whenever it returns r (checked or accepted)
        JtJ = J.T @ J
        g = J.T @ r
        if damping == 'marquardt':
            scale = np.diag(JtJ).copy()
            scale[scale <= 0.0] = 1.0
            weights = np.diag(scale)
            if lam is None:
                lam = initial_damping
        else:
            weights = np.eye(x.shape[0])
            if lam is None:
                lam = initial_damping * float(np.max(np.diag(JtJ)))
        improved = False
        tries = 0
        while lam < max_damping and (max_tries is None or tries < max_tries):
            tries += 1
            step = -np.linalg.solve(JtJ + lam * weights, g)
            trial = x + step
            r_t, J_t = evaluate(trial)
            cost_t = math.inf if r_t is None else float(r_t @ r_t)
            if cost_t < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            status = CONVERGED  # no descent direction left: at a minimum to working precision
            break
        relative = (cost - cost_t) / max(cost, 1e-300)
        x, r, J, cost = trial, r_t, J_t, cost_t
        lam = max(lam / 10.0, min_damping)
        if np.max(np.abs(step)) < step_tolerance or relative < relative_tolerance:
            status = CONVERGED
            break
    return LevenbergMarquardtResult(x, r, J, cost, iterations, status)


def standard_errors(jacobian: np.ndarray, cost: float, dof: int) -> np.ndarray:
    """Standard errors of the parameters: sqrt(diag((J^T J)^-1) cost / dof); inf if singular."""
    try:
        cov = np.linalg.inv(jacobian.T @ jacobian) * (cost / dof)
    except np.linalg.LinAlgError:
        return np.full(jacobian.shape[1], math.inf)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))


__all__ = [
    'CONVERGED',
    'DAMPINGS',
    'FAILED',
    'MAX_ITERATIONS',
    'LevenbergMarquardtResult',
    'levenberg_marquardt',
    'standard_errors',
]
