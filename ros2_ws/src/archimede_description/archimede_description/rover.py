"""The rover description as typed, validated, immutable data.

One file, `config/archimede.yaml`, holds every number about the rover; `load_rover()` is the
only way the stack reads it, so a bad value fails once, at start-up, naming its key.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from archimede_description.inputs import InputFileError, read_text
from archimede_description.names import WHEELS
from archimede_description.schema import DescriptionError, bounded, build, key_text

PACKAGE = "archimede_description"
ENV_OVERRIDE = "ARCHIMEDE_DESCRIPTION"
MAX_FILE_BYTES = 1024 * 1024  # the shipped file has a few kB; a larger one is not a rover description


def _require_wheels(key: str, mapping: dict) -> None:
    missing = [w for w in WHEELS if w not in mapping]
    extra = [w for w in mapping if w not in WHEELS]
    if missing:
        raise DescriptionError(f"{key}.{missing[0]}", f"missing (wheels are {list(WHEELS)})")
    if extra:
        raise DescriptionError(f"{key}.{key_text(extra[0])}", f"unknown wheel (wheels are {list(WHEELS)})")


@dataclass(frozen=True, kw_only=True)
class Inertia:
    """Inertia tensor about a body's centre of mass [kg m^2], body axes."""

    xx: float = bounded(gt=0.0)
    yy: float = bounded(gt=0.0)
    zz: float = bounded(gt=0.0)
    xy: float = 0.0
    xz: float = 0.0
    yz: float = 0.0

    def validate(self, key: str) -> None:
        # A physical inertia tensor obeys the triangle inequality on its principal moments.
        if self.xx + self.yy < self.zz or self.yy + self.zz < self.xx or self.xx + self.zz < self.yy:
            raise DescriptionError(key, "diagonal violates the triangle inequality")

    def matrix(self) -> tuple[tuple[float, float, float], ...]:
        return ((self.xx, self.xy, self.xz), (self.xy, self.yy, self.yz), (self.xz, self.yz, self.zz))


@dataclass(frozen=True, kw_only=True)
class Geometry:
    wheelbase: float = bounded(gt=0.0)
    track: float = bounded(gt=0.0)
    wheel_radius: float = bounded(gt=0.0)
    rolling_radius: float = bounded(gt=0.0)
    wheel_width: float = bounded(gt=0.0)

    def validate(self, key: str) -> None:
        if not 0.9 * self.wheel_radius <= self.rolling_radius <= self.wheel_radius:
            raise DescriptionError(f"{key}.rolling_radius",
                                   f"{self.rolling_radius} m must be within 10 % below the wheel radius "
                                   f"{self.wheel_radius} m (a loaded tyre rolls short)")


@dataclass(frozen=True, kw_only=True)
class Chassis:
    mass: float = bounded(gt=0.0)
    inertia: Inertia


@dataclass(frozen=True, kw_only=True)
class Bogie:
    mass: float = bounded(gt=0.0)
    inertia: Inertia
    arm_length: float = bounded(gt=0.0)
    inclination: float = bounded(ge=0.0, lt=math.pi / 2)
    offset_x: float = bounded(ge=0.0)
    cm_distance: float = 0.0
    hinge_length: float = bounded(ge=0.0)
    hinge_height: float = bounded(ge=0.0)


@dataclass(frozen=True, kw_only=True)
class Module:
    length: float = bounded(gt=0.0)
    mass: float = bounded(gt=0.0)
    com: tuple[float, float, float]
    inertia: Inertia


@dataclass(frozen=True, kw_only=True)
class Modules:
    module_1: Module
    module_2: Module


@dataclass(frozen=True, kw_only=True)
class Wheel:
    mass: float = bounded(gt=0.0)
    inertia: Inertia
    offset: tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class Preload:
    """Preload M0 [N m] of one S-structure joint and its measured 1-sigma uncertainty."""

    m0: float = bounded(gt=0.0)
    sigma: float = bounded(ge=0.0)


@dataclass(frozen=True, kw_only=True)
class LegPreload:
    tau_1: Preload
    tau_2: Preload


@dataclass(frozen=True, kw_only=True)
class SStructure:
    stiffness: float = bounded(ge=0.0)
    sharpness: float = bounded(gt=0.0)
    damping: float = bounded(ge=0.0)
    preload: dict[str, LegPreload]

    def validate(self, key: str) -> None:
        _require_wheels(f"{key}.preload", self.preload)


@dataclass(frozen=True, kw_only=True)
class Ground:
    stiffness: float = bounded(gt=0.0)
    damping: float = bounded(ge=0.0)
    exponent: float = bounded(ge=1.0, le=3.0)
    damping_depth: float = bounded(ge=0.0)
    gravity: float = bounded(ge=0.0)


