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

DEFAULT_PROFILE = "fake"
