"""Fixed-step RK4: convergence order against an analytic and an external (scipy) reference.

* Harmonic oscillator x'' = -w^2 x with a constant input: exact solution in closed form; the
  global error at T = 2 s must fall by 2^p with p in [3.8, 4.2] when dt halves.
* PHANToM dynamics under a constant torque over 0.5 s: reference from scipy's DOP853 with
  rtol = atol = 1e-13; the same order bound, and the 1 kHz / 2-substep error below 1e-9 rad
  (measured 1.2e-10 rad on this fast test trajectory).
* Substeps: ``rk4_substeps(..., n)`` equals n explicit ``rk4_step`` calls bit for bit.
"""

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robot_sim_pkg.core.integrator import integrate_fixed_step, rk4_step, rk4_substeps
from robot_sim_pkg.core.phantom_model import PhantomParams, forward_dynamics_closed_form, gravity_vector

OMEGA = 3.0


def oscillator(t, x, u, params):
    return np.array([x[1], -params * params * x[0] + u[0]])


def oscillator_exact(t, x0, u, w):
    """x'' = -w^2 x + u (constant): x = u/w^2 + (x0 - u/w^2) cos wt + v0/w sin wt."""
    c = x0[0] - u / (w * w)
    return np.array(
        [
            u / (w * w) + c * math.cos(w * t) + x0[1] / w * math.sin(w * t),
            -c * w * math.sin(w * t) + x0[1] * math.cos(w * t),
        ]
    )


def _observed_orders(errors):
    return [math.log2(a / b) for a, b in itertools.pairwise(errors)]


def test_rk4_order_on_harmonic_oscillator():
    x0, u, horizon = np.array([1.0, -0.5]), 0.7, 2.0
    exact = oscillator_exact(horizon, x0, u, OMEGA)
    errors = []
    for n in (50, 100, 200, 400):
        x = x0
        dt = horizon / n
        for k in range(n):
            x = rk4_step(oscillator, k * dt, x, np.array([u]), dt, OMEGA)
        errors.append(float(np.max(np.abs(x - exact))))
    orders = _observed_orders(errors)
    assert all(3.8 <= p <= 4.2 for p in orders), orders


def _phantom_reference(x0, tau, horizon, params):
    sol = solve_ivp(
        lambda t, x: forward_dynamics_closed_form(t, x, tau, params),
        (0.0, horizon),
        x0,
        method='DOP853',
        rtol=1e-13,
        atol=1e-13,
    )
    assert sol.success
    return sol.y[:, -1]


def test_rk4_order_on_phantom_dynamics():
    params = PhantomParams()
    x0 = np.array([0.1, 0.2, -0.3, 1.0, -1.5, 2.0])
    tau = gravity_vector(x0[:3], params) + np.array([0.05, -0.1, 0.08])
    horizon = 0.5
    reference = _phantom_reference(x0, tau, horizon, params)
    errors = []
    for n in (200, 400, 800, 1600):  # asymptotic range (coarser steps show 4.3-4.6)
        out = integrate_fixed_step(
            forward_dynamics_closed_form, 0.0, x0, np.tile(tau, (n, 1)), horizon / n, 1, params
        )
        errors.append(float(np.max(np.abs(out[-1] - reference))))
    orders = _observed_orders(errors)
    assert all(3.8 <= p <= 4.2 for p in orders), (orders, errors)
    # At the simulator's default (1 kHz, 2 substeps) the step error is far below any tracking figure.
    out = integrate_fixed_step(forward_dynamics_closed_form, 0.0, x0, np.tile(tau, (500, 1)), 1e-3, 2, params)
    assert np.max(np.abs(out[-1][:3] - reference[:3])) <= 1e-9  # rad: < 0.4 nm at the tip


def test_substeps_equal_repeated_steps_exactly():
    params = PhantomParams()
    x = np.array([0.05, -0.1, 0.2, 0.3, 0.1, -0.2])
    tau = np.array([0.01, 0.02, -0.03])
    dt = 1.0 / 257.0
    manual = x
    for i in range(3):
        manual = rk4_step(forward_dynamics_closed_form, i * dt / 3, manual, tau, dt / 3, params)
    assert np.array_equal(rk4_substeps(forward_dynamics_closed_form, 0.0, x, tau, dt, 3, params), manual)


def test_rk4_substeps_rejects_zero_substeps():
    with pytest.raises(ValueError, match='substeps'):
        rk4_substeps(oscillator, 0.0, np.zeros(2), np.zeros(1), 0.1, 0, OMEGA)
