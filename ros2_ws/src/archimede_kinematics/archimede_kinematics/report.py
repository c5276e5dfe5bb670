"""A solution as the plain JSON object the command line prints (one schema for solve and batch)."""

from __future__ import annotations

from archimede_kinematics.ik import Solution
from archimede_kinematics.model import KinematicModel


def solution_json(model: KinematicModel, sol: Solution) -> dict:
    wheels = {
        w: {"steer": sol.steer[i], "rate": sol.rate[i], "x": x, "y": y}
        for i, (w, (x, y)) in enumerate(zip(model.wheels, model.positions, strict=True))
    }
    return {
        "mode": sol.mode.name,
        "wheels": wheels,
        "icr": None if sol.icr is None else [sol.icr[0], sol.icr[1]],
        "feasible": sol.feasible,
        "modified": sol.modified,
        "limiting_wheel": sol.limiting_wheel,
        "limit": sol.limit.name,
        "reason": sol.reason,
        "realised": {"vx": sol.realised.vx, "vy": sol.realised.vy, "wz": sol.realised.wz},
    }
