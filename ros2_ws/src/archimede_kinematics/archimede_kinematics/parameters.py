"""The kinematics node's parameters (see `archimede_description.parameters`). Only `mode` changes at
run time; the rest are read at start-up and a change is refused, never silently ignored."""

from __future__ import annotations

from archimede_description.parameters import Param, ParameterTable
from archimede_kinematics.controller import ControllerConfig
from archimede_kinematics.modes import Mode

KINEMATICS_PARAMETERS = ParameterTable("kinematics", (
    Param("mode", str, Mode.GENERAL_ACKERMANN.name, f"driving mode, one of {[m.name for m in Mode]} "
          "(also ~/set_mode)", read_only=False),
    Param("rate_hz", float, 50.0, "wheel commands per second", bounds=(1.0, 1000.0)),
    Param("publish_tf", bool, True, "publish odom -> base_link on /tf"),
    Param("use_stamped", bool, False, "/cmd_vel is geometry_msgs/TwistStamped"),
    Param("description", str, "", "rover description file (default: the installed one)"),
    Param("cmd_timeout", float, ControllerConfig.cmd_timeout,
          "seconds without a command before the rover stops", bounds=(0.01, 10.0)),
    Param("steer_hold_angle", float, ControllerConfig.hold_angle,
          "steering error [rad] that holds the wheels until the steering arrives", bounds=(1e-3, 3.2)),
    Param("mode_change_speed", float, ControllerConfig.mode_change_speed,
          "speed [m/s] above which a mode change is refused", bounds=(1e-6, 10.0)),
    Param("mode_change_ramp", float, ControllerConfig.mode_change_ramp,
          "seconds over which motion ramps to zero for a mode change at speed (0: refuse it)",
          bounds=(0.0, 10.0)),
    Param("command_range", float, ControllerConfig.command_range,
          "a command beyond this many times the top speed is a units mistake", bounds=(1.0, 1000.0)),
    Param("odom_velocity_std", float, 0.005, "the smallest wheel-velocity noise assumed [m/s]",
          bounds=(1e-6, 1.0)),
))