@dataclass(frozen=True, kw_only=True)
class Friction:
    mu_static: float = bounded(ge=0.0)
    mu_kinetic: float = bounded(ge=0.0)
    v_static: float = bounded(gt=0.0)
    v_kinetic: float = bounded(gt=0.0)

    def validate(self, key: str) -> None:
        if self.mu_kinetic > self.mu_static:
            raise DescriptionError(f"{key}.mu_kinetic", "must not exceed mu_static")
        if self.v_kinetic <= self.v_static:
            raise DescriptionError(f"{key}.v_kinetic", "must be greater than v_static")


@dataclass(frozen=True, kw_only=True)
class WheelMotors:
    steer_id: int = bounded(ge=0, le=252)
    drive_id: int = bounded(ge=0, le=252)
    steer_direction: int = bounded(choices=(-1, 1))
    drive_direction: int = bounded(choices=(-1, 1))
    steer_offset: float = bounded(ge=-math.pi, le=math.pi)


@dataclass(frozen=True, kw_only=True)
class VelocityGains:
    """The velocity loop's gains in control-table units (XM430: 0..16383)."""

    p: int = bounded(ge=0, le=16383)
    i: int = bounded(ge=0, le=16383)


@dataclass(frozen=True, kw_only=True)
class MotorModel:
    """One motor model's envelope at the supply voltage, SI at the output shaft."""

    no_load_speed: float = bounded(gt=0.0)  # rad/s
    stall_torque: float = bounded(gt=0.0)  # N m
    stall_current: float = bounded(gt=0.0)  # A at stall torque


@dataclass(frozen=True, kw_only=True)
class MotorRole:
    model: str  # a key of Motors.models


ROLES = ("steer", "drive")


@dataclass(frozen=True, kw_only=True)
class Motors:
    steer: MotorRole
    drive: MotorRole
    models: dict[str, MotorModel]
    supply_voltage: float = bounded(gt=0.0)
    baudrate: int = bounded(gt=0, le=10_500_000)  # bit/s; the fastest Dynamixel bus of any model
    drive_velocity_gains: VelocityGains
    wheels: dict[str, WheelMotors]

    def validate(self, key: str) -> None:
        _require_wheels(f"{key}.wheels", self.wheels)
        for role in ROLES:
            name = getattr(self, role).model
            if name not in self.models:
                raise DescriptionError(f"{key}.{role}.model",
                                       f"{key_text(name)} is not one of {key}.models ({sorted(self.models)})")
        seen: dict[int, str] = {}
        for w in WHEELS:
            for role in ("steer_id", "drive_id"):
                motor_id = getattr(self.wheels[w], role)
                if motor_id in seen:
                    raise DescriptionError(f"{key}.wheels.{w}.{role}",
                                           f"ID {motor_id} already used by {seen[motor_id]}")
                seen[motor_id] = f"{key}.wheels.{w}.{role}"

    def ids(self) -> tuple[int, ...]:
        """Every motor ID, steer motors first, each group in WHEELS order."""
        return tuple(self.wheels[w].steer_id for w in WHEELS) + tuple(
            self.wheels[w].drive_id for w in WHEELS)

    def model_name(self, role: str) -> str:
        """The model of the `role` ("steer" or "drive") motors."""
        return getattr(self, role).model

    def model(self, role: str) -> MotorModel:
        """The envelope of the `role` ("steer" or "drive") motors."""
        return self.models[self.model_name(role)]

    def override_key(self, role: str, field: str) -> str:
        """The with_overrides key of `field` in the `role` motors' model (studies vary it by name)."""
        return f"motors.models.{self.model_name(role)}.{field}"

    def model_names(self) -> tuple[str, ...]:
        """Each motor's model, in ids() order (steer motors, then drive motors)."""
        return tuple(self.model_name(role) for role in ROLES for _ in WHEELS)


@dataclass(frozen=True, kw_only=True)
class SteerLimit:
    lower: float = bounded(ge=-math.pi, le=math.pi)
    upper: float = bounded(ge=-math.pi, le=math.pi)

    def validate(self, key: str) -> None:
        if not self.lower < self.upper:
            raise DescriptionError(f"{key}.lower", f"must be below upper ({self.upper})")

    def contains(self, angle: float, tol: float = 0.0) -> bool:
        return self.lower - tol <= angle <= self.upper + tol


@dataclass(frozen=True, kw_only=True)
class Steering:
    limits: dict[str, SteerLimit]
    max_rate: float = bounded(gt=0.0)
    max_wheel_rate: float = bounded(gt=0.0)
    max_wheel_acceleration: float = bounded(gt=0.0)

    def validate(self, key: str) -> None:
        _require_wheels(f"{key}.limits", self.limits)


