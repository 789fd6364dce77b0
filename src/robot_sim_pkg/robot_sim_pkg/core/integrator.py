"""Fixed-step explicit integrators for models written as ``f(t, x, u, params) -> dx/dt``.

The classical fourth-order Runge-Kutta step holds the input ``u`` constant over the step (a
zero-order hold, which is what a digital controller's torque command is).  Its local error is
O(dt^5) and its global error O(dt^4) (checked in test_integrator.py).  Steps are explicit and of
fixed length: nothing here adapts dt, so a trajectory depends only on (x0, u sequence, dt).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

#: A model ``f(t, x, u, params) -> dx/dt`` (python-control argument order).
Model = Callable[[float, np.ndarray, np.ndarray, Any], np.ndarray]


def rk4_step(f: Model, t: float, x: np.ndarray, u: np.ndarray, dt: float, params: Any) -> np.ndarray:
    """One classical RK4 step of length ``dt`` [s] from (t, x) with ``u`` held constant.

    Returns the new state x(t + dt) as a new array (``x`` is not modified).
    """
    half = 0.5 * dt
    k1 = f(t, x, u, params)
    k2 = f(t + half, x + half * k1, u, params)
    k3 = f(t + half, x + half * k2, u, params)
    k4 = f(t + dt, x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_substeps(
    f: Model, t: float, x: np.ndarray, u: np.ndarray, dt: float, substeps: int, params: Any
) -> np.ndarray:
    """Integrate over [t, t + dt] with ``substeps`` equal RK4 steps of dt / substeps, ``u`` held.

    Substep i starts at t + i * (dt / substeps) (computed from the index, never accumulated).
    """
    if substeps < 1:
        raise ValueError(f'rk4_substeps: substeps must be >= 1, got {substeps!r}')
    h = dt / substeps
    for i in range(substeps):
        x = rk4_step(f, t + i * h, x, u, h, params)
    return x


def integrate_fixed_step(
    f: Model, t0: float, x0: np.ndarray, inputs: np.ndarray, dt: float, substeps: int, params: Any
) -> np.ndarray:
    """States at t0 + k dt for k = 0..n under a piecewise-constant input sequence ``inputs`` (n, m).

    Returns an array (n + 1, len(x0)); row 0 is x0.
    """
    inputs = np.asarray(inputs, dtype=float)
    out = np.empty((inputs.shape[0] + 1, np.size(x0)))
    x = np.asarray(x0, dtype=float)
    out[0] = x
    for k, u in enumerate(inputs):
        x = rk4_substeps(f, t0 + k * dt, x, u, dt, substeps, params)
        out[k + 1] = x
    return out


__all__ = ['Model', 'integrate_fixed_step', 'rk4_step', 'rk4_substeps']
