"""Cardiac frequency tracked between the per-cycle estimates (issue 9, beat-to-beat variation): a
phase-locked loop on the observer's innovations (a mixin of ``HarmonicObserver``, exact internal
model, off unless ``frequency_tracking_bandwidth`` > 0).

A heart rate that differs from the estimate's w_c by dw makes every cardiac harmonic's phase slip
(m dw for the m-th, and for the coupled m w_c -+ w_r), which the observer corrects only after an
error has built up. The phase sensitivity of the POI estimate to the cardiac phase is
g = sum_i m_i / Omega_i v_i (v_i: the oscillator's Cartesian velocity), so the innovation e of
each sample measures the phase error as phi = g . e / E|g|^2 (|g|^2 averaged over
``TRACKING_AVERAGE_S``). The tracked heart rate w_t integrates it (a type-2 loop with the
observer's own phase correction as the proportional path): dw_t = beta^2 phi dt, beta =
``frequency_tracking_bandwidth`` [rad/s], w_t within ``frequency_tracking_range`` (relative) of the
estimate's w_c. The model's cardiac and coupled oscillators run at Omega_i + m_i (w_t - w_c)
between samples; the gains stay those designed for the estimate's frequencies.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tracking_common_pkg.core.timing import ns_to_seconds

from .regulator_params import RegulatorParams

#: E|g|^2 of the phase error's normalisation is averaged over this [s].
TRACKING_AVERAGE_S = 0.5


def cardiac_multiplicity(n_respiratory: int, n_cardiac: int, n_coupled: int, drift: bool) -> np.ndarray:
    """m_i of each oscillator in state order (``ExosystemParams.labels``): 0 respiratory, j for
    j w_c, m for m w_c -+ w_r, 0 for the drift."""
    out = [0.0] * n_respiratory + [float(j) for j in range(1, n_cardiac + 1)]
    for m in range(1, n_coupled + 1):
        out += [float(m), float(m)]
    if drift:
        out.append(0.0)
    return np.array(out)


class FrequencyTracking:
    """The cardiac frequency tracker of ``HarmonicObserver`` (module docstring)."""

    params: RegulatorParams
    _omegas: np.ndarray
    _omegas_raw: np.ndarray
    _active: np.ndarray
    _vel: np.ndarray
    _omega_powers: tuple[np.ndarray, np.ndarray, np.ndarray]
    _output_position: Callable[[], np.ndarray]
    _restack: Callable[[], None]

    def _init_tracking(self) -> None:
        p = self.params
        self._tracking = p.frequency_tracking_bandwidth > 0.0 and p.internal_model == 'exact'
        exo = p.exosystem
        self._multiplicity = cardiac_multiplicity(
            exo.n_respiratory, exo.n_cardiac, exo.n_coupled, p.has_drift
        )
        #: the tracked heart rate minus the estimate's w_c [rad/s]
        self.w_c_offset = 0.0
        self._tracked_w_c: float | None = None
        self._g_power = 0.0
        self._tracked_ns: int | None = None

    def _track_frequency(self, stamp_ns: int, y: np.ndarray, w_c: float, active_harmonics: bool) -> None:
        """After the correction of sample y: update the tracked heart rate and the frequencies."""
        if not active_harmonics:
            self._tracked_w_c, self.w_c_offset, self._tracked_ns = None, 0.0, None
            return
        last = self._tracked_ns
        self._tracked_ns = stamp_ns
        if self._tracked_w_c is None or last is None:
            self._tracked_w_c = w_c
            return
        dt = ns_to_seconds(stamp_ns - last)
        m = self._multiplicity * self._active
        g = (m / self._omegas) @ self._vel
        self._g_power += min(dt / TRACKING_AVERAGE_S, 1.0) * (float(g @ g) - self._g_power)
        if self._g_power > 0.0:
            phase = float(g @ (y - self._output_position())) / self._g_power
            beta = self.params.frequency_tracking_bandwidth
            self._tracked_w_c += beta * beta * phase * dt
        bound = self.params.frequency_tracking_range * w_c
        self._tracked_w_c = min(max(self._tracked_w_c, w_c - bound), w_c + bound)
        self.w_c_offset = self._tracked_w_c - w_c
        self._omegas = np.where(self._active, self._omegas_raw + m * self.w_c_offset, 1.0)
        om_sq = self._omegas * self._omegas
        self._omega_powers = (om_sq, -self._omegas, -om_sq)


__all__ = ['TRACKING_AVERAGE_S', 'FrequencyTracking', 'cardiac_multiplicity']
