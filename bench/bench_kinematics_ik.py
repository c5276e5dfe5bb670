"""Inverse-kinematics solves per second in the core, against an unconstrained baseline.

Baseline: the textbook per-wheel IK (atan2 and hypot of each wheel's velocity, no limits, no
ICR projection), timed in the same run, so the figure reads as "what the limit handling costs".
Commands are drawn at random in every mode; infeasible ones (needing the ICR projection) are
timed separately because they take the slow path.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
from _results import publish

from archimede_kinematics.ik import InverseKinematics, Limit
from archimede_kinematics.model import Twist, default_model
from archimede_kinematics.modes import Mode

RESULTS = Path(__file__).resolve().parent / "results" / "bench_kinematics_ik.json"
N = 4000


def _baseline(model, twists):
    out = []
    for t in twists:
        wheels = []
        for i in range(4):
            ux, uy = model.wheel_velocity(i, t.vx, t.vy, t.wz)
            wheels.append((math.atan2(uy, ux), math.hypot(ux, uy) / model.radius))
        out.append(wheels)
    return out


def _rate(fn, *args) -> float:
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> dict:
    model = default_model()
    ik = InverseKinematics(model)
    rng = np.random.default_rng(1)
    twists = [Twist(*map(float, v)) for v in rng.uniform(-0.4, 0.4, size=(N, 3))]
    base_s = _rate(_baseline, model, twists)
    results = {"commands_per_mode": N, "baseline_solves_per_s": N / base_s, "modes": {}}
    for mode in Mode:
        sols = [ik.solve(mode, t) for t in twists]
        steer_bound = [s.limit in (Limit.STEER_LOWER, Limit.STEER_UPPER) for s in sols]
        feasible = [t for t, bound in zip(twists, steer_bound, strict=True) if not bound]
        projected = [t for t, bound in zip(twists, steer_bound, strict=True) if bound]
        entry = {"share_projected": len(projected) / N}
        all_s = _rate(lambda ts, m=mode: [ik.solve(m, t) for t in ts], twists)
        entry["solves_per_s"] = N / all_s
        entry["slowdown_vs_baseline"] = all_s / base_s
        for name, subset in (("direct", feasible), ("projected", projected)):
            if subset:
                s = _rate(lambda ts, m=mode: [ik.solve(m, t) for t in ts], subset)
                entry[f"{name}_solves_per_s"] = len(subset) / s
        results["modes"][mode.name] = entry
    publish(RESULTS, results)
    return results


if __name__ == "__main__":
    main()
