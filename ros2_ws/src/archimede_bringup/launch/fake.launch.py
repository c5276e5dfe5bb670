"""Fake OpenCR bus on a pseudo-terminal, the driver on it, and the kinematics.

Equivalent to `./archimede up fake` (a test compares this file with archimede_bringup.stack).
"""

import os

from launch import LaunchDescription
from launch.actions import ExecuteProcess, TimerAction
from launch.substitutions import PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix

FAKE_PORT = f"/tmp/archimede-fakebus-{os.getuid()}"  # per user: two users' stacks never share a link


def generate_launch_description():
    fakebus = ExecuteProcess(
        name="fakebus",
        cmd=[
            PathJoinSubstitution([
                FindPackagePrefix("archimede_driver"), "lib", "archimede_driver", "fakebus",
            ]),
            "--link", FAKE_PORT,
        ],
        output="screen",
    )
    driver = Node(
        package="archimede_driver", executable="driver_node", name="driver", output="screen",
        parameters=[{"port": FAKE_PORT, "rate_hz": 100.0, "hardware_error_policy": "reboot"}],
    )
    kinematics = Node(
        package="archimede_kinematics", executable="kinematics_node", name="kinematics", output="screen",
        parameters=[{"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, "cmd_timeout": 0.5}],
    )
    # The bus needs a moment to create its pseudo-terminal link before the driver opens it.
    return LaunchDescription([fakebus, TimerAction(period=1.0, actions=[driver, kinematics])])
