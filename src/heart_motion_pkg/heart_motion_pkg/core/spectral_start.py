"""Start of the first variable-projection fit when no frequency is known (``start`` 'spectral_search').

The spectral resolution of a 3 s window, 2 pi / 3 s = 2.1 rad/s, is about w_r itself, so w_r is
searched on a grid over its band; w_c is among the strongest interior spectral peaks of its band. The pair with the lowest projected cost (the best
linear fit of eq. 2 at that pair) starts the fit.
"""

from __future__ import annotations

import math

import numpy as np

from .frequency_fits import projected_cost
from .heart_model import HeartModelParams

#: Grid points of the w_r search over its band; spectral peaks tried for w_c.
W_R_GRID_POINTS = 35
W_C_CANDIDATES = 3


def power_spectrum(t: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(w [rad/s], summed 3-axis power) of the detrended, Hann-windowed, 32x zero-padded data."""
    L = t.shape[0]
    dt = (t[-1] - t[0]) / (L - 1)
    tc = t - t.mean()
    coeffs = np.polyfit(tc, Y, 1)
    Z = (Y - np.outer(tc, coeffs[0]) - coeffs[1]) * np.hanning(L)[:, None]
    n_fft = 1 << int(math.ceil(math.log2(32 * L)))
    power = np.sum(np.abs(np.fft.rfft(Z, n=n_fft, axis=0)) ** 2, axis=1)
    return 2.0 * math.pi * np.fft.rfftfreq(n_fft, d=dt), power


def spectral_candidates(t: np.ndarray, Y: np.ndarray, band, count: int = W_C_CANDIDATES) -> list[float]:
    """Up to ``count`` local maxima [rad/s] of the power spectrum inside ``band``, strongest first.

    Only interior local maxima count, so leakage of a strong peak outside the band (whose
    slope reaches into it) is not mistaken for a peak. Parabolic interpolation on log power.
    """
    w, power = power_spectrum(t, Y)
    idx = np.flatnonzero((w >= band[0]) & (w <= band[1]))
    idx = idx[(idx > 0) & (idx < w.shape[0] - 1)]
    peaks = [k for k in idx if power[k] > power[k - 1] and power[k] >= power[k + 1]]
    peaks.sort(key=lambda k: -power[k])
    out = []
    for k in peaks[:count]:
        a, b, c = np.log(power[k - 1 : k + 2] + 1e-300)
        denom = a - 2.0 * b + c
        shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
        out.append(float(np.clip(w[k] + shift * (w[1] - w[0]), band[0], band[1])))
    return out or [0.5 * (band[0] + band[1])]


def search_start(
    t: np.ndarray,
    Y: np.ndarray,
    model: HeartModelParams,
    w_r_band: tuple[float, float],
    w_c_band: tuple[float, float],
    known: tuple[float | None, float | None],
) -> tuple[float, float]:
    """Start (w_r, w_c) [rad/s]: a ``known`` value is kept; an unknown w_r is searched on a grid
    over its band, an unknown w_c among its band's strongest spectral peaks; of all pairs the one
    with the lowest ``projected_cost`` wins (the first on a tie)."""
    if known[0] is not None and known[1] is not None:
        return known[0], known[1]
    w_r_candidates = [known[0]] if known[0] is not None else list(np.linspace(*w_r_band, W_R_GRID_POINTS))
    w_c_candidates = [known[1]] if known[1] is not None else spectral_candidates(t, Y, w_c_band)
    best = min(
        (
            (projected_cost(t, Y, w_r, w_c, model), w_r, w_c)
            for w_c in w_c_candidates
            for w_r in w_r_candidates
        ),
        key=lambda item: item[0],
    )
    return float(best[1]), float(best[2])


__all__ = ['power_spectrum', 'search_start', 'spectral_candidates']
