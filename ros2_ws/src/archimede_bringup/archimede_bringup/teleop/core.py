"""Teleoperation without ROS: keys and joystick samples in, the command to publish now out.

Dead-man by design, for both inputs. A terminal sends no key-release, only the keyboard's
autorepeat while a key is held; so a motion key drives for `hold` seconds after its last repeat
and then a short burst of zero twists is sent and publishing stops (the kinematics' command
timeout stops the rover too if this process dies). A joystick moves the rover only while its
dead-man button is held in a sample younger than `joy_timeout`: the timeout is checked on
every tick, not only when a sample arrives (the authors' joystick node checked it in the Joy
callback, so a joystick that went silent kept the last speed).

Key layout as teleop_twist_keyboard (u i o / j k l / m , . ; shift strafes; q/z w/x e/c scale
the speeds by 10 %), plus the arrow keys, a digit per driving mode and space or k to stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from archimede_kinematics.modes import Mode

ZERO_REPEATS = 3  # zero twists sent when motion ends (one may be lost on a busy link)
SPEED_STEP = 1.1  # factor of one speed key press

# key -> (vx, vy, wz) directions
MOVES: dict[str, tuple[int, int, int]] = {
    "u": (1, 0, 1), "i": (1, 0, 0), "o": (1, 0, -1),
    "j": (0, 0, 1), "l": (0, 0, -1),
    "m": (-1, 0, -1), ",": (-1, 0, 0), ".": (-1, 0, 1),
    "U": (1, 1, 0), "I": (1, 0, 0), "O": (1, -1, 0),
    "J": (0, 1, 0), "L": (0, -1, 0),
    "M": (-1, 1, 0), "<": (-1, 0, 0), ">": (-1, -1, 0),
    "UP": (1, 0, 0), "DOWN": (-1, 0, 0), "LEFT": (0, 0, 1), "RIGHT": (0, 0, -1),
}
# key -> (linear factor, angular factor)
SPEEDS: dict[str, tuple[float, float]] = {
    "q": (SPEED_STEP, SPEED_STEP), "z": (1 / SPEED_STEP, 1 / SPEED_STEP),
    "w": (SPEED_STEP, 1.0), "x": (1 / SPEED_STEP, 1.0),
    "e": (1.0, SPEED_STEP), "c": (1.0, 1 / SPEED_STEP),
}
MODE_KEYS: dict[str, Mode] = {str(m.value + 1): m for m in Mode}
STOP_KEYS = frozenset({"k", " "})
ARROWS = {b"A": "UP", b"B": "DOWN", b"C": "RIGHT", b"D": "LEFT"}


def help_text(speeds: Speeds) -> str:
    modes = "  ".join(f"{k}={m.name}" for k, m in MODE_KEYS.items())
    return "\n".join([
        "Hold a key to drive (the rover stops when no key is held):",
        "   u    i    o        arrows: forward/back, turn",
        "   j    k    l        shift (U I O J L M < >): strafe in the modes that can",
        "   m    ,    .        space or k: stop",
        "q/z: all speeds +-10 %   w/x: linear only   e/c: angular only",
        f"modes: {modes}",
        f"speed {speeds.linear:.3f} m/s, turn {speeds.angular:.3f} rad/s; Ctrl-C quits",
    ])


def decode_keys(data: bytes) -> tuple[list[str], int]:
    """Keys in a chunk read from a terminal: printable ASCII, arrow escapes; returns (keys, ignored
    bytes) so escape sequences, control and non-ASCII bytes never act as a key."""
    keys: list[str] = []
    ignored = 0
    i = 0
    while i < len(data):
        b = data[i]
        if b == 0x1B:  # ESC [ X or ESC O X: an arrow or another key's escape sequence
            if i + 2 < len(data) and data[i + 1] in b"[O" and data[i + 2:i + 3] in ARROWS:
                keys.append(ARROWS[data[i + 2:i + 3]])
                i += 3
                continue
            j = i + 1
            if j < len(data) and data[j] in b"[O":
                j += 1
                while j < len(data) and not 0x40 <= data[j] <= 0x7E:
                    j += 1
                j += 1
            ignored += min(j, len(data)) - i
            i = min(j, len(data))
            continue
        if 0x20 <= b < 0x7F:
            keys.append(chr(b))
        else:
            ignored += 1
        i += 1
    return keys, ignored


@dataclass
class Speeds:
    """The speeds a full key press or a full stick deflection commands, within the rover's limits."""

    linear: float  # m/s
    angular: float  # rad/s
    max_linear: float
    max_angular: float

    def scale(self, linear: float, angular: float) -> str:
        """Apply a speed key's factors; the limit is said, never silently applied."""
        notes = []
        self.linear *= linear
        self.angular *= angular
        if self.linear > self.max_linear:
            self.linear = self.max_linear
            notes.append(f"linear at the rover's limit {self.max_linear:.3f} m/s")
        if self.angular > self.max_angular:
            self.angular = self.max_angular
            notes.append(f"angular at the rover's limit {self.max_angular:.3f} rad/s")
        text = f"speed {self.linear:.3f} m/s, turn {self.angular:.3f} rad/s"
        return text + (f" ({'; '.join(notes)})" if notes else "")


