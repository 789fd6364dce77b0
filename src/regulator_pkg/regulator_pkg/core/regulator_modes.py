"""The regulator's mode presets (parameter ``mode``, the ``<mode>.*`` blocks of
config/output_regulator.yaml): ``default`` (issue 9) and ``paper`` (section IV), and
``preset_params`` to build the ``RegulatorParams`` of one."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .exosystem import ExosystemParams
from .regulator_params import DEFAULT_CARDIAC_WITHOUT_BREATHING, ORDER_FIELDS, PAPER_ORDERS, RegulatorParams

_EXOSYSTEM_DEFAULTS = ExosystemParams()

#: Mode presets: the model orders and observer speed of each mode (docs: src/regulator_pkg/README.md).
#: default -- the Kalman observer at 5 1/s, engaged on data (issue 9), chosen by
#: benchmarks/bench_output_regulator.py --ablation on the realistic suite (src/regulator_pkg/README.md);
#: paper -- the paper's seven harmonics; the paper gives no observer gain: 6 1/s is the fastest
#: constant rate whose torque stays within the continuous limits with the 1 s LM fit.
MODES = ('default', 'paper')
#: The fields each mode sets (the ``<mode>.*`` blocks of config/output_regulator.yaml).
PRESET_FIELDS = (
    *ORDER_FIELDS,
    'observer_design',
    'engagement',
    'max_noise_gain',
    'observer_decay_rate',
    'observer_initial_decay_rate',
    'observer_settling_time',
    'margin_selection_ratio',
    'previous_cycle_weight',
)
MODE_PRESETS: Mapping[str, Mapping[str, Any]] = {
    'default': {
        **{name: getattr(_EXOSYSTEM_DEFAULTS, name) for name in ORDER_FIELDS},
        'n_cardiac_without_breathing': DEFAULT_CARDIAC_WITHOUT_BREATHING,
        'observer_design': 'kalman',
        'engagement': 'data',
        'max_noise_gain': 10.0,
        'observer_decay_rate': 5.0,
        'observer_initial_decay_rate': 5.0,
        'observer_settling_time': 0.0,
        'margin_selection_ratio': 0.9,
        'previous_cycle_weight': 0.5,
    },
    'paper': {
        **PAPER_ORDERS,
        'observer_design': 'modal',
        'engagement': 'initial',
        'max_noise_gain': 1e4,  # its 7-harmonic modal gain at 6 1/s: 330 at 257 Hz (issue 9)
        'observer_decay_rate': 6.0,
        'observer_initial_decay_rate': 6.0,
        'observer_settling_time': 0.0,
        'margin_selection_ratio': 0.0,  # the margin stays nyquist_margin
        'previous_cycle_weight': 0.0,  # the internal model's reference alone
    },
}


def preset_params(mode: str = 'default', **overrides) -> RegulatorParams:
    """``RegulatorParams`` of a mode preset (``MODES``), with any field overridden."""
    if mode not in MODE_PRESETS:
        raise ValueError(f'regulator mode must be one of {MODES}, got {mode!r}')
    return RegulatorParams(**{**MODE_PRESETS[mode], **overrides})


__all__ = ['MODES', 'MODE_PRESETS', 'PRESET_FIELDS', 'preset_params']
