"""What the fidelity tool costs, and what its parts buy, each against a baseline measured in this run.

Run: scripts/run.sh python bench/bench_fidelity.py   (writes bench/results/fidelity.json, prints it)

  build        a cold model build (generated code compiled, then linked) against adding one new
               extension to a warm cache (its small file compiled and linked);
  overhead     the 1 s nominal drop with a zero-force extension compiled in, against without;
  slopes       the drop with module-hinge dry friction (0.2 N m, steep at 0.05 rad/s) whose slope
               reaches the stiff integrator's iteration matrix, against the same force without it;
  real drop    the whole `sim fidelity` diagnosis (archimede_fidelity) on the prototype's drop: runs,
               wall time, verdicts, what was fitted with its 95 % intervals, RMS and the paper's
               deflection and at-rest errors before and after; held out from the settling on; and
               with the release height held fixed (no set-up nuisances) as this run's baseline.
(The blind proof on concealed-effect recordings is bench_fidelity_blind.py.)
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import publish

from archimede_description import load_rover
from archimede_fidelity.candidates import select
from archimede_fidelity.diagnosis import run_diagnosis
from archimede_fidelity.recording import load_recording
from archimede_sim.model import runtime as model
from archimede_sim.model.extensions import Extension, module_joint_friction
from archimede_sim.studies.reference import default_reference
from archimede_sim.studies.scenarios import run_drop

RESULTS = Path(__file__).resolve().parent / "results" / "fidelity.json"
REPEATS = 5


def _timed(fn, repeats=REPEATS):
    walls, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - start)
    return statistics.median(walls), out


def bench_build() -> dict:
    previous = os.environ.get("ARCHIMEDE_CACHE")
    with tempfile.TemporaryDirectory() as cache:
        os.environ["ARCHIMEDE_CACHE"] = cache
        try:
            start = time.perf_counter()
            model.build_library(())
            cold = time.perf_counter() - start
            probe = Extension(name="bench_probe", body="    Q[0] += 0.0 * t;")
            start = time.perf_counter()
            model.build_library((probe,))
            extension = time.perf_counter() - start
        finally:
            if previous is None:
                os.environ.pop("ARCHIMEDE_CACHE")
            else:
                os.environ["ARCHIMEDE_CACHE"] = previous
    return {"cold_build_s": cold, "new_extension_build_s": extension, "ratio": extension / cold}


def bench_overhead() -> dict:
    zero = module_joint_friction(0.0)
    run_drop(extensions=(zero,))  # build and warm
    base, plain = _timed(lambda: run_drop())
    ext, with_zero = _timed(lambda: run_drop(extensions=(zero,)))
    same = float(np.max(np.abs(plain.channels["Bl_z"] - with_zero.channels["Bl_z"])))
    return {"drop_wall_s": base, "drop_with_zero_extension_wall_s": ext, "ratio": ext / base,
            "max_pin_difference_m": same}


def bench_slopes() -> dict:
    with_slope = module_joint_friction()
    without = Extension(name="friction_no_slope", parameters=dict(with_slope.parameters),
                        body=with_slope.body.replace("ADD_DQDU", "(void)"))
    values = {"torque": 0.2, "smoothing": 0.05}
    a = {f"module_joint_friction.{k}": v for k, v in values.items()}
    b = {f"friction_no_slope.{k}": v for k, v in values.items()}
    run_drop(extensions=(with_slope,), extension_values=a)
    run_drop(extensions=(without,), extension_values=b)
    w1, r1 = _timed(lambda: run_drop(extensions=(with_slope,), extension_values=a), 3)
    w0, r0 = _timed(lambda: run_drop(extensions=(without,), extension_values=b), 3)
    return {"with_slope_wall_s": w1, "without_slope_wall_s": w0, "speedup": w0 / w1,
            "with_slope_steps": r1.info["accepted_steps"] + r1.info["rejected_steps"],
            "without_slope_steps": r0.info["accepted_steps"] + r0.info["rejected_steps"],
            "max_pin_difference_m": float(np.max(np.abs(r1.channels["Bl_z"] - r0.channels["Bl_z"])))}


def bench_real(holdout: str | None = None, fit_set_up: bool = True) -> dict:
    rec = load_recording(default_reference())
    report = run_diagnosis(
        rec, select(None), rover=load_rover(), rounds=3, budget=30, holdout=holdout, fit_set_up=fit_set_up
    )
    report.pop("_comparisons")
    b, f = report["baseline"], report["final"]
    return {"runs": report["runs"], "wall_s": report["wall_s"],
            "runs_per_s": report["runs"] / report["wall_s"], "added": f["fitted"],
            "intervals": f["intervals"], "verdicts": [r["verdict"] for r in report["rounds"]],
            "verdict": report["verdict"], "alignment": report["alignment"], "noise_m": report["noise"],
            "free_fall": report["rounds"][0]["location"]["free_fall"] if report["rounds"] else None,
            "rms_before_m": b["rms"]["left_pin_z"], "rms_after_m": f["rms"]["left_pin_z"],
            "rms_ratio": f["rms"]["left_pin_z"] / b["rms"]["left_pin_z"],
            "deflection_error_before": b["indices"]["deflection_error"],
            "deflection_error_after": f["indices"]["deflection_error"],
            "at_rest_error_before": b["indices"]["at_rest_error"],
            "at_rest_error_after": f["indices"]["at_rest_error"], "holdout": holdout,
            "holdout_chi2_before": b["holdout_chi2"], "holdout_chi2_after": f["holdout_chi2"],
            "holdout_rms_before_m": b["holdout_rms"]["left_pin_z"],
            "holdout_rms_after_m": f["holdout_rms"]["left_pin_z"],
            "holdout_samples": f["holdout_samples"], "set_up_fitted": fit_set_up,
            "set_up": f.get("set_up")}


def main() -> None:
    figures = {"build": bench_build(), "overhead": bench_overhead(), "slopes": bench_slopes()}
    if default_reference() is not None:
        figures["real_drop"] = bench_real()
        # Fitted on the impact and rebound only: how well does it predict settling and rest?
        figures["real_drop_holdout_settling"] = bench_real("settling")
        # The baseline of this run: the release height held where the recording puts it (round 1)
        figures["real_drop_set_up_fixed"] = bench_real(fit_set_up=False)
    figures["load_average"] = os.getloadavg()
    publish(RESULTS, figures)


if __name__ == "__main__":
    main()
