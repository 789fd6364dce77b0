"""Node ``mpc_controller``: the receding-horizon MPC baseline on the ports of ``output_regulator``.

All ROS plumbing (topics, lockstep synchronisation, /tracking/error, stats_file, the safe-command
fallback, the common and ``phantom.*`` parameters, the ``mode`` / ``<mode>.*`` parameter blocks
declared from ``MpcParams``' field metadata, the core's messages) is
``tracking_controller_pkg.tracking_controller_node.TrackingControllerNode``; this node names the
parameter set and builds ``mpc_pkg.core.receding_horizon_mpc.RecedingHorizonMpc``.

Parameters (config/mpc_controller.yaml): ``mode`` selects the ``tuned`` or ``paper`` block; each
block holds the weights, horizon and predictor settings of that mode (src/mpc_pkg/README.md);
``torque_limits`` defaults to the robot model's peak limits.
"""

from __future__ import annotations

from tracking_common_pkg.node_main import run_node
from tracking_controller_pkg.tracking_controller_node import ControllerSpec, TrackingControllerNode

from .core.mpc_params import PRESET_FIELDS, PRESETS, MpcParams
from .core.receding_horizon_mpc import RecedingHorizonMpc

NODE_NAME = 'mpc_controller'


class MpcController(TrackingControllerNode):
    """``TrackingControllerNode`` with the MPC core (module docstring)."""

    spec = ControllerSpec(
        NODE_NAME,
        MpcParams,
        presets=PRESETS,
        preset_fields=PRESET_FIELDS,
        robot_defaults=lambda phantom: {'torque_limits': phantom.torque_peak},
    )

    def build_controller(self, params: MpcParams) -> RecedingHorizonMpc:
        return RecedingHorizonMpc(self.phantom, params)

    def describe_controller(self, params: MpcParams, mode: str | None) -> str:
        return (
            f'MPC mode {mode}: horizon {params.horizon_s:g} s ({params.horizon_steps} steps, {params.moves} '
            f'moves), q={params.tracking_weight:g} r={params.acceleration_weight:g} s={params.jerk_weight:g}, '
            f'offset correction {"on" if params.offset_correction else "off"}, '
            f'past-cycle smoothing over {params.history_smoothing_s * 1e3:g} ms; period from '
            '/heart/frequencies w_c (the heart data carry no ECG; w_r is not used)'
        )


def main(args=None) -> int:
    return run_node(MpcController, args)


if __name__ == '__main__':
    raise SystemExit(main())

__all__ = ['NODE_NAME', 'MpcController', 'main']
