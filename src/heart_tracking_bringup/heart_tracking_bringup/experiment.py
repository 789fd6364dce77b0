"""Experiment definitions: presets (config/experiments/*.yaml), node parameter files, overrides.

An experiment is one heart bag, one controller and the shared timing parameters. The runner
gives every node, in this order: config/phantom.yaml (robot_sim and the controllers),
config/<node>.yaml, then single ``-p`` parameters: the shared ones (lockstep, control_rate,
estimator_cycle, estimate_latency), what the graph needs (bag_path, duration, the start-up gates
min_*_subscribers, stats_file), and last the preset's and the command line's overrides
(``--set node.parameter=value``), so the user always wins.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field, replace
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

if TYPE_CHECKING:  # heart_motion_pkg is imported where a bag is read
    from heart_motion_pkg.heart_bag import HeartRecording

CONTROLLERS = ('output_regulator', 'mpc_controller', 'computed_torque_pd')
CONTROLLER_PACKAGES = {
    'output_regulator': 'regulator_pkg',
    'mpc_controller': 'mpc_pkg',
    'computed_torque_pd': 'tracking_controller_pkg',
}
NODE_PACKAGES = {
    'heart_source': 'heart_motion_pkg',
    'frequency_estimator': 'heart_motion_pkg',
    'robot_sim': 'robot_sim_pkg',
    'bag_recorder': 'heart_tracking_bringup',
    **CONTROLLER_PACKAGES,
}
#: Nodes that take config/phantom.yaml (the plant and the controllers' models).
ROBOT_MODEL_NODES = ('robot_sim', *CONTROLLERS)


class ExperimentError(ValueError):
    """A bad preset, override or path; the message names the file or option."""


def config_dir() -> Path:
    """The workspace config/ directory: $CARDIAC_CONFIG_DIR, else the installed share/<pkg>/config."""
    env = os.environ.get('CARDIAC_CONFIG_DIR')
    if env:
        return Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory('heart_tracking_bringup')) / 'config'
    except (ImportError, LookupError) as exc:
        raise ExperimentError(f'cannot find the config directory ({exc}); set CARDIAC_CONFIG_DIR') from None
    # With --symlink-install the files link back into the workspace: use the real directory so
    # presets added after the build are found too.
    for entry in sorted(share.glob('*.yaml')):
        return entry.resolve().parent
    return share


def workspace_root() -> Path:
    return config_dir().parent


def resolve_path(text: str | os.PathLike, what: str) -> Path:
    """A path as given if it exists; else a bundled heart bag (``bags/<name>`` or ``<name>``, from
    the installed share/heart_motion_pkg/bags), else relative to the workspace root; absolute."""
    path = Path(text).expanduser()
    if path.is_absolute() or path.exists():
        return path.resolve()
    parts = path.parts
    if parts and len(parts) <= 2 and (len(parts) == 1 or parts[0] == 'bags'):
        from .graph import bundled_bags_dir

        try:
            candidate = bundled_bags_dir() / parts[-1]
        except ExperimentError:
            candidate = None
        if candidate is not None and candidate.exists():
            return candidate
    candidate = workspace_root() / path
    return candidate.resolve() if candidate.exists() else path.resolve()


def parse_value(text: str):
    """A command-line parameter value with YAML rules ('40' -> 40, '40.0' -> 40.0, '[1, 2]' -> list)."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ExperimentError(f'cannot parse parameter value {text!r}: {exc}') from None


def parse_override(text: str) -> tuple[str, str, object]:
    """'node.parameter=value' -> (node, parameter, value). Parameter may itself contain dots."""
    if '=' not in text or '.' not in text.split('=', 1)[0]:
        raise ExperimentError(
            f'--set {text!r}: expected NODE.PARAMETER=VALUE, e.g. output_regulator.mode=paper'
        )
    key, value = text.split('=', 1)
    node, param = key.split('.', 1)
    if node not in NODE_PACKAGES:
        raise ExperimentError(
            f'--set {text!r}: unknown node {node!r} (nodes: {", ".join(sorted(NODE_PACKAGES))})'
        )
    return node, param, parse_value(value)


