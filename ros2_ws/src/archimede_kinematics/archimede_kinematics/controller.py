"""The drive loop without ROS: commands in, one set of wheel set-points per control period out.

Holds what the node must remember between periods (mode, last command and its time, steering
set-points) so that the node only converts messages and calls `command`, `request_mode` and
`tick`. Time is passed in, never read, so tests drive it with any clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from archimede_kinematics.ik import InverseKinematics, Limit, Solution
from archimede_kinematics.model import KinematicModel, Twist
from archimede_kinematics.modes import Mode
from archimede_kinematics.steering import SteerBeforeDrive


class CommandError(ValueError):
    """A command that was rejected; `field` names the offending field."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


@dataclass(frozen=True)
class ControllerConfig:
    # s without a command before the wheels stop: with the wheels' braking (0.15 s) the rover stops
    # within 0.5 s of its last command; teleop sends at 10-20 Hz
    cmd_timeout: float = 0.25
    hold_angle: float = 0.35  # rad of steering error that holds the wheels (steer-before-drive)
    mode_change_speed: float = 0.01  # m/s: a mode change is refused above this speed...
    mode_change_ramp: float = 0.0  # ...unless this is > 0: then the motion ramps to zero over it [s]
    command_range: float = 10.0  # a command beyond this many times the top speed is a units mistake

    def validate(self) -> None:
        for name in ("cmd_timeout", "hold_angle", "mode_change_speed", "command_range"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if not (math.isfinite(self.mode_change_ramp) and self.mode_change_ramp >= 0.0):
            raise ValueError(f"mode_change_ramp must be >= 0, got {self.mode_change_ramp}")


def check_twist(twist: Twist, model: KinematicModel, command_range: float) -> None:
    """Raise CommandError naming the first field that is not finite or is out of range."""
    linear_max = command_range * model.top_speed
    angular_max = linear_max / model.length_scale
    for name, value, bound, unit in (("linear.x", twist.vx, linear_max, "m/s"),
                                     ("linear.y", twist.vy, linear_max, "m/s"),
                                     ("angular.z", twist.wz, angular_max, "rad/s")):
        if not math.isfinite(value):
            raise CommandError(name, f"{value} is not a finite number")
        if abs(value) > bound:
            raise CommandError(name, f"{value} {unit} is out of range (|value| <= {bound:.3f} {unit})")


@dataclass(frozen=True)
class ControlOutput:
    mode: Mode
    steer: tuple[float, ...]
    rate: tuple[float, ...]
    realised: Twist  # the twist the sent set-points produce (after steer-before-drive)
    solution: Solution  # the solver's target for this period
    feasible: bool
    modified: bool
    limiting_wheel: str | None
    limit: Limit
    reason: str


class DriveController:
    def __init__(self, model: KinematicModel, mode: Mode = Mode.GENERAL_ACKERMANN,
                 config: ControllerConfig | None = None):
        self.config = config or ControllerConfig()
        self.config.validate()
        self.model = model
        self.ik = InverseKinematics(model)
        self.steering = SteerBeforeDrive(model, self.config.hold_angle)
        self.mode = Mode(mode)
        self._twist = Twist()
        self._stamp: float | None = None  # time of the last accepted command
        self._note = ""  # why the current command is a stop (rejection), until the next command
        self._last_tick: float | None = None
        self._speed = 0.0  # of the last output, for mode changes
        self._pending: tuple[Mode, float] | None = None  # mode change being ramped: (mode, start)

    def command(self, twist: Twist, now: float) -> None:
        """Accept a twist for the current mode; a bad one stops the rover and raises CommandError."""
        try:
            check_twist(twist, self.model, self.config.command_range)
        except CommandError as exc:
            self._twist, self._stamp = Twist(), now
            self._note = f"rejected command: {exc}; stopped"
            raise
        self._twist, self._stamp, self._note = twist, now, ""

    def drive_command(self, mode: int, twist: Twist, now: float) -> None:
        """A twist with the mode it is meant for: changes mode first (same rules as the service)."""
        try:
            wanted = Mode(mode)
        except ValueError:
            self._twist, self._stamp = Twist(), now
            self._note = f"rejected command: mode: {mode} is not a driving mode; stopped"
            raise CommandError("mode", f"{mode} is not a driving mode") from None
        if wanted != self.mode and (self._pending is None or self._pending[0] != wanted):
            ok, message = self.request_mode(wanted, now)
            if not ok:
                self._twist, self._stamp = Twist(), now
                self._note = f"rejected command: {message}; stopped"
                raise CommandError("mode", message)
        self.command(twist, now)

    def request_mode(self, mode: Mode | int, now: float) -> tuple[bool, str]:
        try:
            mode = Mode(mode)
        except ValueError:
            return False, f"{mode} is not a driving mode"
        if mode == self.mode:
            self._pending = None
            return True, f"already in {mode.name}"
        if self._speed <= self.config.mode_change_speed:
            old, self.mode, self._pending = self.mode, mode, None
            return True, f"{old.name} -> {mode.name}"
        if self.config.mode_change_ramp > 0.0:
            self._pending = (mode, now)
            return True, (f"moving at {self._speed:.3f} m/s: ramping to a stop over "
                          f"{self.config.mode_change_ramp:.2f} s, then {mode.name}")
        return False, (f"refused: moving at {self._speed:.3f} m/s, above mode_change_speed "
                       f"{self.config.mode_change_speed:.3f} m/s; stop first")

    def tick(self, now: float) -> ControlOutput:
        """Set-points for the control period ending at `now`."""
        dt = 0.0 if self._last_tick is None else max(0.0, now - self._last_tick)
        self._last_tick = now
        twist, notes = self._twist, [self._note] if self._note else []
        if self._stamp is None or now - self._stamp > self.config.cmd_timeout:
            if self._stamp is not None:
                notes.append(f"no command for {now - self._stamp:.2f} s (timeout "
                             f"{self.config.cmd_timeout:.2f} s): stopped, steering held")
            twist = Twist()
        if self._pending is not None:
            mode, start = self._pending
            left = 1.0 - (now - start) / self.config.mode_change_ramp
            if left <= 0.0 or self._speed <= self.config.mode_change_speed:
                self.mode, self._pending = mode, None
                notes.append(f"switched to {mode.name} after ramping down")
            else:
                twist = Twist(twist.vx * left, twist.vy * left, twist.wz * left)
                notes.append(f"ramping down for {mode.name}")
        solution = self.ik.solve(self.mode, twist, hold=self.steering.steer)
        step = self.steering.step(solution.steer, solution.rate, dt)
        f = step.drive_factor
        realised = Twist(solution.realised.vx * f, solution.realised.vy * f, solution.realised.wz * f)
        self._speed = math.hypot(realised.vx, realised.vy) + abs(realised.wz) * self.model.length_scale
        limit, limiting, modified = solution.limit, solution.limiting_wheel, solution.modified
        if f < 1.0:
            notes.append(f"steering {step.remaining:.3f} rad from its target: wheel rates x{f:.3f}")
            modified = modified or any(r != 0.0 for r in solution.rate)
            if limit == Limit.NONE:
                limit = Limit.STEER_RATE
        if solution.reason:
            notes.insert(0, solution.reason)
        return ControlOutput(self.mode, step.steer, step.rate, realised, solution, solution.feasible,
                             modified, limiting, limit, "; ".join(notes))
