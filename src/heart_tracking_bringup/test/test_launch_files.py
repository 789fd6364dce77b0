"""Run the launch files' own code against recording doubles of the launch API.

`launch` and `launch_ros` are not installable for this Python (no wheels on PyPI), so these doubles
take the same keyword-only signatures as the real classes (launch / launch_ros, Jazzy) and record
what they are given: a misspelt keyword raises TypeError as the real ones would. What is checked is
the launch files' behaviour: the nodes and parameters built for the arguments, the exit handler on
every node and what it does for each exit (Shutdown with the reason, or raise: launch's exit 1).
"""

import importlib.util
from pathlib import Path
import sys
import types

import pytest

from heart_tracking_bringup import graph

LAUNCH = Path(__file__).resolve().parents[1] / 'launch'


class _Recorded:
    def __repr__(self) -> str:
        return f'{type(self).__name__}({vars(self)})'


class LaunchDescription(_Recorded):
    def __init__(self, initial_entities=None):
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument(_Recorded):
    def __init__(self, name, *, default_value=None, description=None, choices=None, **kwargs):
        assert not kwargs, kwargs
        if choices is not None:
            assert isinstance(choices, list) and default_value in choices
        self.name, self.default_value, self.description, self.choices = (
            name,
            default_value,
            description,
            choices,
        )


class OpaqueFunction(_Recorded):
    def __init__(self, *, function, args=None, kwargs=None):
        self.function = function


class LogInfo(_Recorded):
    def __init__(self, *, msg, **kwargs):
        self.msg = msg


class EmitEvent(_Recorded):
    def __init__(self, *, event, **kwargs):
        self.event = event


class RegisterEventHandler(_Recorded):
    def __init__(self, event_handler, **kwargs):
        self.event_handler = event_handler


class IncludeLaunchDescription(_Recorded):
    def __init__(self, launch_description_source, *, launch_arguments=None, **kwargs):
        self.source = launch_description_source
        self.launch_arguments = dict(launch_arguments or ())


class OnProcessExit(_Recorded):
    def __init__(self, *, target_action=None, on_exit, **kwargs):
        self.target_action, self.on_exit = target_action, on_exit


class Shutdown(_Recorded):
    def __init__(self, *, reason='reason not given', due_to_sigint=False):
        self.reason = reason


class PythonLaunchDescriptionSource(_Recorded):
    def __init__(self, launch_file_path):
        self.path = launch_file_path


class LaunchConfiguration(_Recorded):
    def __init__(self, variable_name, *, default=None):
        self.name = variable_name

    def perform(self, context):
        return context.launch_configurations[self.name]


class Node(_Recorded):
    def __init__(
        self, *, executable, package=None, name=None, namespace=None, parameters=None, output=None, **kwargs
    ):
        self.executable, self.package, self.name, self.parameters = executable, package, name, parameters


class Context:
    def __init__(self, declared, values):
        self.launch_configurations = {d.name: d.default_value for d in declared} | values
        self.is_shutdown = False


class Exited:
    def __init__(self, returncode):
        self.returncode = returncode


def _modules():
    tree = {
        'launch': {'LaunchDescription': LaunchDescription},
        'launch.actions': {
            c.__name__: c
            for c in (
                DeclareLaunchArgument,
                EmitEvent,
                IncludeLaunchDescription,
                LogInfo,
                OpaqueFunction,
                RegisterEventHandler,
            )
        },
        'launch.event_handlers': {'OnProcessExit': OnProcessExit},
        'launch.events': {'Shutdown': Shutdown},
        'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
        'launch.launch_description_sources': {'PythonLaunchDescriptionSource': PythonLaunchDescriptionSource},
        'launch_ros': {},
        'launch_ros.actions': {'Node': Node},
    }
    out = {}
    for name, members in tree.items():
        module = types.ModuleType(name)
        module.__dict__.update(members)
        out[name] = module
    return out