def rover_limits(rover) -> tuple[float, float]:
    """Top speed [m/s] (drive motors at their rate limit) and top turn rate [rad/s] (in place,
    every wheel at that speed on its circle about the centre)."""
    g = rover.geometry
    top = rover.steering.max_wheel_rate * g.wheel_radius
    return top, top / math.hypot(g.wheelbase / 2.0, g.track / 2.0)


def default_speeds(rover, linear: float | None = None, angular: float | None = None) -> Speeds:
    """Half the rover's limits unless given; a value above a limit is refused with the limit."""
    top, turn = rover_limits(rover)
    lin = top / 2.0 if linear is None else linear
    ang = turn / 2.0 if angular is None else angular
    if not 0.0 < lin <= top:
        raise ValueError(f"--speed must be in (0, {top:.3f}] m/s (the rover's top speed), got {lin!r}")
    if not 0.0 < ang <= turn:
        raise ValueError(f"--turn must be in (0, {turn:.3f}] rad/s (the rover's top turn rate), got {ang!r}")
    return Speeds(lin, ang, top, turn)


@dataclass
class Output:
    """What to publish this tick: a twist (vx, vy, wz) or nothing; a mode to ask for, if any."""

    twist: tuple[float, float, float] | None
    mode: Mode | None = None


class _Stopper:
    """Counts down the zero-twist burst after motion ends."""

    def __init__(self):
        self.left = 0

    def arm(self) -> None:
        self.left = ZERO_REPEATS

    def take(self) -> tuple[float, float, float] | None:
        if self.left > 0:
            self.left -= 1
            return (0.0, 0.0, 0.0)
        return None


class Keyboard:
    """Key presses to commands, with the hold window as dead-man."""

    def __init__(self, speeds: Speeds, hold: float):
        if not (math.isfinite(hold) and hold > 0.0):
            raise ValueError(f"hold must be a positive number of seconds, got {hold!r}")
        self.speeds, self.hold = speeds, hold
        self._direction: tuple[int, int, int] | None = None
        self._last = -math.inf
        self._stop = _Stopper()
        self.mode: Mode | None = None  # a mode key's request, taken by the node

    def key(self, key: str, now: float) -> str | None:
        """Take one key; returns a line to show the operator, if any."""
        if key in MOVES:
            self._direction, self._last = MOVES[key], now
            return None
        if key in STOP_KEYS:
            self._release()
            return "stop"
        if key in SPEEDS:
            return self.speeds.scale(*SPEEDS[key])
        if key in MODE_KEYS:
            self._release()
            self.mode = MODE_KEYS[key]
            return f"mode {self.mode.name} asked (stopping first)"
        return None

    def _release(self) -> None:
        if self._direction is not None:
            self._direction = None
        self._stop.arm()

    def active(self, now: float) -> bool:
        return self._direction is not None and now - self._last <= self.hold

    def output(self, now: float) -> tuple[float, float, float] | None:
        if self._direction is not None and not self.active(now):
            self._release()  # the key was let go: no repeat within the hold window
        if self._direction is not None:
            dx, dy, dz = self._direction
            s = self.speeds
            return (dx * s.linear, dy * s.linear, dz * s.angular)
        return self._stop.take()


