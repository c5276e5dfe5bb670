"""The kinematics alone: teleoperate and watch /wheel_commands and /odom without motors.

Equivalent to `./archimede up kinematics` (a test compares this file with archimede_bringup.stack).
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        Node(
            package="archimede_kinematics", executable="kinematics_node", name="kinematics",
            output="screen",
            parameters=[{"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, "cmd_timeout": 0.5}],
        ),
    ])