@pytest.fixture
def load(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # not the checkout
    for name, module in _modules().items():
        monkeypatch.setitem(sys.modules, name, module)

    def _load(file):
        spec = importlib.util.spec_from_file_location(file.replace('.', '_'), LAUNCH / file)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        description = module.generate_launch_description()
        declared = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
        opaque = [e for e in description.entities if isinstance(e, OpaqueFunction)]
        assert len(opaque) == 1
        return module, declared, opaque[0].function

    return _load


def test_tracking_launch_builds_the_graph_with_an_exit_handler_per_node(load, tmp_path):
    module, declared, build = load('tracking.launch.py')
    assert [d.name for d in declared] == [a.name for a in graph.LAUNCH_ARGUMENTS]
    assert all(d.description for d in declared)
    context = Context(declared, {'controller': 'mpc_controller', 'bag': 'short_heart'})
    actions = build(context)
    nodes = [a for a in actions if isinstance(a, Node)]
    handlers = [a.event_handler for a in actions if isinstance(a, RegisterEventHandler)]
    assert [n.name for n in nodes] == graph.node_order('mpc_controller')
    assert [h.target_action for h in handlers] == nodes  # one OnProcessExit per node
    by_name = {n.name: n for n in nodes}
    source = by_name['heart_source'].parameters
    assert source[-1]['bag_path'].endswith('share/heart_motion_pkg/bags/short_heart')
    assert Path(by_name['bag_recorder'].parameters[-1]['bag_path']).parent == tmp_path
    assert 7.9 < by_name['robot_sim'].parameters[-1]['duration'] < 8.1
    assert all(Path(p).is_file() for n in nodes for p in n.parameters[:-1])
    on_exit = {n.name: h.on_exit for n, h in zip(nodes, handlers, strict=True)}
    # robot_sim finished: Shutdown with the reason.
    result = on_exit['robot_sim'](Exited(0), context)
    shutdown = next(a for a in result if isinstance(a, EmitEvent)).event
    assert isinstance(shutdown, Shutdown) and shutdown.reason == 'robot_sim finished'
    # Any node failing: raise (launch logs it, shuts down with the reason and exits 1).
    with pytest.raises(module.GraphFailedError, match='heart_source failed with exit code 2'):
        on_exit['heart_source'](Exited(2), context)
    with pytest.raises(module.GraphFailedError, match='bag_recorder exited'):
        on_exit['bag_recorder'](Exited(0), context)
    context.is_shutdown = True  # stopped by the shutdown: nothing more to do
    assert on_exit['bag_recorder'](Exited(0), context) is None


def test_tracking_launch_refuses_bad_arguments_before_starting_anything(load):
    from heart_tracking_bringup.experiment import ExperimentError

    _, declared, build = load('tracking.launch.py')
    with pytest.raises(ExperimentError, match='no such heart bag'):
        build(Context(declared, {'bag': 'bags/benchmark_heartt'}))


def test_compare_launch_includes_tracking_with_every_argument_declared(load, tmp_path):
    _, declared, build = load('compare_controllers.launch.py')
    names = [d.name for d in declared]
    assert set(names) == {a.name for a in graph.LAUNCH_ARGUMENTS if a.name != 'bag_out'} | {'out'}
    assert all(d.description for d in declared)
    (include,) = build(Context(declared, {'controller': 'computed_torque_pd'}))
    assert include.source.path.endswith('share/heart_tracking_bringup/launch/tracking.launch.py')
    args = include.launch_arguments
    assert set(args) == {a.name for a in graph.LAUNCH_ARGUMENTS}  # all passed through, declared
    out = Path(args['bag_out'])
    assert out.name == 'computed_torque_pd' and out.parent.parent == tmp_path
    assert out.parent.name.startswith('compare_') and not out.exists()


def test_tracking_launch_without_heart_source_puts_robot_sim_on_the_players_clock(load):
    from heart_tracking_bringup.experiment import ExperimentError

    _, declared, build = load('tracking.launch.py')
    actions = build(Context(declared, {'heart_source': 'false', 'lockstep': 'false', 'bag': 'short_heart'}))
    nodes = {a.name: a for a in actions if isinstance(a, Node)}
    assert 'heart_source' not in nodes and len(nodes) == 4
    robot = nodes['robot_sim'].parameters[-1]
    assert robot['use_sim_time'] is True and robot['lockstep'] is False
    assert 7.4 < robot['duration'] < 7.6  # the bag's 8 s less the player margin
    assert nodes['bag_recorder'].parameters[-1]['log_time'] == 'stamp'
    with pytest.raises(ExperimentError, match='needs lockstep:=false'):
        build(Context(declared, {'heart_source': 'false'}))
