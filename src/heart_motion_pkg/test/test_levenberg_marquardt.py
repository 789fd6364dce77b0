"""The one Levenberg-Marquardt routine: minimum, statuses and both damping forms (no rclpy)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heart_motion_pkg.core.levenberg_marquardt import levenberg_marquardt, standard_errors

T = np.linspace(0.0, 2.0, 41)
Y = 0.7 * np.exp(-1.3 * T)


def decay(x):
    """r = a exp(-b t) - y and dr/d(a, b)."""
    e = np.exp(-x[1] * T)
    return x[0] * e - Y, np.column_stack([e, -x[0] * T * e])


@pytest.mark.parametrize('damping', ['marquardt', 'levenberg'])
def test_converges_to_the_exact_minimum(damping):
    result = levenberg_marquardt(decay, np.array([1.0, 0.5]), max_iterations=100, damping=damping)
    assert result.status == 'converged' and result.converged
    np.testing.assert_allclose(result.x, [0.7, 1.3], rtol=0, atol=1e-9)
    assert result.cost < 1e-20 and 1 <= result.iterations < 100
    np.testing.assert_allclose(result.residual, decay(result.x)[0])


def test_iteration_limit_and_failure_are_reported():
    limited = levenberg_marquardt(decay, np.array([1.0, 0.5]), max_iterations=1)
    assert (limited.status, limited.iterations, limited.converged) == ('max_iterations', 1, False)
    assert limited.cost < float(decay(np.array([1.0, 0.5]))[0] @ decay(np.array([1.0, 0.5]))[0])
    failed = levenberg_marquardt(lambda x: (None, None), np.zeros(2), max_iterations=5)
    assert (failed.status, failed.iterations, failed.cost, failed.residual) == ('failed', 0, math.inf, None)
    with pytest.raises(ValueError, match='damping'):
        levenberg_marquardt(decay, np.zeros(2), max_iterations=5, damping='gauss')


def test_standard_errors_scale_with_the_residual_and_are_inf_when_singular():
    # A straight-line fit a + b x at x = 0..9: (J^T J)^-1 has the diagonal 1/n + mean(x)^2 / Sxx and
    # 1 / Sxx (Sxx = sum (x - mean x)^2 = 82.5), times the residual variance cost / dof.
    J = np.column_stack([np.ones(10), np.arange(10.0)])
    np.testing.assert_allclose(
        standard_errors(J, 4.0, 8), np.sqrt(4.0 / 8 * np.array([0.1 + 4.5**2 / 82.5, 1 / 82.5])), rtol=1e-12
    )
    np.testing.assert_allclose(standard_errors(J, 4.0, 4), 2.0 * standard_errors(J, 1.0, 4))
    assert np.all(np.isinf(standard_errors(np.zeros((10, 2)), 1.0, 8)))
