"""The one description of the tracking graph: `cardiac run` (``GraphRunner``) and the launch files
(launch/tracking.launch.py, launch/compare_controllers.launch.py) both build their nodes from it.

For each node: its package and executable, its parameters files (the installed
share/heart_tracking_bringup/config: phantom.yaml for robot_sim and the controllers, then
<node>.yaml) and the per-run parameters (the shared timing parameters the node declares, the bag,
the duration, the recorder's output and log time, the start-up gates ``min_*_subscribers`` that
match the nodes started). Installed data: the bundled heart bags are in
share/heart_motion_pkg/bags (``bundled_bag``); outputs go to a fresh timestamped directory in the
working directory (``timestamped_dir``), as ``ros2 bag record`` writes ``rosbag2_<date>-<time>``.

``exit_outcome`` is the launch files' rule for a node that exits: robot_sim exiting 0 ends the
run; any node that exits non-zero, or another node that exits before the shutdown, fails it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
import os
from pathlib import Path

from .experiment import (
    CONTROLLERS,
    NODE_PACKAGES,
    ROBOT_MODEL_NODES,
    ExperimentError,
    gating_parameters,
)

#: Parameters every node of the graph shares (docs/architecture.md "Parameters shared across
#: nodes"); each node is given those it declares.
SHARED_PARAMETERS = ('lockstep', 'control_rate', 'estimator_cycle', 'estimate_latency')
DEFAULT_BAG = 'benchmark_heart'
#: With a bag player, robot_sim's 'auto' duration is the bag's less this [s]: it steps on the
#: player's /clock, which stops with the last message (robot_sim starts a little after it).
PLAYER_MARGIN_S = 0.5


def bundled_bags_dir() -> Path:
    """share/heart_motion_pkg/bags (the heart bags the workspace ships)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('heart_motion_pkg')) / 'bags'
    except (ImportError, LookupError) as exc:
        raise ExperimentError(f'cannot find the installed heart bags ({exc}); source the workspace') from None


def bundled_bag(name: str = DEFAULT_BAG) -> Path:
    """An installed heart bag by name (``benchmark_heart``, ``short_heart``, ...)."""
    path = bundled_bags_dir() / name
    if not (path / 'metadata.yaml').is_file():
        known = sorted(p.name for p in bundled_bags_dir().iterdir() if (p / 'metadata.yaml').is_file())
        raise ExperimentError(f'no bundled heart bag {name!r} (bags: {", ".join(known)})')
    return path


def timestamped_dir(prefix: str, parent: str | os.PathLike = '.', now: datetime | None = None) -> Path:
    """A directory name that does not exist yet: ``<parent>/<prefix>_<YYYYmmdd-HHMMSS>[_N]``."""
    stamp = (now or datetime.now()).strftime('%Y%m%d-%H%M%S')
    base = Path(parent) / f'{prefix}_{stamp}'
    path, n = base, 1
    while path.exists():
        n += 1
        path = base.with_name(f'{base.name}_{n}')
    return path


@dataclass(frozen=True)
class GraphSettings:
    """What a run of the graph is given (the launch arguments; ``cardiac run``'s experiment)."""

    controller: str = CONTROLLERS[0]
    bag: str = ''  # '' = the bundled benchmark bag
    duration: float = 0.0
    control_rate: float = 1000.0
    lockstep: bool = True
    estimator_cycle: float = 1.0
    estimate_latency: float = 0.01
    record: bool = True
    #: The topics the recorder records (its ``topics``); empty: every topic of the graph.
    recorded_topics: tuple[str, ...] = ()
    bag_out: str = ''
    #: False: no heart_source; the user plays a heart bag (``ros2 bag play BAG --clock 1000`` or
    #: ``cardiac bag play BAG --clock 1000``): wall clock, robot_sim on the player's /clock.
    heart_source: bool = True

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ExperimentError(
                f'controller must be one of {", ".join(CONTROLLERS)}, got {self.controller!r}'
            )
        if not self.heart_source and self.lockstep:
            raise ExperimentError(
                'heart_source:=false (a bag player feeds the graph) needs lockstep:=false: in lockstep '
                'robot_sim is the time master and heart_source follows its /clock'
            )


