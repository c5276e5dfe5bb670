"""Steer-before-drive: move the steering at the steer motors' rate and hold the wheels meanwhile.

The solver's set-points jump when the ICR jumps; steer motors cannot. This stage turns a target
solution into the set-points of one control period: every steer angle moves toward its target
along a straight line inside its end-stops (the interval is convex, so every intermediate
set-point is legal, and since targets are always inside the end-stops nothing can wind up), all
wheels arriving together, and the wheel rates are scaled by one common factor that falls to zero
while the steering is far from its target, so the four wheels keep one ICR.
"""

from __future__ import annotations

from dataclasses import dataclass

from archimede_kinematics.model import KinematicModel


@dataclass(frozen=True)
class SteerStep:
    steer: tuple[float, ...]
    rate: tuple[float, ...]
    drive_factor: float  # 1 when the steering has arrived, 0 while the wheels are held
    remaining: float  # largest steering error left after this step [rad]


class SteerBeforeDrive:
    """Stateful: remembers the steer set-points last sent."""

    def __init__(self, model: KinematicModel, hold_angle: float = 0.35,
                 initial: tuple[float, ...] | None = None):
        """hold_angle [rad]: a steering error at or above it holds the wheels; below it the wheel
        rates grow linearly to full speed at zero error."""
        if not hold_angle > 0.0:
            raise ValueError(f"hold_angle must be positive, got {hold_angle}")
        self.model = model
        self.hold_angle = hold_angle
        start = initial or (0.0,) * len(model.wheels)
        self.steer = tuple(model.hold_angle(i, a) for i, a in enumerate(start))

    def step(self, target_steer: tuple[float, ...], target_rate: tuple[float, ...], dt: float) -> SteerStep:
        if not dt >= 0.0:
            raise ValueError(f"dt must be non-negative, got {dt}")
        m = self.model
        target = tuple(m.hold_angle(i, a) for i, a in enumerate(target_steer))
        errors = [t - s for t, s in zip(target, self.steer, strict=True)]
        largest = max(abs(e) for e in errors)
        reach = m.max_steer_rate * dt
        fraction = 1.0 if largest <= reach else reach / largest
        if fraction >= 1.0:
            steer = target
        else:
            steer = tuple(m.hold_angle(i, s + fraction * e)
                          for i, (s, e) in enumerate(zip(self.steer, errors, strict=True)))
        remaining = largest * (1.0 - fraction)
        factor = max(0.0, 1.0 - remaining / self.hold_angle)
        self.steer = steer
        return SteerStep(steer, tuple(r * factor for r in target_rate), factor, remaining)
