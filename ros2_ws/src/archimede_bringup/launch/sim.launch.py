"""The simulated rover behind a fake bus on a pseudo-terminal, the driver on it, and the kinematics.

Equivalent to `./archimede up sim` (a test compares this file with archimede_bringup.stack).
"""

import os

from launch import LaunchDescription
from launch.actions import ExecuteProcess, TimerAction
from launch.substitutions import PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix

SIM_PORT = f"/tmp/archimede-simbus-{os.getuid()}"


def generate_launch_description():
    sim = ExecuteProcess(
        name="sim",
        cmd=[
            PathJoinSubstitution([
                FindPackagePrefix("archimede_sim"), "lib", "archimede_sim", "sim_serve",
            ]),
            "--link", SIM_PORT,
        ],
        output="screen",
    )
    driver = Node(
        package="archimede_driver", executable="driver_node", name="driver", output="screen",
        parameters=[{"port": SIM_PORT, "rate_hz": 100.0, "hardware_error_policy": "reboot"}],
    )
    kinematics = Node(
        package="archimede_kinematics", executable="kinematics_node", name="kinematics", output="screen",
        parameters=[{"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, "cmd_timeout": 0.5}],
    )
    # The simulator settles the rover and builds its model before it creates the link.
    return LaunchDescription([sim, TimerAction(period=4.0, actions=[driver, kinematics])])
