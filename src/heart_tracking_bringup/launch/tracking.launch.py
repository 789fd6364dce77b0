"""Launch the tracking graph: ``ros2 launch heart_tracking_bringup tracking.launch.py [ARG:=VALUE ...]``.

``ros2 launch heart_tracking_bringup tracking.launch.py --show-args`` lists the arguments
(``heart_tracking_bringup.graph.LAUNCH_ARGUMENTS``: controller, bag, duration, control_rate,
lockstep, record, bag_out, heart_source). Works from any directory: the default heart bag is the
installed share/heart_motion_pkg/bags/benchmark_heart, the parameters the installed
share/heart_tracking_bringup/config, and the recorder writes a fresh ``tracking_<date>-<time>``
bag in the working directory. The nodes and their parameters come from
``heart_tracking_bringup.graph``, the description ``cardiac run`` uses too.
``heart_source:=false lockstep:=false`` leaves heart_source out: play the heart bag yourself once
the graph is up, ``ros2 bag play BAG --clock 1000`` (robot_sim follows its /clock).

Every node has an ``OnProcessExit`` handler (``graph.exit_outcome``): robot_sim's exit 0 ends the
run (``Shutdown``); any node's non-zero exit, or another node's exit before the shutdown, shuts
the graph down with the reason and makes ``ros2 launch`` exit 1 (launch returns 1 when an event
handler raises). Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of your own.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from heart_tracking_bringup import graph


class GraphFailedError(RuntimeError):
    """A node of the graph failed: launch logs this, shuts down and exits 1."""


def _on_exit(node_name):
    def handler(event, context):
        shutting_down = bool(getattr(context, 'is_shutdown', False))
        reason, failed = graph.exit_outcome(node_name, event.returncode, shutting_down)
        if failed:
            raise GraphFailedError(reason)
        if shutting_down:
            return None
        return [
            LogInfo(msg=f'[tracking.launch] {reason}: shutting down'),
            EmitEvent(event=Shutdown(reason=reason)),
        ]

    return handler


def _graph(context, *args, **kwargs):
    values = {a.name: LaunchConfiguration(a.name).perform(context) for a in graph.LAUNCH_ARGUMENTS}
    settings = graph.launch_settings(values)
    actions = [
        LogInfo(
            msg=f'[tracking.launch] {settings.controller} on {settings.bag}, '
            f'{"lockstep" if settings.lockstep else "wall clock"}, {settings.duration:g} s'
            + (f', recording to {settings.bag_out}' if settings.record else '')
        )
    ]
    for spec in graph.graph_nodes(settings):
        node = Node(
            package=spec.package,
            executable=spec.executable,
            name=spec.name,
            output='screen',
            parameters=[*(str(p) for p in spec.params_files), spec.parameters],
        )
        actions += [
            node,
            RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_exit(spec.name))),
        ]
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(
                    a.name,
                    default_value=a.default,
                    description=a.description,
                    choices=list(a.choices) if a.choices else None,
                )
                for a in graph.LAUNCH_ARGUMENTS
            ),
            OpaqueFunction(function=_graph),
        ]
    )
