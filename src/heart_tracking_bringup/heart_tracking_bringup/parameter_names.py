"""The ROS parameters each node of the graph declares, without starting it; override checks.

Every node declares its parameters from frozen dataclasses (``tracking_common_pkg.parameters``):
``declare_dataclass`` gives ``<prefix><field>`` for every parameter field, and
``declare_with_presets`` gives the selector ``mode``, one block ``<mode>.<field>`` per mode for the
preset fields, and the other fields once. ``declared_parameters(node)`` rebuilds those names from
the same dataclasses (test/test_parameter_names.py checks them against the names real nodes
declare), so an override of a parameter no node declares -- which ROS ignores without a word --
is caught before the run starts: ``check_parameters`` raises ``ExperimentError`` (exit 2) naming
the parameter, where it came from and the closest declared names.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import difflib
from functools import cache

from tracking_common_pkg.core.parameter_fields import parameter_fields

from .experiment import CONTROLLERS, ExperimentError

#: Parameters every rclpy node declares itself.
ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})

_CONTROLLER_CLASSES = {
    'output_regulator': ('regulator_pkg.output_regulator', 'OutputRegulatorNode'),
    'mpc_controller': ('mpc_pkg.mpc_controller', 'MpcController'),
    'computed_torque_pd': ('tracking_controller_pkg.computed_torque_pd', 'ComputedTorquePdNode'),
}


def _fields(cls: type, prefix: str = '', skip: Iterable[str] = ()) -> set[str]:
    skipped = set(skip)
    return {prefix + f.name for f, _ in parameter_fields(cls) if f.name not in skipped}


def _with_presets(
    cls: type, presets: Mapping, preset_fields: Iterable[str], fixed: Iterable[str]
) -> set[str]:
    preset_fields = tuple(preset_fields)
    names = {'mode'} | {f'{mode}.{name}' for mode in presets for name in preset_fields}
    own = {f.name for f, _ in parameter_fields(cls)}
    skip = set(preset_fields) | set(fixed) | ({'mode'} & own)
    return names | _fields(cls, skip=skip)


def _controller(controller: str) -> set[str]:
    import importlib

    from robot_sim_pkg.core.phantom_model import PhantomParams
    from tracking_controller_pkg.controller_node_params import ControllerNodeParams

    module, name = _CONTROLLER_CLASSES[controller]
    spec = getattr(importlib.import_module(module), name).spec
    own = {f.name for f, _ in parameter_fields(spec.params)}
    fixed = [n for n in spec.node_fields if n in own]
    names = _fields(ControllerNodeParams) | _fields(PhantomParams, 'phantom.')
    if spec.presets:
        return names | _with_presets(spec.params, spec.presets, spec.preset_fields, fixed)
    return names | _fields(spec.params, skip=fixed)


@cache
def declared_parameters(node: str) -> frozenset[str]:
    """Every parameter ``node`` (a node of the graph) declares, dotted as in a params file."""
    if node in CONTROLLERS:
        names = _controller(node)
    elif node == 'heart_source':
        from heart_motion_pkg.heart_source import HeartSourceParams

        names = _fields(HeartSourceParams)
    elif node == 'frequency_estimator':
        from heart_motion_pkg.core.frequency_estimator_params import (
            MODE_PRESETS,
            PRESET_FIELDS,
            FrequencyEstimatorParams,
        )
        from heart_motion_pkg.frequency_estimator import FrequencyEstimatorNodeParams

        names = _fields(FrequencyEstimatorNodeParams) | _with_presets(
            FrequencyEstimatorParams, MODE_PRESETS, PRESET_FIELDS, fixed=('cycle_s',)
        )
    elif node == 'robot_sim':
        from robot_sim_pkg.core.phantom_model import PhantomParams
        from robot_sim_pkg.core.phantom_plant import PlantParams
        from robot_sim_pkg.core.safety_supervisor import SafetySupervisorParams
        from robot_sim_pkg.robot_sim import RobotSimParams

        names = (
            _fields(RobotSimParams)
            | _fields(PlantParams)
            | _fields(PhantomParams, 'phantom.')
            | _fields(SafetySupervisorParams, 'safety.')
        )
    elif node == 'bag_recorder':
        from .bag_recorder import BagRecorderParameters

        names = _fields(BagRecorderParameters)
    else:
        raise KeyError(f'{node!r} is not a node of the graph')
    return frozenset(names | ROS_PARAMETERS)


def check_parameters(node: str, names: Iterable[str], source: str) -> None:
    """Raise ``ExperimentError`` if a name in ``names`` is not a parameter ``node`` declares.

    The message names the node, the parameter, ``source`` (e.g. ``--set``, a preset or params
    file) and the closest declared names (``difflib.get_close_matches``).
    """
    declared = declared_parameters(node)
    for name in names:
        if name in declared:
            continue
        close = difflib.get_close_matches(name, sorted(declared), n=3, cutoff=0.5)
        if not close:  # a misplaced block: same last component under another prefix
            leaf = name.rsplit('.', 1)[-1]
            close = sorted(n for n in declared if n.rsplit('.', 1)[-1] == leaf)[:3]
        hint = f'; did you mean {", ".join(close)}?' if close else ''
        raise ExperimentError(
            f"{source}: node {node} declares no parameter '{name}'{hint} "
            f'(`cardiac params {node}` lists all {len(declared)})'
        )


__all__ = ['ROS_PARAMETERS', 'check_parameters', 'declared_parameters']
