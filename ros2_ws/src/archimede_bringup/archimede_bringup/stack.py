"""What `archimede up` starts: the stack's processes per profile, as plain data.

This is the one launch description. `launch/archimede.launch.py` says the same for users with a
full ROS 2 install (ros2 launch), and a test keeps the two equivalent.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

FAKE_PORT = f"/tmp/archimede-fakebus-{os.getuid()}"
# Per user, and the sim apart from the fake, so a sim and a fake stack (or two users) can coexist.
SIM_PORT = f"/tmp/archimede-simbus-{os.getuid()}"
HARDWARE_PORT = "/dev/ttyACM0"


@dataclass(frozen=True)
class ProcessSpec:
    """One process: a ROS node (ros=True, gets --ros-args) or a plain program."""

    name: str
    package: str
    executable: str
    parameters: dict[str, object] = field(default_factory=dict)
    arguments: tuple[str, ...] = ()
    ros: bool = True
    # Seconds to wait after starting this process before starting the next (e.g. a bus to appear).
    settle_s: float = 0.0


def _kinematics() -> ProcessSpec:
    return ProcessSpec("kinematics", "archimede_kinematics", "kinematics_node",
                       {"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, "cmd_timeout": 0.5})


def _driver(port: str) -> ProcessSpec:
    return ProcessSpec("driver", "archimede_driver", "driver_node",
                       {"port": port, "rate_hz": 100.0, "hardware_error_policy": "reboot"})


PROFILES: dict[str, tuple[ProcessSpec, ...]] = {
    # Fake OpenCR bus on a pseudo-terminal, the real driver on it, and the kinematics.
    "fake": (
        ProcessSpec("fakebus", "archimede_driver", "fakebus", arguments=("--link", FAKE_PORT),
                    ros=False, settle_s=1.0),
        _driver(FAKE_PORT),
        _kinematics(),
    ),
    # The same driver and kinematics, the fake bus's motors moving the simulated rover (ground
    # truth on /ground_truth/odom and /imu). The link appears once the rover has settled, about
    # 2 s after start on an idle machine; a driver started before it retries until it is there.
    "sim": (
        ProcessSpec("sim", "archimede_sim", "sim_serve", arguments=("--link", SIM_PORT),
                    ros=False, settle_s=4.0),
        _driver(SIM_PORT),
        _kinematics(),
    ),
    # A real OpenCR in USB-to-Dynamixel passthrough on the serial port.
    "hardware": (
        _driver(HARDWARE_PORT),
        _kinematics(),
    ),
    # Kinematics alone: teleoperate and watch /wheel_commands and /odom without motors.
    "kinematics": (_kinematics(),),
}

# The live view: link transforms and plots from the joint states (robot_state), and every topic
# served to Foxglove over a WebSocket (view). `archimede up PROFILE --view` adds both.
VIEW_PORT = 8765


def _robot_state() -> ProcessSpec:
    return ProcessSpec("robot_state", "archimede_bringup", "robot_state", {"rate_hz": 30.0})


def _view(address: str = "127.0.0.1") -> ProcessSpec:
    return ProcessSpec("view", "archimede_bringup", "view", {"address": address, "port": VIEW_PORT})


VIEW: tuple[ProcessSpec, ...] = (_robot_state(), _view())

# Two machines (docs/operator.md): the rover's computer runs what touches the motors and the
# link transforms; the operator's machine serves the view (teleop runs there in a terminal).
PROFILES["rover"] = (_driver(HARDWARE_PORT), _kinematics(), _robot_state())
PROFILES["operator"] = (_view(),)
# Which profiles are one host of a pair: `up` says so when it is started without --peer.
HOST_ROLES = {"rover": "operator", "operator": "rover"}

DEFAULT_PROFILE = "fake"
