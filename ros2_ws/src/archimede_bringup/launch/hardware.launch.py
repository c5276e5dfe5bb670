"""The driver on a real OpenCR (USB-to-Dynamixel passthrough) and the kinematics.

Equivalent to `./archimede up hardware` (a test compares this file with archimede_bringup.stack).
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        Node(
            package="archimede_driver", executable="driver_node", name="driver", output="screen",
            parameters=[{"port": "/dev/ttyACM0", "rate_hz": 100.0, "hardware_error_policy": "reboot"}],
        ),
        Node(
            package="archimede_kinematics", executable="kinematics_node", name="kinematics",
            output="screen",
            parameters=[{"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, "cmd_timeout": 0.5}],
        ),
    ])