@dataclass(frozen=True)
class GraphNode:
    """One node as started: ``ros2 run <package> <executable> --ros-args --params-file ... -p ...``."""

    name: str
    package: str
    executable: str
    params_files: tuple[Path, ...] = ()
    parameters: dict = field(default_factory=dict)


def node_order(controller: str, *, record: bool = True, heart_source: bool = True) -> list[str]:
    """Start order (each node waits for its peers through its gates: order only saves time)."""
    names = ['bag_recorder'] if record else []
    names += ['frequency_estimator', controller]
    return [*names, 'heart_source', 'robot_sim'] if heart_source else [*names, 'robot_sim']


def installed_config_dir() -> Path:
    """$CARDIAC_CONFIG_DIR, else share/heart_tracking_bringup/config as installed (not followed
    into the checkout when the install links there)."""
    env = os.environ.get('CARDIAC_CONFIG_DIR')
    if env:
        return Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('heart_tracking_bringup')) / 'config'
    except (ImportError, LookupError) as exc:
        raise ExperimentError(f'cannot find the installed config ({exc}); source the workspace') from None


def params_files(node: str) -> list[Path]:
    """The installed parameters files ``node`` is given, in order (later files win)."""
    config = installed_config_dir()
    names = (['phantom.yaml'] if node in ROBOT_MODEL_NODES else []) + [f'{node}.yaml']
    return [config / name for name in names if (config / name).is_file()]


def node_parameters(node: str, settings: GraphSettings) -> dict[str, object]:
    """The per-run parameters of ``node`` (given after its parameters files)."""
    from .parameter_names import declared_parameters

    shared = {
        'lockstep': settings.lockstep,
        'control_rate': float(settings.control_rate),
        'estimator_cycle': float(settings.estimator_cycle),
        'estimate_latency': float(settings.estimate_latency),
    }
    declared = declared_parameters(node)
    params: dict[str, object] = {k: v for k, v in shared.items() if k in declared}
    if node == 'heart_source':
        params['bag_path'] = str(settings.bag or bundled_bag())
        params['scenario_path'] = ''
    if node == 'robot_sim':
        params['duration'] = float(settings.duration)
        if not settings.heart_source:  # its stamps on the player's /clock: the heart bag's time
            params['use_sim_time'] = True
    if node == 'bag_recorder':
        params['bag_path'] = str(settings.bag_out)
        params['log_time'] = 'stamp' if settings.lockstep or not settings.heart_source else 'receive'
    gates = gating_parameters(settings.controller, settings.record, settings.recorded_topics)
    params.update(gates.get(node, {}))
    return params


def graph_nodes(settings: GraphSettings) -> list[GraphNode]:
    """Every node of the graph ``settings`` describes, in start order."""
    return [
        GraphNode(
            name=node,
            package=NODE_PACKAGES[node],
            executable=node,
            params_files=tuple(params_files(node)),
            parameters=node_parameters(node, settings),
        )
        for node in node_order(
            settings.controller, record=settings.record, heart_source=settings.heart_source
        )
    ]


@dataclass(frozen=True)
class LaunchArgument:
    """A launch argument: ``DeclareLaunchArgument(name, default_value=, description=, choices=)``."""

    name: str
    default: str
    description: str
    choices: tuple[str, ...] | None = None


_BOOL = ('true', 'false')

#: tracking.launch.py's arguments (compare_controllers.launch.py declares the same but bag_out).
LAUNCH_ARGUMENTS = (
    LaunchArgument('controller', CONTROLLERS[0], 'controller node', CONTROLLERS),
    LaunchArgument(
        'bag',
        '',
        "heart bag directory (absolute, or relative to the working directory, or a bundled bag's "
        "name such as short_heart); '' = the bundled share/heart_motion_pkg/bags/benchmark_heart",
    ),
    LaunchArgument(
        'duration',
        'auto',
        "simulated seconds robot_sim runs [s]; 'auto' = the heart bag's duration (0.5 s less with "
        'heart_source:=false); 0 = until stopped',
    ),
    LaunchArgument('control_rate', '1000.0', 'robot_sim and controller rate [Hz]'),
    LaunchArgument(
        'lockstep',
        'true',
        'true: deterministic lockstep on /clock (robot_sim); false: wall clock at the recorded pace',
        _BOOL,
    ),
    LaunchArgument('record', 'true', 'start bag_recorder (every topic to an MCAP bag)', _BOOL),
    LaunchArgument(
        'heart_source',
        'true',
        'false: no heart_source; play a heart bag yourself once the graph is up, '
        '`ros2 bag play BAG --clock 1000` (needs lockstep:=false; robot_sim follows its /clock)',
        _BOOL,
    ),
    LaunchArgument(
        'bag_out',
        '',
        "recorder output bag (must not exist); '' = a fresh tracking_<YYYYmmdd-HHMMSS> in the working directory",
    ),
)


