"""Node ``computed_torque_pd``: the computed-torque PD baseline (``core.computed_torque_pd``).

The smallest complete controller node: the spec names the parameter set, one method builds the
core; everything else (topics, lockstep, parameters from ``ComputedTorquePdParams``' field
metadata, /tracking/error, the safe command, the core's messages) is ``TrackingControllerNode``.
Parameters: config/computed_torque_pd.yaml.
"""

from __future__ import annotations

from tracking_common_pkg.node_main import run_node

from .core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams
from .tracking_controller_node import ControllerSpec, TrackingControllerNode

NODE_NAME = 'computed_torque_pd'


class ComputedTorquePdNode(TrackingControllerNode):
    """``TrackingControllerNode`` with the computed-torque PD core."""

    spec = ControllerSpec(NODE_NAME, ComputedTorquePdParams)

    def build_controller(self, params: ComputedTorquePdParams) -> ComputedTorquePd:
        return ComputedTorquePd(params, self.phantom)


def main(args=None) -> int:
    return run_node(ComputedTorquePdNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

__all__ = ['NODE_NAME', 'ComputedTorquePdNode', 'main']