@dataclass(frozen=True)
class JoyMap:
    """Which axes and buttons do what (sensor_msgs/Joy indices). Defaults: the authors' Logitech
    mapping (robot4ws-teleop-joystick): left stick x/y, right stick x turns; RB the dead-man;
    X symmetric, A car-like, B outer, Y inner Ackermann, LB lateral, LT general, RT parallel;
    they had no button for in-place rotation: here Back (8)."""

    axis_vx: int = 1
    axis_vy: int = 0
    axis_wz: int = 2
    deadman: int = 5
    modes: dict[int, Mode] = field(default_factory=lambda: {
        0: Mode.SYMMETRIC_ACKERMANN, 1: Mode.CAR_LIKE, 2: Mode.OUTER_ACKERMANN, 3: Mode.INNER_ACKERMANN,
        4: Mode.LATERAL, 6: Mode.GENERAL_ACKERMANN, 7: Mode.PARALLEL, 8: Mode.IN_PLACE})
    deadzone: float = 0.05  # |axis| below this reads as 0
    timeout: float = 0.5  # s: a sample older than this stops the rover

    def validate(self) -> None:
        indices = {"axis_vx": self.axis_vx, "axis_vy": self.axis_vy, "axis_wz": self.axis_wz,
                   "deadman": self.deadman, **{f"modes.{k}": k for k in self.modes}}
        for name, value in indices.items():
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 64:
                raise ValueError(f"joystick map {name}: must be an index 0..63, got {value!r}")
        if self.deadman in self.modes:
            raise ValueError(f"joystick map: button {self.deadman} is both the dead-man and a mode button")
        if not (math.isfinite(self.deadzone) and 0.0 <= self.deadzone < 1.0):
            raise ValueError(f"joystick map deadzone: must be in [0, 1), got {self.deadzone!r}")
        if not (math.isfinite(self.timeout) and self.timeout > 0.0):
            raise ValueError(f"joystick map timeout: must be a positive number of seconds, "
                             f"got {self.timeout!r}")


def joy_map_from_dict(data) -> JoyMap:
    """A JoyMap from a YAML mapping (keys as the fields; modes: {button: MODE_NAME})."""
    from archimede_kinematics.modes import parse_mode

    if not isinstance(data, dict):
        raise ValueError("joystick map: the file must hold a mapping")
    known = {"axis_vx", "axis_vy", "axis_wz", "deadman", "modes", "deadzone", "timeout"}
    unknown = sorted(str(k) for k in data if k not in known)
    if unknown:
        raise ValueError(f"joystick map: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")
    values = dict(data)
    if "modes" in values:
        if not isinstance(values["modes"], dict):
            raise ValueError("joystick map modes: must map button indices to mode names")
        values["modes"] = {k: parse_mode(v) for k, v in values["modes"].items()}
    for key in ("deadzone", "timeout"):
        if key in values and (isinstance(values[key], bool) or not isinstance(values[key], int | float)):
            raise ValueError(f"joystick map {key}: must be a number, got {values[key]!r}")
    joy = JoyMap(**values)
    joy.validate()
    return joy


