"""Test-only controller node: the computed-torque PD core, broken on purpose for a window of steps.

``fault`` = 'raise' (the core raises) or 'non_finite' (it returns a non-finite torque) for steps
``first_fault_step`` .. ``first_fault_step + fault_steps - 1``; the base class
(``TrackingControllerNode``) must answer those steps with the safe command, count and log them.
Run as a script by test_controller_safety_net.py (not installed).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.core.types import ControlOutput, StepInputs
from tracking_common_pkg.node_main import run_node
from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams
from tracking_controller_pkg.tracking_controller_node import ControllerSpec, TrackingControllerNode

NODE_NAME = 'faulty_controller'


@dataclass(frozen=True)
class FaultyParams:
    fault: str = parameter('raise', 'What the core does in the window', choices=('raise', 'non_finite'))
    first_fault_step: int = parameter(50, 'First broken step k', low=0, high=1_000_000)
    fault_steps: int = parameter(20, 'Number of broken steps', low=0, high=1_000_000)
    control_rate: float = 1000.0

    def __post_init__(self) -> None:
        check_parameters(self)


class FaultyCore:
    def __init__(self, params: FaultyParams, inner: ComputedTorquePd) -> None:
        self.params, self.inner = params, inner

    @property
    def counters(self):
        return self.inner.counters

    def step(self, inputs: StepInputs) -> ControlOutput:
        out = self.inner.step(inputs)
        k = round(inputs.stamp_ns * self.params.control_rate / 1e9)
        p = self.params
        if p.first_fault_step <= k < p.first_fault_step + p.fault_steps:
            if p.fault == 'raise':
                raise RuntimeError(f'injected core failure at step {k}')
            return ControlOutput(tau=(math.nan, 0.0, math.inf), reference=out.reference)
        return out


class FaultyControllerNode(TrackingControllerNode):
    spec = ControllerSpec(NODE_NAME, FaultyParams)

    def build_controller(self, params: FaultyParams) -> FaultyCore:
        inner = ComputedTorquePd(ComputedTorquePdParams(control_rate=params.control_rate), self.phantom)
        return FaultyCore(params, inner)


if __name__ == '__main__':
    raise SystemExit(run_node(FaultyControllerNode))
