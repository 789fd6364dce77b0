"""Which frequencies an estimate lets the regulator use (engagement, issue 9).

Two policies (``RegulatorParams.engagement``):

``data``, ``observer``, ``auto`` (default mode)
    Only frequencies the data supports are used: w_c must be finite and ``fitted`` or ``held`` (a
    value the estimator fitted, now or earlier), never ``initial`` (its configured guess) or
    ``unavailable``. w_r likewise; when it is not (yet) supported the respiratory and coupled
    oscillators stay out (cardiac only) and the previous w_r is kept if there was one. Until the
    first supported w_c the regulator is not engaged (``HarmonicObserver``: the constant alone
    follows the measured POI).
``initial`` (paper mode, as before issue 9)
    Engaged from the first sample on the configured initial frequencies; any estimate with both
    frequencies finite and positive (``FrequencyEstimate.usable``) and plausible replaces them.

Both: ``w_r_status == 'absent'`` (no breathing, w_r = 0) drops the respiratory and coupled
oscillators; this is checked here, not through ``usable`` (whose acceptance of w_r = 0 depends on
the estimator's version). Plausibility: w_c within ``w_c_range``; a used w_r within ``w_r_range``
and below w_c.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from tracking_common_pkg.core.types import FrequencyEstimate

from .regulator_params import RegulatorParams

#: Per-frequency statuses that mean "fitted from the data" (now or at an earlier boundary).
SUPPORTED_STATUSES = ('fitted', 'held')
#: The estimator's per-frequency status for "no breathing" (w_r = 0).
ABSENT = 'absent'


@dataclass(frozen=True)
class FrequencyChoice:
    """The fundamentals the observer runs on: ``respiratory`` False = no respiratory or coupled
    oscillators (then ``w_r`` is 0.0); ``absent`` = because the estimator reported no breathing."""

    w_r: float
    w_c: float
    respiratory: bool = True
    absent: bool = False


@dataclass(frozen=True)
class Rejection:
    """An estimate that changes nothing: ``counter`` names why, ``message`` says it."""

    counter: str
    message: str


def _finite_positive(w: float) -> bool:
    return math.isfinite(w) and w > 0.0


def select_frequencies(
    estimate: FrequencyEstimate, params: RegulatorParams, current: FrequencyChoice
) -> FrequencyChoice | Rejection:
    """The frequencies to use after ``estimate`` (module docstring), or why it is ignored."""
    keep = f'keeping w_r={current.w_r:.4f}, w_c={current.w_c:.4f} rad/s'
    head = f'estimate t_b={estimate.stamp_ns} ns'
    absent = estimate.w_r_status == ABSENT
    w_r, w_c = float(estimate.w_r), float(estimate.w_c)
    if params.engagement in ('data', 'observer', 'auto'):
        w_c_ok = _finite_positive(w_c) and estimate.w_c_status in SUPPORTED_STATUSES
        w_r_ok = not absent and _finite_positive(w_r) and estimate.w_r_status in SUPPORTED_STATUSES
    else:
        w_c_ok = _finite_positive(w_c) and (absent or estimate.usable)
        w_r_ok = not absent and w_c_ok
    if not w_c_ok:
        return Rejection(
            'unusable_estimates',
            f'{head} unusable (status {estimate.status!r}, w_r={estimate.w_r!r} ({estimate.w_r_status}), '
            f'w_c={estimate.w_c!r} ({estimate.w_c_status})); {keep}',
        )
    lo, hi = params.w_c_range
    w_r_bad = w_r_ok and not (params.w_r_range[0] <= w_r <= params.w_r_range[1] and w_c > w_r)
    if not lo <= w_c <= hi or w_r_bad:
        return Rejection(
            'implausible_estimates',
            f'{head} implausible (w_r={estimate.w_r!r}, w_c={estimate.w_c!r} outside {params.w_r_range} / '
            f'{params.w_c_range} or w_c <= w_r); {keep}',
        )
    if absent:
        return FrequencyChoice(0.0, w_c, respiratory=False, absent=True)
    if w_r_ok:
        return FrequencyChoice(w_r, w_c)
    if current.respiratory and current.w_r < w_c:  # w_r not supported now: keep the last one
        return FrequencyChoice(current.w_r, w_c)
    return FrequencyChoice(0.0, w_c, respiratory=False)


__all__ = ['ABSENT', 'SUPPORTED_STATUSES', 'FrequencyChoice', 'Rejection', 'select_frequencies']
