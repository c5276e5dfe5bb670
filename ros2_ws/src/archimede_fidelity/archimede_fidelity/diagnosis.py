"""One diagnosis of a drop recording, end to end: set-up, (calibration,) rounds, report.

The run function is the simulator's drop (archimede_sim.scenarios.run_drop) from the recording's
own initial conditions: the scenario's, with the attitude the recording itself shows between its
release and its impact where it has pitch and roll channels (a measured set-up beats a nominal
one; a free body keeps its attitude in free fall). Both, with their intervals, are in the report.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from archimede_fidelity import compare as cmp
from archimede_fidelity import identify
from archimede_fidelity.candidates import Candidate
from archimede_fidelity.recording import Recording
from archimede_sim.extensions import Variant


def drop_runner(attitude: str, initial: dict[str, float], duration: float, solver: dict | None = None,
                base: Variant | None = None) -> identify.RunFunction:
    from archimede_sim.scenarios import run_drop

    under = base or Variant()

    def run(variant: Variant):
        v = under.plus(variant)
        r = run_drop(attitude, duration=duration, overrides=v.overrides or None, extensions=v.extensions,
                     extension_values=v.extension_values, initial=initial, **(solver or {}))
        return r.t, r.channels

    return run


def initial_conditions(rec: Recording, setting: cmp.Setting) -> dict[str, dict[str, float]]:
    """The release state the runs start from: the scenario's, with pitch and roll as recorded between
    release and impact where they are recorded (value, its sigma, and where it came from)."""
    values = rec.scenario.initial_values()
    out = {}
    for name, value in values.items():
        entry = {"value": value, "sigma": rec.scenario.tolerance(name) / 2, "source": "scenario"}
        if name in ("pitch", "roll") and name in rec.channels:
            frame = rec.frame
            m = (rec.t > setting.release + frame) & (rec.t < setting.impact - frame)
            if m.sum() >= 3:
                z = rec.channels[name][m]
                entry = {"value": float(np.mean(z)), "sigma": float(setting.sigma[name] / math.sqrt(m.sum())),
                         "source": f"recorded ({int(m.sum())} free-fall samples)"}
        out[name] = entry
    return out


def calibrate(rec: Recording, *, gravity: float, duration: float, overrides: Variant,
              solver: dict | None = None) -> dict:
    """What the model misses on a calibration recording (a drop of the same rig with nothing
    changed): the discrepancy to add to every run on the recording diagnosed, and the noise it
    brings with it."""
    setting = cmp.setting_for(rec, gravity=gravity, window_end=duration)
    init = initial_conditions(rec, setting)
    run = drop_runner(rec.scenario.attitude, {k: v["value"] for k, v in init.items()}, duration, solver, overrides)
    t, raw = run(Variant())
    comp = cmp.compare(setting, t, {n: raw[cmp.CHANNELS[n]] for n in setting.channels})
    return {"discrepancy": identify.discrepancy(comp), "sigma": dict(setting.sigma),
            "summary": {"source": rec.source, **comp.summary(), "initial": init}}


def run_diagnosis(rec: Recording, candidates: list[Candidate], *, rover, duration: float = 1.0,
                  rounds: int = 3, budget: int = 30, holdout: str | None = None,
                  calibration: Recording | None = None, overrides: dict | None = None,
                  solver: dict | None = None, progress: Callable[[str], None] | None = None) -> dict:
    """The whole diagnosis of `rec`; returns the report (plain data) with the comparisons kept
    under the private key "_comparisons" for plotting."""
    start = time.perf_counter()
    gravity = rover.ground.gravity
    base = Variant(overrides=dict(overrides or {}))
    extra, disc, cal_summary = None, None, None
    if calibration is not None:
        if progress:
            progress(f"calibrating on {calibration.source}")
        cal = calibrate(calibration, gravity=gravity, duration=duration, overrides=base, solver=solver)
        disc = {c: v for c, v in cal["discrepancy"].items() if c in rec.channels}
        extra = {c: cal["sigma"][c] for c in disc}
        cal_summary = cal["summary"]
    setting = cmp.setting_for(rec, gravity=gravity, window_end=duration, holdout=holdout, extra_sigma=extra,
                              discrepancy=disc)
    init = initial_conditions(rec, setting)
    run = drop_runner(rec.scenario.attitude, {k: v["value"] for k, v in init.items()}, duration, solver, base)
    evaluator = identify.Evaluator(run, rover, setting)
    baseline, done, closing = identify.improve(evaluator, candidates, rounds=rounds, budget=budget,
                                               progress=progress)
    final, fitted = identify.outcome(baseline, done)
    model = evaluator.base.as_dict()
    first = next((r for r in done if r.adopted), None)
    return {
        "settings": {"recording": rec.source, "scenario": rec.scenario.source, "channels": setting.channels,
                     "attitude": rec.scenario.attitude, "window_end": duration,
                     "candidates": [c.name for c in candidates], "rounds": rounds, "budget": budget,
                     "holdout": holdout, "holdout_from": setting.holdout_from, "overrides": dict(overrides or {}),
                     "calibration": calibration.source if calibration is not None else None},
        "noise": setting.sigma, "alignment": setting.align, "initial": init, "calibration": cal_summary,
        "baseline": baseline.summary(),
        "rounds": [r.as_dict(baseline.chi2) for r in done],
        "verdict": closing,
        "named": first.fit.candidate if first else None,
        "tied": first.decision.get("tied", []) if first else [],
        "final": {**final.summary(), "fitted": fitted, "model": model,
                  "intervals": {r.fit.candidate: {k: list(v) for k, v in r.fit.intervals.items()}
                                for r in done if r.adopted},
                  "phases": final.phase_errors()},
        "runs": evaluator.runs, "wall_s": time.perf_counter() - start, "run_wall_s": evaluator.wall_s,
        "_comparisons": (baseline, [r.fit.comparison for r in done if r.adopted], [r.fit.candidate for r in done if r.adopted]),
    }
