"""GENERATED from archimede_bringup.stack (python -m archimede_bringup.launch_files): do not edit.

The `rover` profile for ros2 launch; the same processes and parameters as `./archimede up rover`.
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    driver = Node(
        package="archimede_driver", executable="driver_node", name="driver", output="screen",
        parameters=[{
            "port": "/dev/ttyACM0",
            "rate_hz": 100.0,
            "hardware_error_policy": "reboot",
        }],
    )
    kinematics = Node(
        package="archimede_kinematics", executable="kinematics_node", name="kinematics", output="screen",
        parameters=[{
            "mode": "GENERAL_ACKERMANN",
            "rate_hz": 50.0,
        }],
    )
    robot_state = Node(
        package="archimede_bringup", executable="robot_state", name="robot_state", output="screen",
        parameters=[{
            "rate_hz": 30.0,
        }],
    )
    return LaunchDescription([driver, kinematics, robot_state])
