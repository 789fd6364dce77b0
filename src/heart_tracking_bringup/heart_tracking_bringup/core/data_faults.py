"""Heart-data faults as pure transformations of sample arrays (numpy only; used by ``fault_data``).

Every function takes the recording's stamps [ns] (strictly increasing, first at any value) and
returns new arrays or a mask; times are relative to the first stamp, in seconds. The noise-free
truth rows go through the same selection or warp as the measured rows, so the truth stays the
truth of what the sensor saw, except for ``add_outlier``, which corrupts the measurement only.
"""

from __future__ import annotations

import numpy as np

from tracking_common_pkg.core.timing import NS_PER_S


def relative_s(stamps_ns: np.ndarray) -> np.ndarray:
    """Seconds since the first stamp."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    return (stamps_ns - stamps_ns[0]) * 1e-9


def window_mask(stamps_ns: np.ndarray, start_s: float, length_s: float) -> np.ndarray:
    """True for the samples with start_s <= t < start_s + length_s (t from the first stamp)."""
    t = relative_s(stamps_ns)
    return (t >= start_s) & (t < start_s + length_s)


def dropout_keep(stamps_ns: np.ndarray, start_s: float, length_s: float) -> np.ndarray:
    """Rows to keep for a sensor dropout of ``length_s`` seconds from ``start_s``."""
    return ~window_mask(stamps_ns, start_s, length_s)


def truncate_keep(stamps_ns: np.ndarray, end_s: float) -> np.ndarray:
    """Rows to keep when the recording ends early, at ``end_s`` (t <= end_s)."""
    return relative_s(stamps_ns) <= end_s


def add_outlier(
    stamps_ns: np.ndarray, positions: np.ndarray, at_s: float, offset_m: np.ndarray
) -> tuple[np.ndarray, int]:
    """(positions with ``offset_m`` (3,) [m] added to the sample nearest ``at_s``, its index)."""
    index = int(np.argmin(np.abs(relative_s(stamps_ns) - at_s)))
    out = np.array(positions, dtype=float, copy=True)
    out[index] += np.asarray(offset_m, dtype=float).reshape(3)
    return out, index


def resample_stamps(stamps_ns: np.ndarray, rate_hz: float) -> np.ndarray:
    """Stamps of a sensor at ``rate_hz`` over the same span: first + round(k 1e9 / rate) ns."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    span = int(stamps_ns[-1] - stamps_ns[0])
    n = int(np.floor(span * rate_hz / NS_PER_S)) + 1
    k = np.arange(n, dtype=np.int64)
    return stamps_ns[0] + np.round(k * (NS_PER_S / rate_hz)).astype(np.int64)


def interpolate_rows(stamps_ns: np.ndarray, values: np.ndarray, at_ns: np.ndarray) -> np.ndarray:
    """Each column of ``values`` (n, m) linearly interpolated at ``at_ns`` (within the span)."""
    t = np.asarray(stamps_ns, dtype=np.int64) - stamps_ns[0]
    x = np.asarray(at_ns, dtype=np.int64) - stamps_ns[0]
    values = np.asarray(values, dtype=float)
    return np.column_stack([np.interp(x, t, values[:, j]) for j in range(values.shape[1])])


def rate_step_source_ns(stamps_ns: np.ndarray, at_s: float, factor: float) -> np.ndarray:
    """Source times for a rate step: the recording plays ``factor`` times faster after ``at_s``.

    Output sample j (at the input's own stamps) shows the input at t_j for t_j < at_s and at
    at_s + factor (t_j - at_s) after, so every rhythm's rate (heart and breathing) is multiplied
    by ``factor`` from ``at_s`` on and the position stays continuous. Only the output samples
    whose source time lies within the recording are kept (the caller truncates to
    ``len(result)``).
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    t_ns = stamps_ns - stamps_ns[0]
    at_ns = int(round(at_s * NS_PER_S))
    source = np.where(t_ns < at_ns, t_ns, at_ns + np.round(factor * (t_ns - at_ns)).astype(np.int64))
    return stamps_ns[0] + source[source <= t_ns[-1]]
