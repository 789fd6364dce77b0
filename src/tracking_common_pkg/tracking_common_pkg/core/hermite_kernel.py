"""The heart predictor's cubic Hermite evaluation, compiled (numba, no fast-math).

``HermiteIntervals`` (heart_predictor) evaluates the interpolant of a window of samples at the
MPC's horizon queries at every control step; in numpy that was ~25 array operations on a few
dozen queries (~20 us, the largest single cost of the MPC's step, issue 13). Here it is one
loop doing per query and component the same IEEE operations in the same order as the numpy
expression (elementwise products and sums, no reassociation, no fused multiply-add), so the same
bits (test_heart_predictor.py checks ``HermiteIntervals`` against ``cubic_hermite``).

Self-contained (numba's on-disk cache follows this file's changes only).
"""

from __future__ import annotations

import functools

from numba import njit
import numpy as np


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def hermite_evaluate(t, starts, widths, ends, t_query):
    """Values (m, d) at ``t_query`` (m,) [s] of the cubic Hermite interpolant of samples at ``t``
    (n,) [s] (n >= 3), held constant outside [t_0, t_n-1]: ``starts``/``widths`` (n - 1,) are each
    interval's start and width [s], ``ends`` (n - 1, 4 d) its start values, start slopes, end values
    and end slopes side by side."""
    n = t.shape[0]
    d = ends.shape[1] // 4
    m = t_query.shape[0]
    out = np.empty((m, d))
    first, last = t[0], t[n - 1]
    for k in range(m):
        tq = min(max(t_query[k], first), last)
        i = min(max(np.searchsorted(t, tq, side='right') - 1, 0), n - 2)
        h = widths[i]
        s = (tq - starts[i]) / h
        s2 = s * s
        s3 = s2 * s
        three_s2 = 3.0 * s2
        h00 = 2.0 * s3 - three_s2 + 1.0
        h10 = (s3 - 2.0 * s2 + s) * h
        h01 = -2.0 * s3 + three_s2
        h11 = (s3 - s2) * h
        for j in range(d):
            out[k, j] = (
                h00 * ends[i, j] + h10 * ends[i, d + j] + h01 * ends[i, 2 * d + j] + h11 * ends[i, 3 * d + j]
            )
    return out


@functools.cache
def warm_up() -> None:
    """Compile ``hermite_evaluate`` (or load it from numba's cache) for the predictor's argument
    types, once per process (the predictor calls it when built: no control step pays for it)."""
    t = np.arange(3.0)
    hermite_evaluate(t, t[:-1], np.ones(2), np.zeros((2, 12)), t)


__all__ = ['hermite_evaluate', 'warm_up']
