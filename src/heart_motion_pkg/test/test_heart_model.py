"""Eq. (2) model against hand-written analytic values and its Jacobian against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heart_motion_pkg.core.heart_model import (
    HeartModelParams,
    design_matrix,
    fast_design_matrix,
    fourier_series,
    fourier_series_jacobian,
    heart_position,
)

W_R, W_C = 2.146, 12.591  # section IV.A [rad/s]


def paper_layout(
    params: HeartModelParams,
    c=0.0,
    a_r=(),
    a_c=(),
    a_h1=(),
    a_h2=(),
    b_r=(),
    b_c=(),
    b_h1=(),
    b_h2=(),
    w_r=W_R,
    w_c=W_C,
) -> np.ndarray:
    """x in the paper's order, unspecified coefficients zero."""

    def pad(v, n):
        out = np.zeros(n)
        out[: len(v)] = v
        return out

    p = params
    return np.concatenate(
        [
            [w_r, w_c, c],
            pad(a_r, p.n_r),
            pad(a_c, p.n_c),
            pad(a_h1, p.n_h),
            pad(a_h2, p.n_h),
            pad(b_r, p.n_r),
            pad(b_c, p.n_c),
            pad(b_h1, p.n_h),
            pad(b_h2, p.n_h),
        ]
    )


def eq2_by_hand(t: float, x: np.ndarray, p: HeartModelParams) -> float:
    """Eq. (2) written out term by term (independent of the implementation's matrix layout)."""
    w_r, w_c, c = x[0], x[1], x[2]
    k = 3
    a_r = x[k : k + p.n_r]
    k += p.n_r
    a_c = x[k : k + p.n_c]
    k += p.n_c
    a_h1 = x[k : k + p.n_h]
    k += p.n_h
    a_h2 = x[k : k + p.n_h]
    k += p.n_h
    b_r = x[k : k + p.n_r]
    k += p.n_r
    b_c = x[k : k + p.n_c]
    k += p.n_c
    b_h1 = x[k : k + p.n_h]
    k += p.n_h
    b_h2 = x[k : k + p.n_h]
    f = c
    for i in range(1, p.n_r + 1):
        f += a_r[i - 1] * math.sin(i * w_r * t) + b_r[i - 1] * math.cos(i * w_r * t)
    for j in range(1, p.n_c + 1):
        f += a_c[j - 1] * math.sin(j * w_c * t) + b_c[j - 1] * math.cos(j * w_c * t)
    for m in range(1, p.n_h + 1):
        f += a_h1[m - 1] * math.sin((m * w_c - w_r) * t) + b_h1[m - 1] * math.cos((m * w_c - w_r) * t)
        f += a_h2[m - 1] * math.sin((m * w_c + w_r) * t) + b_h2[m - 1] * math.cos((m * w_c + w_r) * t)
    return f


def test_single_terms_have_their_closed_form():
    p = HeartModelParams(2, 3, 2)
    t = np.linspace(0.0, 3.0, 50)
    cases = [
        (dict(c=0.004), np.full_like(t, 0.004)),
        (dict(a_r=(0.0, 1.0)), np.sin(2 * W_R * t)),
        (dict(b_c=(0.0, 0.0, 2.0)), 2.0 * np.cos(3 * W_C * t)),
        (dict(a_h1=(0.0, 0.5)), 0.5 * np.sin((2 * W_C - W_R) * t)),
        (dict(b_h2=(1.5,)), 1.5 * np.cos((W_C + W_R) * t)),
    ]
    for kwargs, expected in cases:
        np.testing.assert_allclose(
            fourier_series(t, paper_layout(p, **kwargs), p), expected, rtol=0, atol=1e-15
        )


def test_random_coefficients_match_term_by_term_sum():
    rng = np.random.default_rng(1)
    for orders in ((1, 1, 0), (2, 3, 1), (4, 6, 2), (3, 5, 5)):
        p = HeartModelParams(*orders)
        x = np.concatenate([[W_R, W_C], rng.normal(0, 1e-3, p.n_linear)])
        t = rng.uniform(0.0, 30.0, 40)
        expected = np.array([eq2_by_hand(ti, x, p) for ti in t])
        np.testing.assert_allclose(fourier_series(t, x, p), expected, rtol=0, atol=1e-15)


