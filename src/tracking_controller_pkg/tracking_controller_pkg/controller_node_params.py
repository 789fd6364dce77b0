"""The parameters every controller node has (``TrackingControllerNode``), beside its core's own.

One frozen dataclass with ``parameter()`` metadata, declared by the base with
``tracking_common_pkg.parameters.declare_dataclass``: the shared timing parameters
(docs/architecture.md, "Parameters shared across nodes"), the start-up gates, the stats file and
the report periods. Their defaults live here only.
"""

from __future__ import annotations

from dataclasses import dataclass

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.core.timing import EstimateSchedule


@dataclass(frozen=True)
class ControllerNodeParams:
    """Node-level settings of a controller node (see each field's description)."""

    lockstep: bool = parameter(True, 'Lockstep (deterministic) or wall-clock mode.')
    control_rate: float = parameter(1000.0, 'Control rate', units='Hz', low=1.0, high=20000.0)
    estimator_cycle: float = parameter(1.0, 'Frequency estimator cycle', units='s', low=0.05, high=60.0)
    estimate_latency: float = parameter(
        0.01,
        'Lockstep: an estimate for boundary t_b is applied from the first step >= t_b + this',
        units='s',
        low=0.0,
        high=60.0,
    )
    min_command_subscribers: int = parameter(
        1,
        'Wait for this many matched subscriptions on /effort_controller/commands before publishing.',
        low=0,
        high=64,
    )
    min_error_subscribers: int = parameter(
        0, 'Wait for this many matched subscriptions on /tracking/error before publishing.', low=0, high=64
    )
    stats_file: str = parameter('', 'Write JSON message counters here at shutdown.')
    stall_report_period: float = parameter(
        5.0,
        'Lockstep: report what a waiting step needs after this many wall seconds',
        units='s',
        low=0.1,
        high=3600.0,
    )
    counter_report_period: float = parameter(
        5.0, 'Log the controller counters that changed at most this often', units='s', low=0.01, high=3600.0
    )

    def __post_init__(self) -> None:
        check_parameters(self)

    @property
    def schedule(self) -> EstimateSchedule:
        """When estimates exist and when the controller applies them."""
        return EstimateSchedule(cycle_s=self.estimator_cycle, latency_s=self.estimate_latency)


__all__ = ['ControllerNodeParams']
