"""Node ``output_regulator``: the output regulator of section III on the PHANToM's ports.

All ROS plumbing (topics, lockstep synchronisation, /tracking/error, stats_file, the safe-command
fallback, the common and ``phantom.*`` parameters, the ``mode`` / ``<mode>.*`` parameter blocks
declared from ``RegulatorParams``' field metadata, the core's messages) is
``tracking_controller_pkg.tracking_controller_node.TrackingControllerNode``; this node names the
parameter set and builds ``regulator_pkg.core.output_regulator.OutputRegulator``.

Parameters (config/output_regulator.yaml; src/regulator_pkg/README.md): ``mode`` ('default' or
'paper') selects the block ``<mode>.*`` with the model orders, observer design and speed and the
engagement (default 4/6/3 = 16 harmonics, discrete Kalman observer at 5 1/s, engaged on
data-supported frequencies; paper 2/3/1 = 7 harmonics, modal 6 1/s, engaged on the initial
frequencies); shared: internal model, feedback gains, soft start, follower, Nyquist margin,
initial frequencies, plausibility ranges.
"""

from __future__ import annotations

from tracking_common_pkg.node_main import run_node
from tracking_controller_pkg.tracking_controller_node import ControllerSpec, TrackingControllerNode

from .core.output_regulator import OutputRegulator
from .core.regulator_modes import MODE_PRESETS, PRESET_FIELDS
from .core.regulator_params import RegulatorParams

NODE_NAME = 'output_regulator'


class OutputRegulatorNode(TrackingControllerNode):
    """``TrackingControllerNode`` with the output regulator core (module docstring)."""

    spec = ControllerSpec(NODE_NAME, RegulatorParams, presets=MODE_PRESETS, preset_fields=PRESET_FIELDS)

    def build_controller(self, params: RegulatorParams) -> OutputRegulator:
        return OutputRegulator(params, self.phantom)

    def describe_controller(self, params: RegulatorParams, mode: str | None) -> str:
        exo = params.exosystem
        without = (
            f'; {exo.n_cardiac_without_breathing} cardiac ones without breathing'
            if exo.n_without_breathing
            else ''
        )
        return (
            f'output regulator ({mode} mode, {params.internal_model} internal model): N_r, N_c, N_h = '
            f'{exo.n_respiratory}, {exo.n_cardiac}, {exo.n_coupled} ({exo.n_base_harmonics} harmonics'
            f'{without}), '
            f'{params.observer_design} observer at {params.observer_decay_rate:g} 1/s, engaged on '
            f'{"data-supported frequencies" if params.engagement == "data" else "the initial frequencies"}, '
            f'feedback omega_n {params.feedback_natural_frequency:g} '
            f'rad/s, zeta {params.feedback_damping_ratio:g}; initial w_r, w_c = {params.initial_w_r:g}, '
            f'{params.initial_w_c:g} rad/s'
        )


def main(args=None) -> int:
    return run_node(OutputRegulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

__all__ = ['NODE_NAME', 'OutputRegulatorNode', 'main']