@dataclass(frozen=True, kw_only=True)
class Rover:
    """The whole rover. Attribute paths mirror the YAML keys."""

    schema_version: int = bounded(choices=(1,))
    name: str = ""
    geometry: Geometry
    chassis: Chassis
    bogie: Bogie
    modules: Modules
    wheel: Wheel
    s_structure: SStructure
    ground: Ground
    friction: Friction
    motors: Motors
    steering: Steering
    source: str = ""

    def wheel_positions(self) -> dict[str, tuple[float, float]]:
        """Nominal wheel contact centres (x, y) in base_link [m], from wheelbase and track."""
        hx, hy = self.geometry.wheelbase / 2.0, self.geometry.track / 2.0
        return {"fl": (hx, hy), "fr": (hx, -hy), "rl": (-hx, hy), "rr": (-hx, -hy)}


def default_description_path() -> Path:
    """The rover file in use: $ARCHIMEDE_DESCRIPTION, else the installed share, else the source."""
    override = os.environ.get(ENV_OVERRIDE)
    if override:
        return Path(override)
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(PACKAGE)) / "config" / "archimede.yaml"
        if share.is_file():
            return share
    except (ImportError, LookupError, OSError, ValueError):
        pass
    return Path(__file__).resolve().parent.parent / "config" / "archimede.yaml"


_CACHE: dict[Path, tuple[float, Rover]] = {}


def load_rover(path: str | os.PathLike | None = None) -> Rover:
    """Load and validate a rover file (default: `default_description_path()`).

    Raises DescriptionError naming the key and the reason for any bad value, and for a file that
    is missing or is not YAML.
    """
    p = Path(path) if path is not None else default_description_path()
    try:
        stat = p.stat()
    except OSError as exc:
        raise DescriptionError("", f"cannot read rover description {p}: {exc.strerror}") from exc
    cached = _CACHE.get(p)
    if cached is not None and cached[0] == stat.st_mtime:
        return cached[1]
    try:
        data = yaml.safe_load(read_text(p, "rover description", MAX_FILE_BYTES))
    except InputFileError as exc:
        raise DescriptionError("", str(exc)) from None
    except yaml.YAMLError as exc:
        raise DescriptionError("", f"{p} is not valid YAML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise DescriptionError("", f"{p} is not a rover description: nested too deeply") from None
    except ValueError as exc:  # an integer past Python's digit limit for conversion
        raise DescriptionError("", f"{p} is not a rover description: {exc}") from None
    if not isinstance(data, dict):
        raise DescriptionError("", f"{p} must hold a mapping at the top level")
    data = dict(data)
    data["source"] = str(p)
    try:
        rover = build(Rover, data)
    except DescriptionError as exc:
        raise DescriptionError(exc.key, f"{exc.reason} (in {p})") from None
    _CACHE[p] = (stat.st_mtime, rover)
    return rover


def with_overrides(rover: Rover, overrides: dict[str, object]) -> Rover:
    """A copy of `rover` with dotted keys replaced, validated like the file itself.

    Studies (sweeps, fits) vary parameters by their description key, e.g.
    {"s_structure.damping": 0.2, "s_structure.preload.fl.tau_1.m0": 2.0}, so every varied number
    keeps its one name and its bounds.
    """
    import dataclasses

    data = as_plain(rover)
    for dotted, value in overrides.items():
        node = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise DescriptionError(key_text(dotted), "unknown key")
            node = node[part]
        if not isinstance(node, dict) or parts[-1] not in node:
            raise DescriptionError(key_text(dotted), "unknown key")
        node[parts[-1]] = value
    built = build(Rover, data)
    return dataclasses.replace(built, source=f"{rover.source} with {sorted(overrides)}")


def as_plain(obj: object) -> object:
    """The description (or any part of it) as plain dicts, lists and numbers, e.g. for JSON."""
    import dataclasses

    if dataclasses.is_dataclass(obj):
        return {f.name: as_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: as_plain(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return [as_plain(v) for v in obj]
    return obj


def rover_from_plain(data: object, source: str = "") -> Rover:
    """A description from its plain form (`as_plain`), validated like the file: the one a
    recording carries, say. A bad one is a DescriptionError naming the key."""
    import dataclasses

    if not isinstance(data, dict):
        raise DescriptionError("", f"{source or 'a rover description'} must be a mapping")
    plain = {k: v for k, v in data.items() if k != "source"}
    return dataclasses.replace(build(Rover, plain), source=source)


def digest(rover: Rover) -> str:
    """A short fingerprint of every number and name of the description (not where it came from):
    two runs with the same digest ran the same rover."""
    import hashlib
    import json

    plain = {k: v for k, v in as_plain(rover).items() if k != "source"}
    text = json.dumps(plain, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
