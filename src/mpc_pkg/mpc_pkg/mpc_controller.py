"""Node ``mpc_controller``: the receding-horizon MPC baseline on the ports of ``output_regulator``.

All ROS plumbing (subscriptions to /heart/poi, /heart/end_of_data, /joint_states and
/heart/frequencies, lockstep synchronisation, the stamped command on /effort_controller/commands,
/tracking/error, stats_file, the safe-command fallback, the common and ``phantom.*`` parameters)
is ``robot_sim_pkg.tracking_controller_node.TrackingControllerNode``; this node only declares the
MPC's parameters and builds ``mpc_pkg.core.receding_horizon_mpc.RecedingHorizonMpc``.

Parameters (config/mpc_controller.yaml): ``mode`` selects the ``paper`` or ``tuned`` block; each
block holds the weights, horizon and predictor settings of that mode (src/mpc_pkg/README.md).
"""

from __future__ import annotations

from robot_sim_pkg.tracking_controller_node import TrackingControllerNode
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare

from .core.heart_predictor import PredictorParams
from .core.mpc_params import MODES, PRESETS, MpcParams
from .core.receding_horizon_mpc import RecedingHorizonMpc

NODE_NAME = 'mpc_controller'


class MpcController(TrackingControllerNode):
    """``TrackingControllerNode`` with the MPC core (module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.create_timer(0.05, self._log_core_messages)

    def make_controller(self) -> RecedingHorizonMpc:
        mode = declare(self, 'mode', 'tuned', f'MPC preset: one of {MODES} (src/mpc_pkg/README.md).')
        if mode not in MODES:
            raise ValueError(f'{NODE_NAME}: parameter mode must be one of {MODES}, got {mode!r}')
        blocks = {name: self._declare_block(name) for name in MODES}
        predictor_common = dict(
            buffer_s=declare(
                self, 'buffer_s', 4.0, 'Heart history kept by the predictor [s].', low=0.5, high=60.0
            ),
            min_period_s=declare(
                self, 'min_period_s', 0.25, 'Shortest heart period accepted [s].', low=0.05, high=10.0
            ),
            max_period_s=declare(
                self, 'max_period_s', 2.0, 'Longest heart period accepted [s].', low=0.05, high=10.0
            ),
        )
        limits = declare(
            self,
            'torque_limits',
            list(self.phantom.torque_peak),
            'Torque constraints |tau_i| <= limit_i [N m], at most the robot peak limits.',
        )
        max_iterations = declare(
            self,
            'solver_max_iterations',
            100,
            'Active-set iteration cap of the constrained solve.',
            low=1,
            high=10000,
        )
        block = blocks[mode]
        try:
            predictor = PredictorParams(
                offset_correction=block.pop('offset_correction'),
                offset_samples=block.pop('offset_samples'),
                history_smoothing_samples=block.pop('history_smoothing_samples'),
                **predictor_common,
            )
            params = MpcParams(
                control_rate=self.control_rate,
                torque_limits=tuple(limits),
                solver_max_iterations=max_iterations,
                predictor=predictor,
                **block,
            )
            controller = RecedingHorizonMpc(self.phantom, params)
        except ValueError as exc:
            raise ValueError(f'{NODE_NAME}: {exc}') from None
        self.get_logger().info(
            f'MPC mode {mode}: horizon {params.horizon_s:g} s ({params.horizon_steps} steps, {params.moves} moves), '
            f'q={params.tracking_weight:g} r={params.acceleration_weight:g} s={params.jerk_weight:g}, '
            f'offset correction {"on" if predictor.offset_correction else "off"}, '
            f'smoothing {predictor.history_smoothing_samples} samples; period from /heart/frequencies w_c '
            '(the heart data carry no ECG)'
        )
        return controller

    def _declare_block(self, mode: str) -> dict:
        """Declare ``<mode>.*`` with the preset's values as defaults; return them as MpcParams fields."""
        preset = PRESETS[mode]
        p = preset['predictor']
        return {
            'horizon_s': declare(
                self,
                f'{mode}.horizon_s',
                preset['horizon_s'],
                'Prediction horizon [s] (N = round(horizon_s * control_rate) >= 2).',
                low=0.0,
                high=10.0,
            ),
            'control_horizon_steps': declare(
                self,
                f'{mode}.control_horizon_steps',
                preset['control_horizon_steps'],
                'Free moves N_u (0 = whole horizon).',
                low=0,
                high=100000,
            ),
            'tracking_weight': declare(
                self,
                f'{mode}.tracking_weight',
                preset['tracking_weight'],
                'q: weight of the predicted tracking error [1/m^2].',
                low=0.0,
                high=1e12,
            ),
            'acceleration_weight': declare(
                self,
                f'{mode}.acceleration_weight',
                preset['acceleration_weight'],
                'r: weight of the tip acceleration [s^4/m^2].',
                low=0.0,
                high=1e12,
            ),
            'jerk_weight': declare(
                self,
                f'{mode}.jerk_weight',
                preset['jerk_weight'],
                's: weight of the jerk (a_i - a_i-1) / dt, the GPC Delta-u penalty [s^6/m^2].',
                low=0.0,
                high=1e12,
            ),
            'offset_correction': declare(
                self,
                f'{mode}.offset_correction',
                p.offset_correction,
                'Anchor the previous-cycle prediction at the latest measurement.',
            ),
            'offset_samples': declare(
                self,
                f'{mode}.offset_samples',
                p.offset_samples,
                'Latest samples averaged into the respiratory offset.',
                low=1,
                high=1000,
            ),
            'history_smoothing_samples': declare(
                self,
                f'{mode}.history_smoothing_samples',
                p.history_smoothing_samples,
                'Odd width of the centred moving average of the past cycle.',
                low=1,
                high=101,
            ),
        }

    def _log_core_messages(self) -> None:
        for text in self.controller.pop_messages():
            self.get_logger().warning(text)


def main(args=None) -> int:
    return run_node(MpcController, args)


if __name__ == '__main__':
    raise SystemExit(main())

__all__ = ['NODE_NAME', 'MpcController', 'main']
