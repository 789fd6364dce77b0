"""Node ``output_regulator``: the output regulator of section III on the PHANToM's ports.

All ROS plumbing (subscriptions to /heart/poi, /heart/end_of_data, /joint_states and
/heart/frequencies, lockstep synchronisation, the stamped command on /effort_controller/commands,
/tracking/error, stats_file, the safe-command fallback, the common and ``phantom.*`` parameters)
is ``robot_sim_pkg.tracking_controller_node.TrackingControllerNode``; this node declares the
regulator's parameters, builds ``regulator_pkg.core.output_regulator.OutputRegulator`` and logs
the core's messages about rejected or adjusted inputs.

Parameters (config/output_regulator.yaml; src/regulator_pkg/README.md): ``mode`` ('default' or
'paper') selects the block ``<mode>.*`` with the model orders and observer speed (default 4/6/3 =
16 harmonics, observer decay ramping 2.5 -> 1 1/s over 6 s; paper 2/3/1 = 7 harmonics, 6 1/s);
shared: internal model, feedback gains, soft start, initial frequencies, plausibility ranges.
"""

from __future__ import annotations

from robot_sim_pkg.tracking_controller_node import TrackingControllerNode
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare

from .core.exosystem import ExosystemParams
from .core.internal_model import INTERNAL_MODELS
from .core.output_regulator import OutputRegulator
from .core.regulator_params import MODE_PRESETS, MODES, RegulatorParams

NODE_NAME = 'output_regulator'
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
            f'Preset, one of {MODES}: selects the block <mode>.* (model orders and observer speed).',
        )
        if mode not in MODES:
            raise ValueError(f'{NODE_NAME}: parameter mode must be one of {MODES}, got {mode!r}')
        self._mode = mode
        blocks = {name: self._declare_block(name) for name in MODES}
        internal_model = declare(
            self,
            'internal_model',
            d.internal_model,
            f'Joint-space internal model, one of {INTERNAL_MODELS} (eqs. 34-41 or linearised).',
        )
        if internal_model not in INTERNAL_MODELS:
            raise ValueError(
                f'{NODE_NAME}: parameter internal_model must be one of {INTERNAL_MODELS}, got {internal_model!r}'
            )

        def real(name, text, low, high):
            return declare(self, name, float(getattr(d, name)), text, low=low, high=high)

        block = blocks[mode]
        try:
            exosystem = ExosystemParams(
                n_respiratory=block['n_respiratory'],
                n_cardiac=block['n_cardiac'],
                n_coupled=block['n_coupled'],
                min_separation=declare(
                    self,
                    'min_separation',
                    float(ExosystemParams().min_separation),
                    'Oscillators closer than this are merged [rad/s].',
                    low=1e-6,
                    high=10.0,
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
                observer_decay_rate=block['observer_decay_rate'],
                observer_initial_decay_rate=block['observer_initial_decay_rate'],
                observer_settling_time=block['observer_settling_time'],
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

    def _declare_block(self, mode: str) -> dict:
        """The parameters ``<mode>.*`` of one preset, defaulting to ``MODE_PRESETS[mode]``."""
        preset = MODE_PRESETS[mode]
        exo = preset['exosystem']
        out = {}
        for name, text in (
            ('n_respiratory', 'N_r: respiratory harmonics i w_r (eqs. 2, 17).'),
            ('n_cardiac', 'N_c: cardiac harmonics j w_c.'),
            ('n_coupled', 'N_h: coupled pairs m w_c -+ w_r.'),
        ):
            out[name] = declare(self, f'{mode}.{name}', getattr(exo, name), text, low=0, high=50)
        for name, text in (
            ('observer_decay_rate', 'Observer poles = exosystem poles shifted left by this [1/s] (eq. 43).'),
            (
                'observer_initial_decay_rate',
                'Decay rate at the first sample, ramping to observer_decay_rate [1/s].',
            ),
            ('observer_settling_time', 'Length of that ramp [s] (0 = constant observer_decay_rate).'),
        ):
            low = 0.0 if name == 'observer_settling_time' else 1e-3
            out[name] = declare(self, f'{mode}.{name}', float(preset[name]), text, low=low, high=600.0)
        return out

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
