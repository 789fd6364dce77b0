"""Both controllers one after the other is a job for `cardiac compare`; this launch file runs one
controller of the comparison with its own recorder output: ``ros2 launch heart_tracking_bringup
compare_controllers.launch.py controller:=mpc_controller`` writes ``runs/launch/<controller>``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration


def _include(context, *args, **kwargs):
    controller = LaunchConfiguration('controller').perform(context)
    tracking = os.path.join(
        get_package_share_directory('heart_tracking_bringup'), 'launch', 'tracking.launch.py'
    )
    return [
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(tracking),
            launch_arguments={
                'controller': controller,
                'bag': LaunchConfiguration('bag').perform(context),
                'bag_out': os.path.join('runs', 'launch', controller),
            }.items(),
        )
    ]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            DeclareLaunchArgument('controller', default_value='output_regulator'),
            DeclareLaunchArgument('bag', default_value='bags/benchmark_heart'),
            OpaqueFunction(function=_include),
        ]
    )
