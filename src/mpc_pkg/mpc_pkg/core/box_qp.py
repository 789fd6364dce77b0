"""A small warm-startable primal active-set solver for box-constrained convex QPs.

    minimise 1/2 x^T H x + g^T x   subject to   lower <= x <= upper,   H symmetric positive definite.

Why not ``scipy.optimize.lsq_linear``: it solves the same problem (as bounded least squares) but
takes no starting point, so a receding-horizon controller cannot hand it the previous step's
active set.  This solver starts from a given point and working set (the previous solution shifted
by one move), which typically leaves zero or one active-set change per control step.  Its answers
are checked against ``lsq_linear`` in test_box_qp.py.

Method (Nocedal & Wright, Numerical Optimization, 2nd ed., Alg. 16.3 specialised to bounds): keep a
working set W of variables fixed at a bound; minimise over the free variables; if the free minimiser
leaves the box, step to the first bound it meets and fix that variable; otherwise release the fixed
variable whose multiplier has the wrong sign, or stop when none has.  Every iterate is feasible, so
an iteration cap still returns a feasible point (status ``max_iterations``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OPTIMAL = 'optimal'
MAX_ITERATIONS = 'max_iterations'
INFEASIBLE = 'infeasible'


@dataclass(frozen=True)
class BoxQpResult:
    """Solver answer.

    Attributes:
        x: solution (n,), or None when ``status == 'infeasible'``.
        status: 'optimal', 'max_iterations' (feasible, not proven optimal) or 'infeasible'
            (empty or non-finite box, non-finite H or g: nothing solved).
        iterations: active-set iterations used.
        message: human-readable reason for a status other than 'optimal'.
    """

    x: np.ndarray | None
    status: str
    iterations: int
    message: str = ''


def solve_box_qp(
    hessian: np.ndarray,
    gradient: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    x0: np.ndarray | None = None,
    max_iterations: int = 200,
    tolerance: float = 1e-12,
) -> BoxQpResult:
    """Solve the box QP of the module docstring; never raises for bad numbers (status says why).

    Args:
        hessian: H (n, n), symmetric positive definite.
        gradient: g (n,).
        lower, upper: bounds (n,); lower <= upper elementwise and finite.
        x0: warm start (n,); clipped into the box, and variables on a bound start in the working set.
        max_iterations: active-set iteration cap.
        tolerance: multiplier and step tolerance (relative to the scale of H and g).
    """
    h = np.asarray(hessian, dtype=float)
    g = np.asarray(gradient, dtype=float).reshape(-1)
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    n = g.size
    if h.shape != (n, n) or lo.size != n or hi.size != n:
        return BoxQpResult(
            None, INFEASIBLE, 0, f'shape mismatch: H {h.shape}, g {n}, bounds {lo.size}/{hi.size}'
        )
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(g))):
        return BoxQpResult(None, INFEASIBLE, 0, 'non-finite Hessian or gradient')
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        return BoxQpResult(None, INFEASIBLE, 0, 'non-finite bounds')
    empty = np.flatnonzero(lo > hi)
    if empty.size:
        i = int(empty[0])
        return BoxQpResult(
            None, INFEASIBLE, 0, f'empty box: lower[{i}] = {lo[i]:.6g} > upper[{i}] = {hi[i]:.6g}'
        )

    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(-1).copy()
    if x.size != n or not np.all(np.isfinite(x)):
        x = np.zeros(n)
    x = np.clip(x, lo, hi)
    at_lower = x <= lo
    at_upper = (x >= hi) & ~at_lower
    scale = max(1.0, float(np.max(np.abs(np.diag(h)))), float(np.max(np.abs(g)))) * tolerance
    for iteration in range(1, max_iterations + 1):
        fixed = at_lower | at_upper
        free = ~fixed
        if np.any(free):
            rhs = -(g[free] + h[np.ix_(free, fixed)] @ x[fixed])
            try:
                target = np.linalg.solve(h[np.ix_(free, free)], rhs)
            except np.linalg.LinAlgError:
                return BoxQpResult(None, INFEASIBLE, iteration, 'singular reduced Hessian')
            step = target - x[free]
            # Largest feasible fraction of the step, and which bound blocks it.
            x_free, lo_free, hi_free = x[free], lo[free], hi[free]
            with np.errstate(divide='ignore', invalid='ignore'):
                ratio = np.where(
                    step < 0.0,
                    (lo_free - x_free) / step,
                    np.where(step > 0.0, (hi_free - x_free) / step, np.inf),
                )
            blocking = int(np.argmin(ratio)) if ratio.size else -1
            alpha = float(ratio[blocking]) if blocking >= 0 else np.inf
            if alpha < 1.0:
                x_free = x_free + max(alpha, 0.0) * step
                index = np.flatnonzero(free)[blocking]
                if step[blocking] < 0.0:
                    x_free[blocking] = lo[index]
                    x[free] = x_free
                    at_lower[index] = True
                else:
                    x_free[blocking] = hi[index]
                    x[free] = x_free
                    at_upper[index] = True
                continue
            x[free] = target
        grad = h @ x + g
        # Multipliers: at a lower bound the cost must not decrease upward (grad >= 0), at an
        # upper bound not downward (grad <= 0).
        violation = np.where(at_lower, -grad, 0.0) + np.where(at_upper, grad, 0.0)
        worst = int(np.argmax(violation)) if n else 0
        if n == 0 or violation[worst] <= scale:
            return BoxQpResult(x, OPTIMAL, iteration)
        at_lower[worst] = False
        at_upper[worst] = False
    return BoxQpResult(
        x, MAX_ITERATIONS, max_iterations, f'no optimality proof after {max_iterations} iterations'
    )


__all__ = ['INFEASIBLE', 'MAX_ITERATIONS', 'OPTIMAL', 'BoxQpResult', 'solve_box_qp']
