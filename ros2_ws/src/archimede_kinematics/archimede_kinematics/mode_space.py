"""Which body twists each driving mode can produce, as a linear map from the command.

Every mode is a linear subspace of twist space (vx, vy, wz): the mode reads some command fields
and derives the rest from the geometry (CAR_LIKE keeps the ICR on the rear axle line, so the
lateral velocity of base_link is half_wheelbase * wz). OUTER_ACKERMANN further keeps the ICR
outward of the wheels, a region bounded by two planes through the origin.
"""

from __future__ import annotations

from dataclasses import dataclass

from archimede_kinematics.model import KinematicModel
from archimede_kinematics.modes import Mode

FIELDS = ("linear.x", "linear.y", "angular.z")


@dataclass(frozen=True)
class ModeSpace:
    mode: Mode
    inputs: tuple[int, ...]  # indices into (vx, vy, wz) that the mode reads from the command
    columns: tuple[tuple[float, float, float], ...]  # twist produced by a unit value of each input
    # Planes n . t = 0 bounding an extra ICR region inside the subspace; only OUTER_ACKERMANN
    # has them, and `in_region` says which side is kept (|vx| >= half_track * |wz|).
    region_planes: tuple[tuple[float, float, float], ...] = ()

    def interpret(self, t: tuple[float, float, float]) -> tuple[tuple[float, float, float], list[str]]:
        """The twist this mode makes of a command, and the command fields it cannot realise.

        A field the mode derives is reported only when the command set it to something other
        than the derived value (a zero vy in CAR_LIKE is not a request the mode refuses).
        """
        out = [0.0, 0.0, 0.0]
        for idx, col in zip(self.inputs, self.columns, strict=True):
            for j in range(3):
                out[j] += col[j] * t[idx]
        # Relative, so that scaling a command never changes what is reported as dropped.
        scale = abs(t[0]) + abs(t[1]) + abs(t[2])
        dropped = [FIELDS[j] for j in range(3)
                   if j not in self.inputs and t[j] != 0.0 and abs(t[j] - out[j]) > 1e-9 * scale]
        return (out[0], out[1], out[2]), dropped

    def in_region(self, t: tuple[float, float, float], half_track: float, tol: float) -> bool:
        if not self.region_planes:
            return True
        return abs(t[0]) >= half_track * abs(t[2]) - tol


def mode_space(mode: Mode, model: KinematicModel) -> ModeSpace:
    a, h = model.half_wheelbase, model.half_track
    vx, vy, wz = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
    if mode == Mode.CAR_LIKE:
        return ModeSpace(mode, (0, 2), (vx, (0.0, a, 1.0)))
    if mode == Mode.OUTER_ACKERMANN:
        return ModeSpace(mode, (0, 2), (vx, (0.0, a, 1.0)), ((1.0, 0.0, -h), (1.0, 0.0, h)))
    if mode == Mode.INNER_ACKERMANN:
        return ModeSpace(mode, (0, 2), (vx, (0.0, -a, 1.0)))
    if mode == Mode.SYMMETRIC_ACKERMANN:
        return ModeSpace(mode, (0, 2), (vx, wz))
    if mode == Mode.GENERAL_ACKERMANN:
        return ModeSpace(mode, (0, 1, 2), (vx, vy, wz))
    if mode == Mode.PARALLEL:
        return ModeSpace(mode, (0, 1), (vx, vy))
    if mode == Mode.LATERAL:
        return ModeSpace(mode, (1,), (vy,))
    if mode == Mode.IN_PLACE:
        return ModeSpace(mode, (2,), (wz,))
    raise ValueError(f"no twist space for mode {mode!r}")
