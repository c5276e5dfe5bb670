"""GENERATED from archimede_bringup.stack (python -m archimede_bringup.launch_files): do not edit.

The `fake` profile for ros2 launch; the same processes and parameters as `./archimede up fake`.
"""

import os

from launch import LaunchDescription
from launch.actions import ExecuteProcess, RegisterEventHandler
from launch.event_handlers import OnProcessIO
from launch.substitutions import PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix

# The bus's link: a path of this launch's own (per user and per launch): two stacks never share one.
LINK = os.environ.get("ARCHIMEDE_LINK") or os.path.join(
    os.environ.get("XDG_RUNTIME_DIR") or "/tmp", f"archimede-fakebus-{os.getuid()}-{os.getpid()}")


def generate_launch_description():
    fakebus = ExecuteProcess(
        name="fakebus",
        cmd=[
            PathJoinSubstitution([
                FindPackagePrefix("archimede_driver"), "lib", "archimede_driver", "fakebus",
            ]),
            "--link", LINK, "--priority", "60",
        ],
        output="screen",
    )
    driver = Node(
        package="archimede_driver", executable="driver_node", name="driver", output="screen",
        parameters=[{
            "port": LINK,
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
    fakebus_ready = OnProcessIO(
        target_action=fakebus,
        on_stdout=lambda event: [driver, kinematics] if " -> /dev/" in event.text.decode() else None,
    )
    return LaunchDescription([fakebus, RegisterEventHandler(fakebus_ready)])
