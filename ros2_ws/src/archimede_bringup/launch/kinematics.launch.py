"""GENERATED from archimede_bringup.stack (python -m archimede_bringup.launch_files): do not edit.

The `kinematics` profile for ros2 launch; the same processes and parameters as `./archimede up kinematics`.
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    kinematics = Node(
        package="archimede_kinematics", executable="kinematics_node", name="kinematics", output="screen",
        parameters=[{
            "mode": "GENERAL_ACKERMANN",
            "rate_hz": 50.0,
        }],
    )
    return LaunchDescription([kinematics])
