"""The operator's machine of a rover/operator pair: the live view served to Foxglove.

Equivalent to `./archimede up operator` (a test compares this file with archimede_bringup.stack).
Drive with `./archimede teleop` in a terminal. With a full ROS install, foxglove_bridge serves
the same topics; this node needs only the foxglove-sdk Python package.
"""

from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        Node(package="archimede_bringup", executable="view", name="view", output="screen",
             parameters=[{"address": "127.0.0.1", "port": 8765}]),
    ])
