"""What the controller node base and the lockstep loop need from a controller core.

A core is plain Python (numpy/scipy, no rclpy, no messages): it is built once from its frozen
parameter dataclass and the robot model, then called once per control step with the inputs the
``ControllerInputSync`` releases in canonical order (``StepInputs``, see docs/architecture.md,
"Time"). ``StepInputs`` and ``ControlOutput`` live in ``tracking_common_pkg.core.types`` because
the synchroniser produces them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

from tracking_common_pkg.core.types import ControlOutput, StepInputs


@runtime_checkable
class TrackingController(Protocol):
    """A controller core.

    ``step`` returns ``tau`` (3,) [N m], finite and within the robot's peak limits, and
    ``reference`` (3,) [m], the core's estimate of the POI at t_k (NaN where it has none; it
    drives ``/tracking/error``). ``counters`` names what the core rejected, clipped or fell back
    on (rejected inputs, saturations, ...).

    Optional: ``pop_messages() -> list[str]`` returns (and forgets) human-readable messages about
    rejected or adjusted inputs; the node base logs them (rate-limited) when the core has it.
    """

    counters: Mapping[str, int]

    def step(self, inputs: StepInputs) -> ControlOutput: ...


__all__ = ['ControlOutput', 'StepInputs', 'TrackingController']
