"""GENERATED from archimede_bringup.stack (python -m archimede_bringup.launch_files): do not edit.

The `operator` profile for ros2 launch; the same processes and parameters as `./archimede up operator`.
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    view = Node(
        package="archimede_bringup", executable="view", name="view", output="screen",
        parameters=[{
            "address": "127.0.0.1",
            "port": 8765,
        }],
    )
    return LaunchDescription([view])
