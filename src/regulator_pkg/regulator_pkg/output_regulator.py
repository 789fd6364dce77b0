"""Node ``output_regulator``: the output regulator of section III on the PHANToM's ports.

All ROS plumbing (subscriptions to /heart/poi, /heart/end_of_data, /joint_states and
/heart/frequencies, lockstep synchronisation, the stamped command on /effort_controller/commands,
/tracking/error, stats_file, the safe-command fallback, the common and ``phantom.*`` parameters)
is ``robot_sim_pkg.tracking_controller_node.TrackingControllerNode``; this node declares the
regulator's parameters, builds ``regulator_pkg.core.output_regulator.OutputRegulator`` and logs
the core's messages about rejected or adjusted inputs.

Parameters (config/output_regulator.yaml; docs/regulator.md): ``mode`` ('default' or 'paper')
picks the model orders left at -1 (default 4/6/3 = 16 harmonics, paper 2/3/1 = 7); the observer
speed, feedback gains, soft start, initial frequencies and plausibility ranges.
"""

from __future__ import annotations

from robot_sim_pkg.tracking_controller_node import TrackingControllerNode
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare

from .core.exosystem import ExosystemParams
from .core.internal_model import INTERNAL_MODELS
from .core.output_regulator import PAPER_EXOSYSTEM, OutputRegulator, RegulatorParams

NODE_NAME = 'output_regulator'
MODES = ('default', 'paper')
_MODE_ORDERS = {'default': ExosystemParams(), 'paper': PAPER_EXOSYSTEM}
#: Core messages logged per housekeeping tick at most (the rest are counted only).
_MAX_MESSAGES_PER_TICK = 5


class OutputRegulatorNode(TrackingControllerNode):
    """``TrackingControllerNode`` with the output regulator core (module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.create_timer(0.05, self._log_core_messages)
        p = self.controller.params
        exo = p.exosystem
        self.get_logger().info(
            f'output regulator ({self._mode} mode, {p.internal_model} internal model): N_r, N_c, N_h = '
            f'{exo.n_respiratory}, {exo.n_cardiac}, {exo.n_coupled} ({exo.n_harmonics} harmonics), observer '
            f'decay {p.observer_decay_rate:g} 1/s, feedback omega_n {p.feedback_natural_frequency:g} rad/s, '
            f'zeta {p.feedback_damping_ratio:g}; initial w_r, w_c = {p.initial_w_r:g}, {p.initial_w_c:g} rad/s'
        )

    def make_controller(self) -> OutputRegulator:
        d = RegulatorParams()
        mode = declare(
            self,
            'mode',
            'default',
            f'Model preset, one of {MODES}: default 4/6/3 harmonics, '
            'paper 2/3/1 (section IV: seven harmonics); orders left at -1 follow it.',
        )
        if mode not in MODES:
            raise ValueError(f'{NODE_NAME}: parameter mode must be one of {MODES}, got {mode!r}')
        self._mode = mode
        preset = _MODE_ORDERS[mode]
        orders = {}
        for name, text in (
            ('n_respiratory', 'N_r: respiratory harmonics i w_r'),
            ('n_cardiac', 'N_c: cardiac harmonics j w_c'),
            ('n_coupled', 'N_h: coupled pairs m w_c -+ w_r'),
        ):
            value = declare(self, name, -1, f"{text} (eq. 2, 17); -1 = the mode's value.", low=-1, high=50)
            orders[name] = getattr(preset, name) if value < 0 else value
        internal_model = declare(
            self,
            'internal_model',
            d.internal_model,
            f'Joint-space internal model, one of {INTERNAL_MODELS} (eqs. 34-41 or linearised).',
        )
        if internal_model not in INTERNAL_MODELS:
            raise ValueError(
                f'{NODE_NAME}: parameter internal_model must be one of {INTERNAL_MODELS}, '
                f'got {internal_model!r}'
            )

        def real(name, text, low, high, default=None):
            value = getattr(d, name) if default is None else default
            return declare(self, name, float(value), text, low=low, high=high)

        try:
            exosystem = ExosystemParams(
                **orders,
                min_separation=real(
                    'min_separation',
                    'Oscillators closer than this are merged [rad/s].',
                    1e-6,
                    10.0,
                    preset.min_separation,
                ),
            )
            params = RegulatorParams(
                exosystem=exosystem,
                internal_model=internal_model,
                initial_w_r=real(
                    'initial_w_r', 'w_r used before the first usable estimate [rad/s].', 0.01, 100.0
                ),
                initial_w_c=real(
                    'initial_w_c', 'w_c used before the first usable estimate [rad/s].', 0.01, 200.0
                ),
                observer_decay_rate=real(
                    'observer_decay_rate',
                    'Observer poles = exosystem poles shifted left by this [1/s] (eq. 43).',
                    1e-3,
                    100.0,
                ),
                feedback_natural_frequency=real(
                    'feedback_natural_frequency',
                    'omega_n of K1 = -omega_n^2 M(0) [rad/s] (eq. 42).',
                    1e-3,
                    2000.0,
                ),
                feedback_damping_ratio=real(
                    'feedback_damping_ratio', 'zeta of K2 = -2 zeta omega_n M(0).', 1e-3, 10.0
                ),
                control_rate=self.control_rate,
                command_lead_periods=real(
                    'command_lead_periods',
                    'Feedforward evaluated this many control periods after t_k.',
                    0.0,
                    10.0,
                ),
                soft_start_duration=real(
                    'soft_start_duration', 'Reference blend after the first sample [s].', 0.0, 60.0
                ),
                max_correction_interval=real(
                    'max_correction_interval',
                    "Longest time a sample's observer error is held [s].",
                    1e-4,
                    10.0,
                ),
                w_r_range=tuple(
                    declare(
                        self,
                        'w_r_range',
                        list(d.w_r_range),
                        'Plausible w_r [rad/s] (low, high); estimates outside are rejected.',
                    )
                ),
                w_c_range=tuple(
                    declare(
                        self,
                        'w_c_range',
                        list(d.w_c_range),
                        'Plausible w_c [rad/s] (low, high); estimates outside are rejected.',
                    )
                ),
            )
        except ValueError as exc:
            raise ValueError(f'{NODE_NAME}: {exc}') from None
        return OutputRegulator(params, self.phantom)

    def _log_core_messages(self) -> None:
        messages = self.controller.pop_messages()
        for text in messages[:_MAX_MESSAGES_PER_TICK]:
            self.get_logger().warning(text)
        if len(messages) > _MAX_MESSAGES_PER_TICK:
            self.get_logger().warning(f'... and {len(messages) - _MAX_MESSAGES_PER_TICK} more (see counters)')


def main(args=None) -> int:
    return run_node(OutputRegulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())

__all__ = ['MODES', 'NODE_NAME', 'OutputRegulatorNode', 'main']
