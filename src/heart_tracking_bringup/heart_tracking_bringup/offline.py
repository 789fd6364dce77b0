"""One experiment through the offline core loop, with the parameters the ROS graph would use.

``run_offline(experiment)`` builds what the five nodes of ``cardiac run`` build -- heart_source's
sample stream, the frequency estimator core, the controller core and robot_sim's plant -- from the
same parameter sources in the same order (``GraphRunner.node_params_files``: config/phantom.yaml,
config/<node>.yaml; then ``GraphRunner.node_parameters``: the runner's per-run values, the preset's
and the ``--set`` overrides), and closes the loop with
``tracking_controller_pkg.core.lockstep_loop.run_lockstep``, which steps the cores exactly as the
lockstep graph does. The result equals the graph's to 1e-9 m (test/test_system_suite.py checks it
against a real graph run) and takes a fraction of its time: no processes, no DDS.

Parameter resolution mirrors the nodes: a ROS parameters file is flattened to dotted names
(``phantom.l1``, ``tuned.horizon_s``) under the keys ``/**`` and the node's name, later sources win,
and each node's dataclasses are built from those values as ``declare_dataclass`` /
``declare_with_presets`` would (the controller's ``ControllerSpec`` says which, with which presets
and robot-dependent defaults, and its ``build_controller`` builds the core). No rclpy context is
created: the node classes are imported only for their spec and builder.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
import functools
import importlib
import math
from pathlib import Path
import tempfile
import time
from types import SimpleNamespace
from typing import Any

import yaml

from heart_motion_pkg.replay import SourceStream, source_stream
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from robot_sim_pkg.core.safety_params import SafetySupervisorParams
from tracking_common_pkg.core.parameter_fields import parameter_fields
from tracking_common_pkg.parameters import field_default, from_parameter_value
from tracking_controller_pkg.controller_node_params import ControllerNodeParams
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, LoopResult, run_lockstep

from .experiment import Experiment, ExperimentError, heart_bag_duration
from .runner import GraphRunner

#: The node class of each controller (imported for its ``spec`` and ``build_controller`` only).
CONTROLLER_NODES = {
    'output_regulator': 'regulator_pkg.output_regulator:OutputRegulatorNode',
    'mpc_controller': 'mpc_pkg.mpc_controller:MpcController',
    'computed_torque_pd': 'tracking_controller_pkg.computed_torque_pd:ComputedTorquePdNode',
}


def flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Nested parameter mappings as rcl reads them: ``{'a': {'b': 1}}`` -> ``{'a.b': 1}``."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def file_values(path: Path, node: str) -> dict[str, Any]:
    """The parameters a ROS parameters file gives ``node`` (keys ``/**``, ``node``, ``/node``, in
    the file's order, later entries win)."""
    try:
        document = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ExperimentError(f'{path}: cannot read parameters ({exc})') from None
    values: dict[str, Any] = {}
    for key, section in document.items():
        if key in ('/**', node, f'/{node}') and isinstance(section, Mapping):
            values.update(flatten(section.get('ros__parameters') or {}))
    return values


def node_values(runner: GraphRunner, node: str, duration_s: float) -> dict[str, Any]:
    """Every parameter value ``node`` receives in ``runner``'s graph, by dotted name."""
    values: dict[str, Any] = {}
    for path in runner.node_params_files(node):
        values.update(file_values(path, node))
    values.update(flatten(runner.node_parameters(node, duration_s)))
    return values


def _value(values: Mapping[str, Any], name: str, default: Any) -> Any:
    if name not in values:
        return default
    value = values[name]
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return from_parameter_value(value, default)


def build_dataclass(
    cls: type,
    values: Mapping[str, Any],
    *,
    prefix: str = '',
    defaults: Any = None,
    fixed: Mapping[str, Any] | None = None,
    presets: Mapping[str, Any] | None = None,
    preset_fields: tuple[str, ...] = (),
    default_mode: str | None = None,
) -> tuple[str | None, Any]:
    """``cls`` from parameter ``values`` as ``declare_dataclass`` (no presets) or
    ``declare_with_presets`` (mode selector ``mode``, blocks ``<mode>.<field>``) builds it.

    Returns (mode or None, instance); raises ``ValueError`` naming the class and the field.
    """
    fixed = dict(fixed or {})
    block: dict[str, Any] = {}
    mode = None
    if presets:
        mode = values.get('mode', default_mode if default_mode is not None else next(iter(presets)))
        if mode not in presets:
            raise ValueError(f'{cls.__name__}: parameter mode must be one of {tuple(presets)}, got {mode!r}')
        for name in preset_fields:
            block[name] = _value(values, f'{mode}.{name}', field_default(cls, name, presets[mode]))
        if 'mode' in {f.name for f in fields(cls)} and 'mode' not in fixed:
            fixed['mode'] = mode
    shared = {
        f.name: _value(values, prefix + f.name, field_default(cls, f.name, defaults))
        for f, _ in parameter_fields(cls)
        if f.name not in block and f.name not in fixed
    }
    return mode, cls(**shared, **block, **fixed)


def _node_class(controller: str) -> type:
    module, _, name = CONTROLLER_NODES[controller].partition(':')
    return getattr(importlib.import_module(module), name)


def build_controller(controller: str, values: Mapping[str, Any]) -> tuple[Any, PhantomParams, Any]:
    """(core, the controller's robot model, its parameter dataclass) as the node builds them."""
    node_class = _node_class(controller)
    spec = node_class.spec
    _, node_params = build_dataclass(ControllerNodeParams, values)
    _, phantom = build_dataclass(PhantomParams, values, prefix='phantom.')
    names = {f.name for f in fields(spec.params)}
    fixed = {name: getattr(node_params, name) for name in spec.node_fields if name in names}
    defaults = dict(spec.robot_defaults(phantom)) if spec.robot_defaults else None
    _, params = build_dataclass(
        spec.params,
        values,
        defaults=defaults,
        fixed=fixed,
        presets=spec.presets,
        preset_fields=spec.preset_fields,
    )
    owner = SimpleNamespace(
        phantom=phantom,
        control_rate=node_params.control_rate,
        node_params=node_params,
        schedule=node_params.schedule,
        lockstep=node_params.lockstep,
    )
    return node_class.build_controller(owner, params), phantom, params


def build_estimator(values: Mapping[str, Any]) -> Any:
    """The frequency estimator core as the frequency_estimator node builds it."""
    from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
    from heart_motion_pkg.core.frequency_estimator_params import (
        MODE_PRESETS,
        PRESET_FIELDS,
        FrequencyEstimatorParams,
    )
    from heart_motion_pkg.frequency_estimator import FrequencyEstimatorNodeParams

    _, node_params = build_dataclass(FrequencyEstimatorNodeParams, values)
    _, params = build_dataclass(
        FrequencyEstimatorParams,
        values,
        fixed={'cycle_s': node_params.estimator_cycle},
        presets=MODE_PRESETS,
        preset_fields=PRESET_FIELDS,
        default_mode='varpro',
    )
    return FrequencyEstimator(params)


def build_plant(values: Mapping[str, Any]) -> PhantomPlant:
    """robot_sim's plant (its own ``phantom.*``, PlantParams, initial state)."""
    from robot_sim_pkg.robot_sim import RobotSimParams

    _, sim = build_dataclass(RobotSimParams, values)
    _, plant = build_dataclass(PlantParams, values)
    _, phantom = build_dataclass(PhantomParams, values, prefix='phantom.')
    return PhantomPlant(phantom, plant, sim.initial_position, sim.initial_velocity)


def build_supervisor(values: Mapping[str, Any], phantom: PhantomParams, control_rate: float):
    """robot_sim's safety supervisor (its ``safety.*`` parameters, the plant's robot), or None
    when ``safety.enabled`` is false."""
    from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams

    _, params = build_dataclass(SafetySupervisorParams, values, prefix='safety.')
    return SafetySupervisor(params, phantom, control_rate) if params.enabled else None


def _file_stamp(path: str) -> tuple[tuple[str, int, int], ...]:
    """(name, size, mtime) of a bag's files or of a scenario file: a changed input misses the memo."""
    if not path:
        return ()
    root = Path(path)
    files = (
        sorted(p for p in root.iterdir() if p.is_file()) if root.is_dir() else [root] if root.exists() else []
    )
    return tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in files)


@functools.lru_cache(maxsize=8)
def _stream(bag_path: str, scenario_path: str, rest: tuple[float, ...], stamp: tuple) -> SourceStream:
    stream = source_stream(bag_path, scenario_path, rest)
    for array in (stream.stamps_ns, stream.positions, stream.truth_positions, stream.truth_frequencies):
        if array is not None:
            array.flags.writeable = False  # shared by every case of this process: read only
    return stream


def build_source(values: Mapping[str, Any]) -> SourceStream:
    """What heart_source publishes (memoized per process by the bag's or scenario's file stamps:
    a sweep's worker reads each heart once, not once per case)."""
    from heart_motion_pkg.heart_source import HeartSourceParams

    _, params = build_dataclass(HeartSourceParams, values)
    rest = tuple(float(v) for v in params.rest_position)
    stamp = (_file_stamp(params.bag_path), _file_stamp(params.scenario_path))
    return _stream(params.bag_path, params.scenario_path, rest, stamp)


@functools.lru_cache(maxsize=32)
def _bag_duration(bag: Path, stamp: tuple) -> float:
    return heart_bag_duration(bag)


@dataclass
class OfflineRun:
    """An experiment's offline closed loop: the loop result, the stream it was fed, the models."""

    experiment: Experiment
    duration_s: float
    stream: SourceStream
    result: LoopResult
    phantom: PhantomParams
    controller_params: Any
    #: wall time of ``run_lockstep`` alone [s] (the rest: parameters, cores, the heart's stream).
    loop_wall_s: float = math.nan
    #: how the tip left robot_sim's safety envelope ('' if it did not: ``safety_outcome.divergence``)
    divergence: str = ''


def _scenario(experiment: Experiment) -> str | None:
    """The scenario file heart_source synthesizes instead of replaying the bag, if any."""
    return experiment.parameters.get('heart_source', {}).get('scenario_path') or None


def _source_name(experiment: Experiment) -> str:
    """'scenario <stem>' or 'bag <name>': what the run's heart comes from (a sweep's scenario case
    keeps its preset's bag, which it never replays)."""
    scenario = _scenario(experiment)
    return f'scenario {Path(scenario).stem}' if scenario else f'bag {experiment.bag.name}'


def _check_duration(experiment: Experiment, duration: float, stream: SourceStream) -> None:
    """A run longer than its heart data would score nothing past the last sample and end in
    the supervisor's heart-data timeout, counted as a safety event no controller caused."""
    last_s = float(stream.stamps_ns[-1]) * 1e-9 if len(stream.stamps_ns) else 0.0
    if duration > last_s + 1e-6:
        scenario = _scenario(experiment)
        source = _source_name(experiment)
        raise ExperimentError(
            f'{source} / {experiment.controller}: duration {duration:g} s is longer than the heart '
            f'data (last sample at {last_s:g} s): past it the safety supervisor stops the robot for '
            f'lack of heart data; give a duration <= that{"" if scenario else ", or 0 for the whole bag"}'
        )


def run_offline(experiment: Experiment) -> OfflineRun:
    """Run ``experiment`` (lockstep only) through ``run_lockstep``; raises ``ExperimentError`` for
    a bad bag or parameter (the graph would exit 2 for the same)."""
    if not experiment.lockstep:
        raise ExperimentError('the offline loop is the lockstep graph; wall-clock runs need the graph')
    bag_duration = _bag_duration(experiment.bag, _file_stamp(str(experiment.bag)))
    duration = experiment.duration if experiment.duration > 0.0 else bag_duration
    with tempfile.TemporaryDirectory(prefix='cardiac_offline_') as tmp:
        runner = GraphRunner(experiment, Path(tmp))  # for its parameter sources only; never run
        runner.check_parameters(duration)  # an undeclared name: ExperimentError, as the graph's exit 2
        values = {node: node_values(runner, node, duration) for node in runner.nodes()}
    controller = experiment.controller
    try:
        stream = build_source(values['heart_source'])
        estimator = build_estimator(values['frequency_estimator'])
        core, phantom, params = build_controller(controller, values[controller])
        plant = build_plant(values['robot_sim'])
        node_params = build_dataclass(ControllerNodeParams, values[controller])[1]
        supervisor = build_supervisor(values['robot_sim'], plant.phantom, node_params.control_rate)
    except (ValueError, RuntimeError) as exc:
        raise ExperimentError(f'{_source_name(experiment)} / {controller}: {exc}') from None
    _check_duration(experiment, duration, stream)
    config = LoopConfig(
        control_rate=node_params.control_rate, duration_s=duration, schedule=node_params.schedule
    )
    start = time.perf_counter()
    result = run_lockstep(
        stream.stamps_ns, stream.positions, core, plant, estimator, config, phantom, supervisor=supervisor
    )
    loop_wall = time.perf_counter() - start
    safety = build_dataclass(SafetySupervisorParams, values['robot_sim'], prefix='safety.')[1]
    divergence = _divergence(stream, result, plant.phantom, safety)
    return OfflineRun(experiment, duration, stream, result, phantom, params, loop_wall, divergence)


def _divergence(
    stream: SourceStream, result: LoopResult, robot: PhantomParams, safety: SafetySupervisorParams
) -> str:
    """``safety_outcome.divergence`` of the loop's tip p(theta_k) against the samples as heart_source
    publishes them, as the runner judges a graph run from its bag: only when the supervisor did
    not act (when it did, the case needed it, whatever the tip did while it braked)."""
    if result.counters.get('safety_events', 0):
        return ''
    from robot_sim_pkg.core.kinematics import forward_kinematics_rows

    from .envelope_judge import EnvelopeModel
    from .run_bag import RunRecord
    from .safety_outcome import divergence

    t_heart = stream.stamps_ns * 1e-9
    record = RunRecord(
        path=Path(),
        heart_t=t_heart,
        heart_p=stream.positions,
        tip_t=result.stamps_ns * 1e-9,
        tip=forward_kinematics_rows(result.theta, robot),
    )
    if stream.truth_positions is not None:
        record.truth_t, record.truth_p = t_heart, stream.truth_positions
    return divergence(record, EnvelopeModel.of(safety), safety.enabled)


__all__ = [
    'CONTROLLER_NODES',
    'OfflineRun',
    'build_controller',
    'build_dataclass',
    'build_estimator',
    'build_plant',
    'build_source',
    'build_supervisor',
    'flatten',
    'node_values',
    'run_offline',
]
