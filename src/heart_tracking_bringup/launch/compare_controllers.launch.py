"""One controller of a comparison with its own recorder output, from any directory:
``ros2 launch heart_tracking_bringup compare_controllers.launch.py controller:=mpc_controller``
writes ``compare_<date>-<time>/<controller>`` in the working directory (``out`` sets the parent).
Every controller one after the other, scored, is ``cardiac compare``. The other arguments are
tracking.launch.py's (``heart_tracking_bringup.graph.LAUNCH_ARGUMENTS``), passed through.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration

from heart_tracking_bringup import graph

PASSED = tuple(a for a in graph.LAUNCH_ARGUMENTS if a.name != 'bag_out')


def _include(context, *args, **kwargs):
    values = {a.name: LaunchConfiguration(a.name).perform(context) for a in PASSED}
    parent = LaunchConfiguration('out').perform(context) or str(graph.timestamped_dir('compare'))
    values['bag_out'] = os.path.join(os.path.abspath(parent), values['controller'])
    tracking = os.path.join(
        get_package_share_directory('heart_tracking_bringup'), 'launch', 'tracking.launch.py'
    )
    return [
        IncludeLaunchDescription(PythonLaunchDescriptionSource(tracking), launch_arguments=values.items())
    ]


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
                for a in PASSED
            ),
            DeclareLaunchArgument(
                'out',
                default_value='',
                description="parent of the <controller> bag; '' = a fresh compare_<YYYYmmdd-HHMMSS> "
                'in the working directory',
            ),
            OpaqueFunction(function=_include),
        ]
    )
