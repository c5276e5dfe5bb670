"""The numbers the kinematics needs, taken once from the rover description.

Kept as plain tuples in WHEELS order so the solver's inner loops touch no dicts or dataclasses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from archimede_description import WHEELS


@dataclass(frozen=True)
class Twist:
    """Body twist of base_link (REP 103): vx, vy [m/s], wz [rad/s]."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.vx, self.vy, self.wz)


@dataclass(frozen=True)
class KinematicModel:
    wheels: tuple[str, ...]
    positions: tuple[tuple[float, float], ...]  # wheel contact centres (x, y) in base_link [m]
    radius: float  # the wheel's rolling radius [m]: ground travelled per radian of wheel turn
    lower: tuple[float, ...]  # steering end-stops [rad], positive = wheel turned left
    upper: tuple[float, ...]
    max_steer_rate: float  # [rad/s]
    max_wheel_rate: float  # [rad/s]
    half_wheelbase: float
    half_track: float

    @property
    def length_scale(self) -> float:
        """Distance from base_link to the farthest wheel: weighs wz against vx, vy in one metric."""
        return max(math.hypot(x, y) for x, y in self.positions)

    @property
    def top_speed(self) -> float:
        """Ground speed of a wheel at the drive motors' rate limit [m/s]."""
        return self.max_wheel_rate * self.radius

    def wheel_velocity(self, i: int, vx: float, vy: float, wz: float) -> tuple[float, float]:
        """Velocity of wheel i's contact centre for a body twist (rigid body, base_link axes)."""
        x, y = self.positions[i]
        return vx - wz * y, vy + wz * x

    def hold_angle(self, i: int, angle: float) -> float:
        """`angle` moved inside wheel i's end-stops (a held steering must be a legal set-point)."""
        return min(max(angle, self.lower[i]), self.upper[i])


def model_from_rover(rover) -> KinematicModel:
    """Build the model from an archimede_description Rover."""
    positions = rover.wheel_positions()
    limits = rover.steering.limits
    return KinematicModel(
        wheels=WHEELS,
        positions=tuple(positions[w] for w in WHEELS),
        radius=rover.geometry.rolling_radius,
        lower=tuple(limits[w].lower for w in WHEELS),
        upper=tuple(limits[w].upper for w in WHEELS),
        max_steer_rate=rover.steering.max_rate,
        max_wheel_rate=rover.steering.max_wheel_rate,
        half_wheelbase=rover.geometry.wheelbase / 2.0,
        half_track=rover.geometry.track / 2.0,
    )


def default_model() -> KinematicModel:
    from archimede_description import load_rover

    return model_from_rover(load_rover())
