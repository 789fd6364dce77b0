"""Scripted faults of the frequency estimates (numpy-free; used by ``estimate_fault_injector``).

``faulty_estimate(estimate, params)`` turns one real estimate of the estimator core into what a
faulty estimator would publish for the same boundary t_b, or None for "publish nothing". Every
faulty estimate claims status ``ok`` (a broken estimator that says it is fine is the hard case
for a controller); when the real estimate is not usable (before the first fit) its values are
the configured ``fallback_w_r`` / ``fallback_w_c``. Boundaries before ``start_s`` pass unchanged.

Kinds: ``none`` (relay), ``silent`` (no estimate at all), ``nan_values`` (NaN frequencies),
``negative`` (the frequencies negated), ``scale`` (both frequencies times ``scale``, e.g. 10x
off), ``late`` (the estimate itself, published ``delay_s`` wall seconds late: the node's job).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.core.types import FrequencyEstimate

ESTIMATE_FAULTS = ('none', 'silent', 'nan_values', 'negative', 'scale', 'late')


@dataclass(frozen=True)
class EstimateFaultParams:
    """Parameters ``fault.*`` of the ``estimate_fault_injector`` node (module docstring)."""

    kind: str = parameter(
        'none', 'Fault applied to the estimates (module docstring).', choices=ESTIMATE_FAULTS
    )
    start_s: float = parameter(
        0.0, 'Estimates of boundaries t_b >= this are faulty', units='s', low=0.0, high=1e6
    )
    scale: float = parameter(10.0, 'Kind scale: factor on both frequencies.', low=1e-6, high=1e6)
    delay_s: float = parameter(
        0.5, 'Kind late: wall-clock delay of each faulty estimate', units='s', low=0.0, high=600.0
    )
    fallback_w_r: float = parameter(
        2.146, 'w_r used when the real estimate is not usable', units='rad/s', low=0.0, high=100.0
    )
    fallback_w_c: float = parameter(
        12.591, 'w_c used when the real estimate is not usable', units='rad/s', low=0.0, high=200.0
    )

    def __post_init__(self) -> None:
        check_parameters(self)

    def applies(self, estimate: FrequencyEstimate) -> bool:
        return self.kind != 'none' and estimate.stamp_ns >= round(self.start_s * 1e9)


def faulty_estimate(estimate: FrequencyEstimate, params: EstimateFaultParams) -> FrequencyEstimate | None:
    """What the faulty estimator publishes for ``estimate``'s boundary (module docstring)."""
    if not params.applies(estimate):
        return estimate
    if params.kind == 'silent':
        return None
    if params.kind == 'late':
        return estimate
    w_r, w_c = (estimate.w_r, estimate.w_c) if estimate.usable else (params.fallback_w_r, params.fallback_w_c)
    if params.kind == 'nan_values':
        w_r, w_c = math.nan, math.nan
    elif params.kind == 'negative':
        w_r, w_c = -abs(w_r), -abs(w_c)
    else:  # scale
        w_r, w_c = w_r * params.scale, w_c * params.scale
    return replace(estimate, w_r=w_r, w_c=w_c, status='ok', w_r_status='fitted', w_c_status='fitted')
