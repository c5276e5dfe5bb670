"""The rover's computer of a rover/operator pair: driver on the OpenCR, kinematics, link transforms.

Equivalent to `./archimede up rover` (a test compares this file with archimede_bringup.stack).
Set ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_STATIC_PEERS=<operator> before
`ros2 launch` (docs/operator.md).
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        Node(package="archimede_driver", executable="driver_node", name="driver", output="screen",
             parameters=[{"port": "/dev/ttyACM0", "rate_hz": 100.0, "hardware_error_policy": "reboot"}]),
        Node(package="archimede_kinematics", executable="kinematics_node", name="kinematics", output="screen",
             parameters=[{"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, "cmd_timeout": 0.5}]),
        Node(package="archimede_bringup", executable="robot_state", name="robot_state", output="screen",
             parameters=[{"rate_hz": 30.0}]),
    ])
