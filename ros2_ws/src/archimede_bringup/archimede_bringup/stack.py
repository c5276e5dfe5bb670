"""What `archimede up` starts: the stack's processes per profile, as plain data.

This is the one launch description. The launch files in launch/ are generated from it
(`python -m archimede_bringup.launch_files`) for users with a full ROS 2 install, and a test
keeps them equal to it.

Each bus profile serves its bus on a link of its own launch (`LINK`, filled in by the launcher),
so two stacks on one machine never share or steal a pseudo-terminal. In simulation every node runs
on the simulator's /clock (use_sim_time): when the physics cannot keep real time the whole stack
runs slower, instead of the bus answering late.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from archimede_driver.scheduling import RESPONDER_PRIORITY
from archimede_sim.plant.engine import LOCKSTEP_S

LINK = "{link}"  # the bus's pseudo-terminal link: a path of the launch's own (launcher.bus_link)
HARDWARE_PORT = "/dev/ttyACM0"
BUS_READY = " -> /dev/"  # what a bus program prints once its link exists ("... on LINK -> /dev/pts/N")


@dataclass(frozen=True)
class ProcessSpec:
    """One process: a ROS node (ros=True, `parameters` as --ros-args) or a program (`options` as
    --name value; True is a bare flag, False leaves it out)."""

    name: str
    package: str
    executable: str
    parameters: dict[str, object] = field(default_factory=dict)
    options: dict[str, object] = field(default_factory=dict)
    ros: bool = True
    ros_arguments: tuple[str, ...] = ()  # more --ros-args, e.g. ("--enclave", "/archimede/driver")
    # The next process starts once this one printed `ready` (waiting at most settle_s seconds),
    # or after settle_s seconds when ready is empty.
    settle_s: float = 0.0
    ready: str = ""


def _kinematics(**extra) -> ProcessSpec:
    return ProcessSpec("kinematics", "archimede_kinematics", "kinematics_node",
                       {"mode": "GENERAL_ACKERMANN", "rate_hz": 50.0, **extra})


def _driver(port: str, **extra) -> ProcessSpec:
    return ProcessSpec("driver", "archimede_driver", "driver_node",
                       {"port": port, "rate_hz": 100.0, "hardware_error_policy": "reboot", **extra})


PROFILES: dict[str, tuple[ProcessSpec, ...]] = {
    # Fake OpenCR bus on a pseudo-terminal, the real driver on it, and the kinematics.
    "fake": (
        ProcessSpec("fakebus", "archimede_driver", "fakebus",
                    options={"link": LINK, "priority": RESPONDER_PRIORITY}, ros=False, settle_s=30.0,
                    ready=BUS_READY),
        _driver(LINK),
        _kinematics(),
    ),
    # The same driver and kinematics, the fake bus's motors moving the simulated rover (ground
    # truth on /ground_truth/*, /imu), everything on the simulator's /clock. The link appears once
    # the rover has settled, about 2 s after start on an idle machine.
    "sim": (
        ProcessSpec("sim", "archimede_sim", "sim_serve",
                    options={"link": LINK, "terrain": "flat", "x": 0.0, "y": 0.0, "lockstep": LOCKSTEP_S,
                             "model": "", "priority": RESPONDER_PRIORITY},
                    ros=False, settle_s=90.0, ready=BUS_READY),
        _driver(LINK, use_sim_time=True),
        _kinematics(use_sim_time=True),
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
