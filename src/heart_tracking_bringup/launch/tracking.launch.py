"""Launch the tracking graph with ``ros2 launch heart_tracking_bringup tracking.launch.py``.

Arguments: controller (output_regulator | mpc_controller | computed_torque_pd), bag (heart bag directory),
duration [s] (robot_sim; 0 = run until stopped -- give the bag's duration to stop with it),
control_rate [Hz], lockstep (true | false), record (true | false), bag_out (recorder output).
Parameters come from the installed config/ (share/heart_tracking_bringup/config): phantom.yaml,
<node>.yaml; the start-up gates min_*_subscribers match the graph started here, as `cardiac run`
sets them. Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of your own before
launching. (`cardiac run` is the runner used in this workspace; this file is for users with a
full ROS 2 install.)
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

CONTROLLER_PACKAGES = {
    'output_regulator': 'regulator_pkg',
    'mpc_controller': 'mpc_pkg',
    'computed_torque_pd': 'tracking_controller_pkg',
}


def _as_bool(text: str) -> bool:
    return text.strip().lower() in ('1', 'true', 'yes', 'on')


def _graph(context, *args, **kwargs):
    config = os.path.join(get_package_share_directory('heart_tracking_bringup'), 'config')
    controller = LaunchConfiguration('controller').perform(context)
    if controller not in CONTROLLER_PACKAGES:
        raise RuntimeError(f'controller must be one of {sorted(CONTROLLER_PACKAGES)}, got {controller!r}')
    record = _as_bool(LaunchConfiguration('record').perform(context))
    lockstep = _as_bool(LaunchConfiguration('lockstep').perform(context))
    rate = float(LaunchConfiguration('control_rate').perform(context))
    rec = 1 if record else 0
    common = {'lockstep': lockstep, 'control_rate': rate, 'estimator_cycle': 1.0, 'estimate_latency': 0.01}
    phantom = os.path.join(config, 'phantom.yaml')

    def files(node):
        path = os.path.join(config, f'{node}.yaml')
        return [path] if os.path.exists(path) else []

    robot_sim = Node(
        package='robot_sim_pkg',
        executable='robot_sim',
        name='robot_sim',
        output='screen',
        parameters=[
            phantom,
            *files('robot_sim'),
            common,
            {
                'duration': float(LaunchConfiguration('duration').perform(context)),
                'min_joint_state_subscribers': 1 + rec,
                'min_clock_subscribers': 1 + rec,
                'min_tip_subscribers': rec,
                'min_diagnostics_subscribers': rec,
                'min_command_publishers': 1,
            },
        ],
    )
    actions = [
        Node(
            package='heart_motion_pkg',
            executable='heart_source',
            name='heart_source',
            output='screen',
            parameters=[
                *files('heart_source'),
                common,
                {
                    'bag_path': LaunchConfiguration('bag').perform(context),
                    'scenario_path': '',
                    'min_poi_subscribers': 3 + rec,  # estimator, controller, robot_sim (+ recorder)
                },
            ],
        ),
        Node(
            package='heart_motion_pkg',
            executable='frequency_estimator',
            name='frequency_estimator',
            output='screen',
            parameters=[*files('frequency_estimator'), common],
        ),
        Node(
            package=CONTROLLER_PACKAGES[controller],
            executable=controller,
            name=controller,
            output='screen',
            parameters=[
                phantom,
                *files(controller),
                common,
                {'min_command_subscribers': 1 + rec, 'min_error_subscribers': rec},
            ],
        ),
        robot_sim,
        # robot_sim is the time master: when it finishes, the run is over.
        RegisterEventHandler(
            OnProcessExit(
                target_action=robot_sim, on_exit=[EmitEvent(event=Shutdown(reason='robot_sim finished'))]
            )
        ),
    ]
    if record:
        actions.insert(
            0,
            Node(
                package='heart_tracking_bringup',
                executable='bag_recorder',
                name='bag_recorder',
                output='screen',
                parameters=[
                    {
                        'bag_path': LaunchConfiguration('bag_out').perform(context),
                        'log_time': 'stamp' if lockstep else 'receive',
                    }
                ],
            ),
        )
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'controller',
                default_value='output_regulator',
                description='output_regulator | mpc_controller | computed_torque_pd',
            ),
            DeclareLaunchArgument(
                'bag', default_value='bags/benchmark_heart', description='heart bag directory'
            ),
            DeclareLaunchArgument(
                'duration',
                default_value='30.0',
                description='simulated seconds (robot_sim); the benchmark bag lasts 30 s',
            ),
            DeclareLaunchArgument('control_rate', default_value='1000.0', description='control rate [Hz]'),
            DeclareLaunchArgument(
                'lockstep', default_value='true', description='lockstep (true) or wall clock'
            ),
            DeclareLaunchArgument('record', default_value='true', description='start bag_recorder'),
            DeclareLaunchArgument('bag_out', default_value='tracking_run', description='recorder output bag'),
            OpaqueFunction(function=_graph),
        ]
    )
