"""Finding the fundamentals in the data when no frequency is known (``start`` 'spectral_search'),
and again whenever a tracked frequency is lost.

w_c: ``fundamental`` -- the harmonic-sum maximum of the amplitude spectrum over the w_c band,
refined below the FFT bin, with a sub-harmonic test (the strongest spectral peak is often 2 w_c,
and a harmonic sum alone may prefer w_c / 2). w_r: ``respiratory_candidates`` -- the harmonic-sum
maxima of what the cardiac-only model leaves; the caller compares them (and their halves and
doubles) by the projected cost of eq. (2) and judges the winner by how much motion its terms
explain (``frequency_tracker``). Neither returns a band edge as an answer: no interior maximum
is "no fundamental" (None, or no candidate).
"""

from __future__ import annotations

import math

import numpy as np

#: Spectral peaks ``spectral_candidates`` returns.
W_C_CANDIDATES = 3
#: A fundamental whose odd harmonics hold less than this share of its even harmonics' amplitude
#: is a sub-harmonic (the motion repeats at twice it).
SUBHARMONIC_ODD_SHARE = 0.25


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


def harmonic_sum(
    w: np.ndarray, amplitude: np.ndarray, f0: np.ndarray, n_harmonics: int, w_max: float
) -> np.ndarray:
    """Harmonic-sum score of fundamentals ``f0`` [rad/s]: sum over h = 1..n_harmonics (h f0 <
    ``w_max``) of the amplitude spectrum at h f0 (linear interpolation)."""
    score = np.zeros(f0.shape[0])
    for h in range(1, n_harmonics + 1):
        inside = h * f0 < w_max
        score[inside] += np.interp(h * f0[inside], w, amplitude)
    return score


def fundamental(
    t: np.ndarray,
    Y: np.ndarray,
    band: tuple[float, float],
    n_harmonics: int,
    w_max: float,
    min_odd_share: float = SUBHARMONIC_ODD_SHARE,
) -> float | None:
    """The fundamental [rad/s] in ``band`` of the periodic motion in (t, Y), or None if the band
    holds no peak. The spectrum is that of the velocity (first differences): it weights harmonic
    h by h w and suppresses the slower breathing, whose leakage at the low edge of the band
    would otherwise pass for a fundamental at w_c / 2 or w_c / 3 (measured on the suite at 3-4 s
    of data). The maximum of the harmonic sum (so a strong 2nd harmonic adds to its
    fundamental's score instead of winning on its own), refined by a parabola through the score
    (below the FFT bin), then tested for being a sub-harmonic: if the odd harmonics h = 1, 3, ...
    of the winner hold less than ``min_odd_share`` of the amplitude of its even ones, the motion
    repeats at twice the winner, which is taken instead (repeatedly, while inside the band).
    """
    if t.shape[0] < 8:
        return None
    dt = np.diff(t)
    w, power = power_spectrum(0.5 * (t[1:] + t[:-1]), np.diff(Y, axis=0) / dt[:, None])
    amplitude = np.sqrt(power)
    dw = float(w[1] - w[0])
    grid = np.arange(band[0], band[1] + 0.5 * dw, dw)
    if grid.size < 3:
        return None
    score = harmonic_sum(w, amplitude, grid, n_harmonics, w_max)
    k = int(np.argmax(score))
    if not 0 < k < grid.size - 1:
        return None  # no interior maximum: the band holds no fundamental
    a, b, c = score[k - 1 : k + 2]
    denom = a - 2.0 * b + c
    f0 = float(grid[k] + (0.5 * (a - c) / denom if denom < 0 else 0.0) * dw)
    while 2.0 * f0 <= band[1]:
        hs = np.arange(1, n_harmonics + 1)
        hs = hs[hs * f0 < w_max]
        amp = np.interp(hs * f0, w, amplitude)
        odd, even = float(np.sum(amp[hs % 2 == 1])), float(np.sum(amp[hs % 2 == 0]))
        if even <= 0.0 or odd >= min_odd_share * even:
            break
        f0 = 2.0 * f0
    return f0


def respiratory_candidates(
    t: np.ndarray, R: np.ndarray, band: tuple[float, float], n_harmonics: int, w_max: float, count: int = 2
) -> list[float]:
    """Up to ``count`` fundamentals [rad/s] of the breathing in ``R`` (the motion the cardiac-only
    model leaves), best first: interior maxima of the harmonic sum of its amplitude spectrum over
    ``band`` (harmonics below ``w_max``, under the cardiac band), refined by a parabola."""
    if t.shape[0] < 8:
        return []
    w, power = power_spectrum(t, R)
    amplitude = np.sqrt(power)
    dw = float(w[1] - w[0])
    grid = np.arange(band[0], band[1] + 0.5 * dw, dw)
    if grid.size < 3:
        return []
    score = harmonic_sum(w, amplitude, grid, n_harmonics, w_max)
    peaks = [k for k in range(1, grid.size - 1) if score[k] > score[k - 1] and score[k] >= score[k + 1]]
    peaks.sort(key=lambda k: -score[k])
    out: list[float] = []
    for k in peaks[:count]:
        a, b, c = score[k - 1 : k + 2]
        denom = a - 2.0 * b + c
        out.append(float(grid[k] + (0.5 * (a - c) / denom if denom < 0 else 0.0) * dw))
    return out


__all__ = ['fundamental', 'harmonic_sum', 'power_spectrum', 'respiratory_candidates', 'spectral_candidates']
