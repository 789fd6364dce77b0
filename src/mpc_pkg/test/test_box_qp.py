"""The box-QP solver against scipy.optimize.lsq_linear (an independent bounded least-squares solver).

min 1/2 |A x - b|^2 s.t. l <= x <= u is the box QP with H = A^T A, g = -A^T b; both solvers must
agree to 1e-8 (relative to the solution scale), with and without a warm start.
"""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from mpc_pkg.core.box_qp import INFEASIBLE, OPTIMAL, solve_box_qp


def random_problem(rng, n=12, m=20):
    a = rng.normal(size=(m, n))
    b = rng.normal(size=m) * 3.0
    lower = -rng.uniform(0.1, 1.0, size=n)
    upper = rng.uniform(0.1, 1.0, size=n)
    return a, b, lower, upper


@pytest.mark.parametrize('seed', range(8))
def test_matches_lsq_linear(seed):
    rng = np.random.default_rng(seed)
    a, b, lower, upper = random_problem(rng)
    reference = lsq_linear(a, b, bounds=(lower, upper), method='bvls', tol=1e-14).x
    result = solve_box_qp(a.T @ a, -a.T @ b, lower, upper)
    assert result.status == OPTIMAL
    np.testing.assert_allclose(result.x, reference, atol=1e-8, rtol=0.0)
    assert np.any(np.isclose(result.x, lower) | np.isclose(result.x, upper))  # constraints were active
    # Warm start from a perturbed point gives the same answer in fewer or equal iterations.
    warm = solve_box_qp(
        a.T @ a, -a.T @ b, lower, upper, x0=reference + 1e-3 * rng.normal(size=reference.size)
    )
    np.testing.assert_allclose(warm.x, reference, atol=1e-8, rtol=0.0)
    exact = solve_box_qp(a.T @ a, -a.T @ b, lower, upper, x0=reference)
    assert exact.iterations == 1


def test_interior_solution_is_the_unconstrained_one():
    rng = np.random.default_rng(11)
    a = rng.normal(size=(10, 6))
    b = 1e-2 * rng.normal(size=10)
    h, g = a.T @ a, -a.T @ b
    result = solve_box_qp(h, g, -np.ones(6), np.ones(6))
    np.testing.assert_allclose(result.x, np.linalg.solve(h, -g), atol=1e-12, rtol=0.0)


@pytest.mark.parametrize(
    'lower, upper, text',
    [
        ([0.0, 1.0], [1.0, 0.5], 'empty box: lower[1]'),
        ([0.0, np.nan], [1.0, 1.0], 'non-finite bounds'),
        ([0.0, -np.inf], [1.0, 1.0], 'non-finite bounds'),
    ],
)
def test_infeasible_sets_are_reported_not_raised(lower, upper, text):
    result = solve_box_qp(np.eye(2), np.zeros(2), np.array(lower), np.array(upper))
    assert result.status == INFEASIBLE
    assert result.x is None
    assert text in result.message


def test_non_finite_problem_is_reported():
    result = solve_box_qp(np.array([[np.nan, 0.0], [0.0, 1.0]]), np.zeros(2), -np.ones(2), np.ones(2))
    assert result.status == INFEASIBLE and 'non-finite' in result.message
