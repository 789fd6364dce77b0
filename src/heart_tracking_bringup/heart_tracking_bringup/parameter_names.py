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

#: The graph's nodes (``declared_parameters`` knows their parameters).
NODE_GRAPH = frozenset({*CONTROLLERS, 'heart_source', 'frequency_estimator', 'robot_sim', 'bag_recorder'})

#: Parameters every rclpy node declares itself.
ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})

_CONTROLLER_CLASSES = {
    'output_regulator': ('regulator_pkg.output_regulator', 'OutputRegulatorNode'),
    'mpc_controller': ('mpc_pkg.mpc_controller', 'MpcController'),
    'computed_torque_pd': ('tracking_controller_pkg.computed_torque_pd', 'ComputedTorquePdNode'),
}


def _annotation(f) -> str:
    """A field's type as written ('float', 'tuple[float, ...]'), also without postponed annotations."""
    return f.type if isinstance(f.type, str) else getattr(f.type, '__name__', str(f.type))


def _fields(cls: type, prefix: str = '', skip: Iterable[str] = ()) -> dict[str, str]:
    """{'<prefix><field>': its annotation} for ``cls``'s parameter fields not in ``skip``."""
    skipped = set(skip)
    return {prefix + f.name: _annotation(f) for f, _ in parameter_fields(cls) if f.name not in skipped}


def _with_presets(
    cls: type, presets: Mapping, preset_fields: Iterable[str], fixed: Iterable[str]
) -> dict[str, str]:
    preset_fields = tuple(preset_fields)
    types = {f.name: _annotation(f) for f, _ in parameter_fields(cls)}
    names = {'mode': 'str'} | {f'{mode}.{name}': types[name] for mode in presets for name in preset_fields}
    skip = set(preset_fields) | set(fixed) | ({'mode'} & set(types))
    return names | _fields(cls, skip=skip)


def _controller(controller: str) -> dict[str, str]:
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
    return frozenset(_declared(node)) | ROS_PARAMETERS


@cache
def double_parameters(node: str) -> frozenset[str]:
    """The parameters ``node`` declares as DOUBLE or DOUBLE_ARRAY (fields annotated ``float`` or
    ``tuple[float, ...]``; test_parameter_names.py checks them against the real nodes' types)."""
    return frozenset(
        name
        for name, annotation in _declared(node).items()
        if annotation == 'float' or annotation.startswith('tuple[float')
    )


def as_declared_numbers(node: str, values: Mapping[str, object]) -> dict[str, object]:
    """``values`` (dotted names) with whole numbers given to a DOUBLE (array) parameter as floats:
    ``--set output_regulator.default.observer_decay_rate=3`` (YAML reads an integer) or a grid
    ``=2,3,4``. ROS refuses an INTEGER for a DOUBLE parameter ('expecting type DOUBLE': the run
    stopped at start-up) while the offline loop took it, so a sweep's graph case failed where
    its offline twin ran. Other values are left as they are (a wrong type stays the node's error)."""
    if node not in NODE_GRAPH:
        return dict(values)
    doubles = double_parameters(node)

    def whole(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    out: dict[str, object] = {}
    for name, value in values.items():
        if name in doubles and whole(value):
            value = float(value)  # type: ignore[arg-type]
        elif (
            name in doubles
            and isinstance(value, (list, tuple))
            and value
            and all(whole(v) or isinstance(v, float) for v in value)
        ):
            value = [float(v) for v in value]  # type: ignore[arg-type]
        out[name] = value
    return out


def _declared(node: str) -> dict[str, str]:
    """{parameter: annotation} for ``node``, ROS's own parameters left out."""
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
    return names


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


__all__ = [
    'NODE_GRAPH',
    'ROS_PARAMETERS',
    'as_declared_numbers',
    'check_parameters',
    'declared_parameters',
    'double_parameters',
]