class Joystick:
    """sensor_msgs/Joy samples to commands: the dead-man held, a fresh sample, axes scaled."""

    def __init__(self, speeds: Speeds, mapping: JoyMap):
        mapping.validate()
        self.speeds, self.map = speeds, mapping
        self._axes: tuple[float, float, float] | None = None  # while the dead-man is held
        self._last = -math.inf
        self._buttons: tuple[int, ...] = ()
        self._stop = _Stopper()
        self.mode: Mode | None = None
        self.warning: str | None = None

    def _axis(self, axes, index: int) -> float:
        value = float(axes[index])
        if not math.isfinite(value) or abs(value) > 1.0 + 1e-6:
            raise ValueError(f"axis {index} reads {value!r} (a joystick axis is within [-1, 1])")
        return 0.0 if abs(value) < self.map.deadzone else value

    def sample(self, axes, buttons, now: float) -> str | None:
        """Take one Joy sample; returns a line to show the operator, if any."""
        m = self.map
        need_axes = max(m.axis_vx, m.axis_vy, m.axis_wz) + 1
        need_buttons = m.deadman + 1
        if len(axes) < need_axes or len(buttons) < need_buttons:
            self._drop()
            return (f"joystick sample has {len(axes)} axes and {len(buttons)} buttons; the map needs "
                    f"{need_axes} and {need_buttons}: not moving")
        try:
            axes3 = (self._axis(axes, m.axis_vx), self._axis(axes, m.axis_vy), self._axis(axes, m.axis_wz))
        except ValueError as exc:
            self._drop()
            return f"joystick sample refused: {exc}; stopping"
        self._last = now
        pressed = tuple(int(b) for b in buttons)
        note = None
        for button, mode in m.modes.items():
            was = self._buttons[button] if button < len(self._buttons) else 0
            if button < len(pressed) and pressed[button] and not was:
                self.mode = mode
                note = f"mode {mode.name} asked (button {button}; stopping first)"
        self._buttons = pressed
        if pressed[m.deadman] and self.mode is None:
            self._axes = axes3
        else:
            self._drop()
        return note

    def _drop(self) -> None:
        if self._axes is not None:
            self._axes = None
            self._stop.arm()

    def active(self, now: float) -> bool:
        return self._axes is not None and now - self._last <= self.map.timeout

    def output(self, now: float) -> tuple[float, float, float] | None:
        if self._axes is not None and not self.active(now):
            self._drop()
            self.warning = f"no joystick sample for {self.map.timeout:g} s: stopped"
        if self._axes is not None:
            ax, ay, az = self._axes
            return (ax * self.speeds.linear, ay * self.speeds.linear, az * self.speeds.angular)
        return self._stop.take()


class Teleop:
    """Both inputs: a held joystick dead-man wins over the keyboard; a mode request stops the
    rover and is sent with zero twist until the kinematics reports the mode (or gives up)."""

    MODE_TRIES_S = 2.0  # s of asking before a mode change is reported as not taken

    def __init__(self, keyboard: Keyboard | None, joystick: Joystick | None):
        self.keyboard, self.joystick = keyboard, joystick
        self.pending: tuple[Mode, float] | None = None
        self.mode_in_force: Mode | None = None

    def status(self, mode: int) -> str | None:
        """The kinematics' mode in force (from /kinematics/status)."""
        try:
            self.mode_in_force = Mode(mode)
        except ValueError:
            return None
        if self.pending is not None and self.pending[0] == self.mode_in_force:
            self.pending = None
            return f"mode {self.mode_in_force.name} in force"
        return None

    def output(self, now: float) -> tuple[Output, str | None]:
        note = None
        for source in (self.keyboard, self.joystick):
            if source is not None and source.mode is not None:
                self.pending, source.mode = (source.mode, now), None
        if self.pending is not None:
            mode, since = self.pending
            if now - since > self.MODE_TRIES_S:
                self.pending = None
                held = self.mode_in_force.name if self.mode_in_force is not None else "unknown"
                note = f"mode {mode.name} not taken after {self.MODE_TRIES_S:g} s (in force: {held})"
            else:
                for source in (self.keyboard, self.joystick):
                    if source is not None:
                        source.output(now)  # let their dead-man clocks run
                return Output((0.0, 0.0, 0.0), mode), None
        joy = self.joystick.output(now) if self.joystick is not None else None
        keys = self.keyboard.output(now) if self.keyboard is not None else None
        if self.joystick is not None and self.joystick.active(now):
            return Output(joy), note
        return Output(keys if keys is not None else joy), note