@dataclass(frozen=True)
class Experiment:
    """One run of the graph.

    Attributes:
        bag: heart bag directory (absolute).
        controller: one of ``CONTROLLERS``.
        controllers: controllers ``compare`` runs.
        duration: simulated time [s]; 0 = the bag's duration (last minus first sample stamp).
        control_rate: robot_sim and controller rate [Hz].
        lockstep: deterministic lockstep (True) or wall clock.
        estimator_cycle, estimate_latency: [s], docs/architecture.md "Parameters shared across nodes".
        transient_s: scoring: figures "after transient" start here [s].
        parameters: {node: {parameter: value}} applied last.
        name: preset name (for reports).
    """

    bag: Path
    controller: str = 'output_regulator'
    controllers: tuple[str, ...] = CONTROLLERS
    duration: float = 0.0
    control_rate: float = 1000.0
    lockstep: bool = True
    estimator_cycle: float = 1.0
    estimate_latency: float = 0.01
    transient_s: float = 2.0
    parameters: dict = field(default_factory=dict)
    name: str = 'custom'

    def __post_init__(self) -> None:
        for ctrl in (self.controller, *self.controllers):
            if ctrl not in CONTROLLERS:
                raise ExperimentError(f'controller must be one of {CONTROLLERS}, got {ctrl!r}')
        for name in ('duration', 'transient_s', 'estimate_latency'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ExperimentError(f'{name} must be a finite number >= 0, got {value!r}')
        for name in ('control_rate', 'estimator_cycle'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ExperimentError(f'{name} must be a positive number, got {value!r}')
        if not isinstance(self.parameters, dict) or not all(
            node in NODE_PACKAGES and isinstance(v, dict) for node, v in self.parameters.items()
        ):
            raise ExperimentError(
                f'parameters must map node names {sorted(NODE_PACKAGES)} to mappings, got {self.parameters!r}'
            )

    def with_overrides(self, overrides: list[str]) -> Experiment:
        params = {node: dict(values) for node, values in self.parameters.items()}
        for text in overrides:
            node, param, value = parse_override(text)
            params.setdefault(node, {})[param] = value
        return replace(self, parameters=params)


_KEYS = {
    'bag',
    'controller',
    'controllers',
    'duration',
    'control_rate',
    'lockstep',
    'estimator_cycle',
    'estimate_latency',
    'transient_s',
    'parameters',
}


def preset_path(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') and path.exists():
        return path
    candidate = config_dir() / 'experiments' / f'{name_or_path}.yaml'
    if candidate.exists():
        return candidate
    known = sorted(p.stem for p in (config_dir() / 'experiments').glob('*.yaml'))
    raise ExperimentError(
        f'no experiment preset {name_or_path!r} (presets: {", ".join(known)}; or a .yaml path)'
    )


def load_preset(name_or_path: str = 'benchmark') -> Experiment:
    path = preset_path(name_or_path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ExperimentError(f'{path}: cannot read preset ({exc})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('experiment'), dict):
        raise ExperimentError(f"{path}: expected a top-level 'experiment:' mapping")
    values = dict(doc['experiment'])
    unknown = sorted(set(values) - _KEYS)
    if unknown:
        raise ExperimentError(f'{path}: unknown key(s) {unknown} (known: {sorted(_KEYS)})')
    if 'bag' not in values:
        raise ExperimentError(f"{path}: 'bag' is required")
    values['bag'] = resolve_path(values['bag'], 'bag')
    if 'controllers' in values:
        values['controllers'] = tuple(values['controllers'])
    values['parameters'] = values.get('parameters') or {}
    for key in ('duration', 'control_rate', 'estimator_cycle', 'estimate_latency', 'transient_s'):
        if key in values and isinstance(values[key], int) and not isinstance(values[key], bool):
            values[key] = float(values[key])
    try:
        return Experiment(name=path.stem, **values)
    except ExperimentError as exc:
        raise ExperimentError(f'{path}: {exc}') from None


def node_params_file(node: str) -> Path | None:
    path = config_dir() / f'{node}.yaml'
    return path if path.exists() else None


def phantom_params_file() -> Path | None:
    path = config_dir() / 'phantom.yaml'
    return path if path.exists() else None


def gating_parameters(
    controller: str, with_recorder: bool = True, recorded_topics: Collection[str] = ()
) -> dict[str, dict[str, int]]:
    """min_*_subscribers for the graph the runner starts (docs/architecture.md "Start-up").

    Subscribers per topic: /heart/poi: estimator, controller, robot_sim's safety supervisor (+
    recorder); each truth topic: recorder; /heart/end_of_data: estimator, controller (+ recorder),
    waited for when heart_source is stopped (latched, as /heart/frequencies); /joint_states:
    controller (+ recorder); /clock: heart_source (+ recorder); /robot/tip, /diagnostics:
    recorder; commands: robot_sim (+ recorder); /tracking/error: recorder; /heart/frequencies:
    controller (+ recorder), waited for when the estimator is stopped (latched: a subscriber
    matched late still gets every estimate). The recorder counts on the topics it records:
    ``recorded_topics`` (bag_recorder's ``topics``; empty: all of them, its default).
    """
    from tracking_common_pkg import topics  # rclpy's QoS: not imported where only presets are read

    def rec(topic: str) -> int:
        return int(with_recorder and (not recorded_topics or topic in recorded_topics))

    truth = min(rec(topics.HEART_POI_TRUTH), rec(topics.HEART_FREQUENCIES_TRUTH))  # one gate for both
    return {
        'heart_source': {
            'min_poi_subscribers': 3 + rec(topics.HEART_POI),
            'min_truth_subscribers': truth,
            'min_end_subscribers': 2 + rec(topics.HEART_END_OF_DATA),
        },
        'frequency_estimator': {'min_estimate_subscribers': 1 + rec(topics.HEART_FREQUENCIES)},
        'robot_sim': {
            'min_joint_state_subscribers': 1 + rec(topics.JOINT_STATES),
            'min_clock_subscribers': 1 + rec(topics.CLOCK),
            'min_tip_subscribers': rec(topics.ROBOT_TIP),
            'min_diagnostics_subscribers': rec(topics.DIAGNOSTICS),
            'min_command_publishers': 1,
        },
        controller: {
            'min_command_subscribers': 1 + rec(topics.EFFORT_COMMANDS),
            'min_error_subscribers': rec(topics.TRACKING_ERROR),
        },
    }


POI_TYPE = 'geometry_msgs/msg/PointStamped'


def scenario_data_duration(path: str | Path) -> float:
    """Time of the last sample a scenario file synthesizes [s] (first at 0); raises ExperimentError."""
    from heart_motion_pkg.scenario_file import load_scenario

    try:
        scenario = load_scenario(path)
    except (OSError, ValueError) as exc:
        raise ExperimentError(f'heart scenario {path}: {exc}') from None
    return (scenario.n_samples - 1) / float(scenario.sample_rate_hz)


def heart_bag_duration(bag: Path) -> float:
    """Duration of a heart bag [s] (last minus first /heart/poi stamp); raises ExperimentError."""
    return float(heart_bag_recording(bag).duration_s)


def dropped_samples_note(bag: Path, recording: HeartRecording) -> str:
    """What a run should say about ``recording``'s non-finite samples ('' without any): heart_source
    drops them, so they are gaps in /heart/poi."""
    dropped = recording.dropped_stamps_ns
    if not recording.dropped_non_finite:
        return ''
    first_ns = int(recording.stamps_ns[0]) if len(recording.stamps_ns) else 0
    span = (dropped - min(first_ns, int(dropped[0]))) * 1e-9
    return (
        f'heart bag {bag.name}: {recording.dropped_non_finite} sample(s) with NaN/inf are not published '
        f'(heart_source drops them), stamped {span[0]:.3f}-{span[-1]:.3f} s into the bag; a gap longer '
        "than robot_sim's safety.heart_timeout stops the robot (heart_data_stopped)"
    )


def heart_bag_recording(bag: Path) -> HeartRecording:
    """The heart bag ``bag`` read (``heart_bag.read_heart_bag``) after its topic and type checks;
    raises ExperimentError."""
    from rosbags.rosbag2 import Reader

    if not bag.exists():
        raise ExperimentError(f'heart bag {bag} does not exist')
    if not (bag / 'metadata.yaml').is_file():
        raise ExperimentError(f'heart bag {bag} is not a rosbag2 directory (no metadata.yaml)')
    try:
        from heart_motion_pkg.heart_bag import HeartBagError, read_heart_bag
    except ImportError:  # pragma: no cover - heart_motion_pkg is a dependency
        HeartBagError, read_heart_bag = ValueError, None
    try:
        with Reader(bag) as reader:
            types = {c.topic: c.msgtype for c in reader.connections}
    except Exception as exc:
        raise ExperimentError(f'heart bag {bag}: cannot read ({type(exc).__name__}: {exc})') from None
    if '/heart/poi' not in types:
        raise ExperimentError(f'heart bag {bag}: no /heart/poi topic (topics: {sorted(types)})')
    if types['/heart/poi'] != POI_TYPE:
        raise ExperimentError(
            f'heart bag {bag}: /heart/poi has type {types["/heart/poi"]}, expected {POI_TYPE}'
        )
    try:
        return read_heart_bag(bag)
    except (HeartBagError, ValueError) as exc:
        text = str(exc)  # read_heart_bag's messages start with the bag's path: not twice
        raise ExperimentError(
            f'heart bag {text}' if text.startswith(f'{bag}:') else f'heart bag {bag}: {text}'
        ) from None
