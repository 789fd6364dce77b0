"""ROS-free core of the graph contract: data types, lockstep timing, input synchronisation."""

from .synchronizer import ControllerInputSync, SyncCounters
from .timing import NS_PER_S, EstimateSchedule, ns_to_seconds, seconds_to_ns, step_stamp_ns
from .types import (
    ControlOutput,
    FrequencyEstimate,
    HeartSamples,
    StepInputs,
)

__all__ = [
    'NS_PER_S',
    'ControlOutput',
    'ControllerInputSync',
    'EstimateSchedule',
    'FrequencyEstimate',
    'HeartSamples',
    'StepInputs',
    'SyncCounters',
    'ns_to_seconds',
    'seconds_to_ns',
    'step_stamp_ns',
]