def test_jacobian_matches_central_differences():
    """D = dF/dx of eq. (5); central differences, step 1e-6 relative: agreement to 1e-7 relative."""
    rng = np.random.default_rng(2)
    p = HeartModelParams(3, 4, 2)
    x = np.concatenate([[W_R, W_C], rng.normal(0, 1e-3, p.n_linear)])
    t = np.linspace(0.0, 4.0, 300)
    D = fourier_series_jacobian(t, x, p)
    assert D.shape == (300, p.n_parameters)
    for k in range(p.n_parameters):
        h = 1e-6 * max(abs(x[k]), 1e-3)
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        fd = (fourier_series(t, xp, p) - fourier_series(t, xm, p)) / (2 * h)
        scale = np.max(np.abs(fd)) + 1e-12
        np.testing.assert_allclose(D[:, k], fd, rtol=0, atol=1e-7 * scale, err_msg=f'column {k}')


def test_frequency_derivatives_have_their_closed_form():
    """d/dw_r of a_r2 sin(2 w_r t) = 2 a_r2 t cos(2 w_r t); d/dw_c of b_h1 cos((w_c - w_r) t) = -b t sin(.)."""
    p = HeartModelParams(2, 2, 1)
    t = np.linspace(0.0, 2.0, 30)
    x = paper_layout(p, a_r=(0.0, 0.3))
    np.testing.assert_allclose(
        fourier_series_jacobian(t, x, p)[:, 0], 0.6 * t * np.cos(2 * W_R * t), atol=1e-15
    )
    x = paper_layout(p, b_h1=(0.7,))
    D = fourier_series_jacobian(t, x, p)
    np.testing.assert_allclose(D[:, 1], -0.7 * t * np.sin((W_C - W_R) * t), atol=1e-15)
    np.testing.assert_allclose(D[:, 0], 0.7 * t * np.sin((W_C - W_R) * t), atol=1e-15)
    np.testing.assert_array_equal(D[:, 2:], design_matrix(t, W_R, W_C, p))


def test_three_axes_with_their_own_orders():
    rng = np.random.default_rng(3)
    orders = (HeartModelParams(1, 2, 0), HeartModelParams(3, 3, 1), HeartModelParams(2, 5, 2))
    coeffs = [rng.normal(0, 1e-3, o.n_linear) for o in orders]
    t = np.linspace(0.0, 5.0, 20)
    pos = heart_position(t, W_R, W_C, coeffs, orders)
    for axis, (o, c) in enumerate(zip(orders, coeffs, strict=True)):
        x = np.concatenate([[W_R, W_C], c])
        np.testing.assert_array_equal(pos[:, axis], fourier_series(t, x, o))


@pytest.mark.parametrize(
    ('kwargs', 'field'),
    [
        (dict(n_r=0), 'n_r'),
        (dict(n_c=0), 'n_c'),
        (dict(n_c=2, n_h=3), 'n_h'),
        (dict(n_h=-1), 'n_h'),
        (dict(n_r=1.5), 'n_r'),
    ],
)
def test_orders_are_validated(kwargs, field):
    with pytest.raises(ValueError, match=field):
        HeartModelParams(**kwargs)


def test_wrong_parameter_length_is_rejected():
    p = HeartModelParams(2, 3, 1)
    with pytest.raises(ValueError, match='x has 5 entries'):
        fourier_series(np.zeros(3), np.zeros(5), p)


def test_fast_design_matrix_equals_the_reference():
    t = np.linspace(-4.0, 4.0, 2001)
    for orders in ((4, 6, 2), (1, 1, 0), (5, 10, 10)):
        p = HeartModelParams(*orders)
        np.testing.assert_allclose(
            fast_design_matrix(t, 2.1, 12.6, p), design_matrix(t, 2.1, 12.6, p), rtol=0, atol=2e-13
        )