def _bool_argument(name: str, text: str) -> bool:
    value = text.strip().lower()
    if value not in _BOOL:
        raise ExperimentError(f"launch argument '{name}' must be true or false, got {text!r}")
    return value == 'true'


def launch_settings(values: dict[str, str], cwd: str | os.PathLike | None = None) -> GraphSettings:
    """``GraphSettings`` from launch argument strings (missing ones take their defaults): the bag
    resolved (the working directory's, else a bundled bag by name), 'auto' duration = the bag's,
    '' bag_out = a fresh timestamped directory in ``cwd`` (default: the working directory)."""
    from .experiment import heart_bag_duration, resolve_path

    args = {a.name: a.default for a in LAUNCH_ARGUMENTS}
    unknown = sorted(set(values) - set(args))
    if unknown:
        raise ExperimentError(f'unknown launch argument(s) {unknown} (arguments: {sorted(args)})')
    args.update(values)
    for a in LAUNCH_ARGUMENTS:
        if a.choices and args[a.name] not in a.choices:
            raise ExperimentError(
                f"launch argument '{a.name}' must be one of {', '.join(a.choices)}, got {args[a.name]!r}"
            )
    cwd = Path(cwd) if cwd is not None else Path.cwd()
    bag = bundled_bag() if not args['bag'] else resolve_path(args['bag'], 'bag')
    if not (bag / 'metadata.yaml').is_file():
        raise ExperimentError(
            f"launch argument 'bag': {args['bag']}: no such heart bag in {Path.cwd()} nor among the "
            f'bundled ones ({bundled_bags_dir()})'
        )
    heart_source = _bool_argument('heart_source', args['heart_source'])
    try:
        duration = heart_bag_duration(bag) if args['duration'] == 'auto' else float(args['duration'])
        if args['duration'] == 'auto' and not heart_source:
            # robot_sim steps on the player's /clock, which stops with the bag's last message.
            duration = max(duration - PLAYER_MARGIN_S, 0.0)
        rate = float(args['control_rate'])
    except ValueError as exc:
        raise ExperimentError(f'launch argument: {exc}') from None
    bag_out = args['bag_out'] or str(timestamped_dir('tracking', cwd))
    return GraphSettings(
        controller=args['controller'],
        bag=str(bag),
        duration=duration,
        control_rate=rate,
        lockstep=_bool_argument('lockstep', args['lockstep']),
        record=_bool_argument('record', args['record']),
        heart_source=heart_source,
        bag_out=str(Path(cwd) / bag_out) if not Path(bag_out).is_absolute() else bag_out,
    )


def exit_outcome(node: str, returncode: int | None, shutting_down: bool) -> tuple[str, bool]:
    """(reason to shut the graph down, whether the run failed) when ``node`` exits.

    robot_sim is the time master: its exit 0 is the end of the run. A non-zero exit of any node
    fails the run; so does another node's exit 0 before the shutdown (it stopped serving the graph).
    """
    if returncode not in (0, None):
        return f'{node} failed with exit code {returncode}', True
    if node == 'robot_sim' or shutting_down:
        return f'{node} finished', False
    return f'{node} exited (code 0) during the run', True


__all__ = [
    'DEFAULT_BAG',
    'LAUNCH_ARGUMENTS',
    'SHARED_PARAMETERS',
    'GraphNode',
    'GraphSettings',
    'LaunchArgument',
    'bundled_bag',
    'bundled_bags_dir',
    'exit_outcome',
    'graph_nodes',
    'installed_config_dir',
    'launch_settings',
    'node_order',
    'node_parameters',
    'params_files',
    'timestamped_dir',
]
