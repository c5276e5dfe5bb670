"""One diagnosis of a drop recording, end to end: set-up, (calibration,) rounds, report.

Calibration (a lab's way when model and rig never agree exactly in form): one or more drops of
the same rig with nothing changed; what the model misses on them (their mean) is added to every
run on the recording diagnosed, and with two or more, how well one drop's discrepancy predicts
the other's sets the floor below which nothing can be called missing.

The run function is the simulator's drop (archimede_sim.studies.scenarios.run_drop) from the recording's
own initial conditions: the scenario's, with the attitude the recording itself shows between its
release and its impact where it has pitch and roll channels (a measured set-up beats a nominal
one; a free body keeps its attitude in free fall). Both, with their intervals, are in the report.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from archimede_fidelity import compare as cmp
from archimede_fidelity import identify, joint, nuisance
from archimede_fidelity.candidates import Candidate
from archimede_fidelity.reach import from_calibrations
from archimede_fidelity.recording import Recording
from archimede_sim.model.extensions import Variant


def drop_runner(
    attitude: str,
    initial: dict[str, float],
    duration: float,
    solver: dict | None = None,
    base: Variant | None = None,
) -> identify.RunFunction:
    from archimede_sim.studies.scenarios import run_drop

    under = base or Variant()

    def run(variant: Variant):
        v = under.plus(variant)
        r = run_drop(
            attitude,
            duration=duration,
            overrides=v.overrides or None,
            extensions=v.extensions,
            extension_values=v.extension_values,
            initial=initial,
            **(solver or {}),
        )
        return r.t, r.channels

    return run


def set_up_fit(
    attitude: str,
    initial: dict[str, dict],
    duration: float,
    solver: dict | None,
    base: Variant | None,
    channels: list[str],
) -> Callable[[Variant], tuple[cmp.Nuisance, ...]]:
    """The set-up's slopes of a variant (archimede_fidelity.nuisance), for identify.Evaluator and
    every comparison: runs of the same model from the release height and attitude either side."""

    def run_at(values: dict[str, float]) -> identify.RunFunction:
        return drop_runner(attitude, values, duration, solver, base)

    def slopes(variant: Variant) -> tuple[cmp.Nuisance, ...]:
        return nuisance.set_up_slopes(run_at, initial, variant, channels, duration)

    return slopes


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
                entry = {
                    "value": float(np.mean(z)),
                    "sigma": float(setting.sigma[name] / math.sqrt(m.sum())),
                    "source": f"recorded ({int(m.sum())} free-fall samples)",
                }
        out[name] = entry
    return out


def released(setting: cmp.Setting, cal: dict | None, initial: dict[str, dict]) -> cmp.Setting:
    """The setting with its calibrations' reach from where this recording was released (the
    spread beyond them, identify.spread_level); unchanged without two calibrations."""
    if not cal or cal.get("reach") is None:
        return setting
    return dataclasses.replace(setting, reach=cal["reach"].at(initial))


def calibrate(
    rec: Recording,
    *,
    gravity: float,
    duration: float,
    overrides: Variant,
    solver: dict | None = None,
    fit_set_up: bool = True,
) -> dict:
    """What the model misses on a calibration recording (a drop of the same rig with nothing
    changed): the discrepancy to add to every run on the recording diagnosed (with its own set-up
    fitted out), and the noise it brings with it."""
    setting = cmp.setting_for(rec, gravity=gravity, window_end=duration)
    init = initial_conditions(rec, setting)
    run = drop_runner(
        rec.scenario.attitude, {k: v["value"] for k, v in init.items()}, duration, solver, overrides
    )
    t, raw = run(Variant())
    slopes = (
        set_up_fit(rec.scenario.attitude, init, duration, solver, overrides, setting.channels)(Variant())
        if fit_set_up
        else ()
    )
    comp = cmp.compare(setting, t, {n: raw[cmp.CHANNELS[n]] for n in setting.channels}, slopes)
    return {
        "discrepancy": identify.discrepancy(comp),
        "sigma": dict(setting.sigma),
        "setting": setting,
        "run": (t, raw),
        "slopes": slopes,
        "summary": {"source": rec.source, **comp.summary(), "initial": init},
    }


def calibration(
    recordings: list[Recording],
    channels: list[str],
    *,
    gravity: float,
    duration: float,
    overrides: Variant,
    solver: dict | None = None,
    rover=None,
    fit_rounds: int = 0,
    calibrated: Variant | None = None,
    progress: Callable[[str], None] | None = None,
    fit_set_up: bool = True,
) -> dict:
    """The model calibrated on the first calibration recording (`fit_rounds` rounds of the
    catalog's description candidates: the numbers the model has, re-tuned to the rig; or the given
    `calibrated` variant), then the discrepancy that calibrated model leaves on every calibration
    recording (their mean, on a 1 ms grid of the simulation clock) and, with two or more, the
    repeatability floor: chi^2/N of each calibration predicted with another's discrepancy (the
    set-up spread and the model-form error that does not transfer from one drop to the next)."""
    fit_summary = None
    if calibrated is None:
        calibrated = Variant()
        if fit_rounds and rover is not None:
            from archimede_fidelity.candidates import CANDIDATES

            first = recordings[0]
            setting = cmp.setting_for(first, gravity=gravity, window_end=duration)
            init = initial_conditions(first, setting)
            run = drop_runner(
                first.scenario.attitude, {k: v["value"] for k, v in init.items()}, duration, solver, overrides
            )
            set_up = (
                set_up_fit(first.scenario.attitude, init, duration, solver, overrides, setting.channels)
                if fit_set_up
                else None
            )
            evaluator = identify.Evaluator(run, rover, setting, set_up)
            numbers = [c for c in CANDIDATES.values() if c.kind == "description"]
            _, done, closing = identify.improve(
                evaluator, numbers, rounds=fit_rounds, budget=15, progress=progress
            )
            calibrated = evaluator.base
            fit_summary = {
                "verdict": closing,
                "adopted": {r.fit.candidate: r.fit.values for r in done if r.adopted},
                "runs": evaluator.runs,
            }
    under = overrides.plus(calibrated)
    cals = [
        calibrate(
            r, gravity=gravity, duration=duration, overrides=under, solver=solver, fit_set_up=fit_set_up
        )
        for r in recordings
    ]
    common = [c for c in channels if all(c in k["discrepancy"] for k in cals)]
    grid = np.arange(0.0, duration + 1e-9, 1e-3)
    disc = {c: (grid, np.mean([np.interp(grid, *k["discrepancy"][c]) for k in cals], axis=0)) for c in common}
    sigma = {c: math.sqrt(sum(k["sigma"][c] ** 2 for k in cals)) / len(cals) for c in common}
    transfers = []
    for i, a in enumerate(cals):
        for j, b in enumerate(cals):
            if i == j:
                continue
            s = b["setting"]
            extra = {c: a["sigma"][c] for c in s.channels if c in a["discrepancy"]}
            other = cmp.setting_for(
                s.recording,
                gravity=gravity,
                window_end=duration,
                extra_sigma=extra,
                discrepancy={c: a["discrepancy"][c] for c in extra},
            )
            t, raw = b["run"]
            transfers.append(
                cmp.compare(other, t, {n: raw[cmp.CHANNELS[n]] for n in other.channels}, b["slopes"]).reduced
            )
    return {
        "discrepancy": disc,
        "sigma": sigma,
        "floor": max(transfers) if transfers else None,
        "reach": from_calibrations([k["summary"] for k in cals]),
        "summaries": [k["summary"] for k in cals],
        "transfers": transfers,
        "model": calibrated,
        "fit": fit_summary,
    }


def paper_indices(comp: cmp.Comparison) -> dict | None:
    """The paper's drop indices (eq. 10, 11, RMS; impact-aligned, the marker placed by the release
    heights) of a compared run's left pin, exactly as `archimede sim drop --reference` reports
    them, when the recording has the left pin (the paper's channel)."""
    from archimede_sim.studies import metrics

    rec = comp.setting.recording
    if "left_pin_z" not in rec.channels:
        return None
    z, g = comp.raw["Bl_z"], comp.setting.gravity
    t_ref, z_ref = rec.t, rec.channels["left_pin_z"]
    try:
        offset = metrics.marker_offset(comp.t_sim, z, t_ref, z_ref, g)
        return metrics.drop_indices(comp.t_sim, z, t_ref, z_ref, gravity=g, marker_offset=offset).as_dict()
    except ValueError:  # a recording too short for the paper's 1 s rest time, or without its release
        return None


def evaluate(
    rec: Recording,
    model: Variant,
    *,
    rover,
    duration: float = 1.0,
    calibrations: list[Recording] = (),
    calibrated: Variant | None = None,
    overrides: dict | None = None,
    fit_set_up: bool = True,
) -> dict:
    """How a fitted model (a report's final.model) predicts another recording it was not fitted on,
    against the model the diagnosis started from (`calibrated`, or the description)."""
    base = Variant(overrides=dict(overrides or {}))
    start = calibrated or Variant()
    disc, extra, floor, cal = None, None, None, None
    if calibrations:
        cal = calibration(
            list(calibrations),
            list(rec.channels),
            gravity=rover.ground.gravity,
            duration=duration,
            overrides=base,
            calibrated=start,
            fit_set_up=fit_set_up,
        )
        disc, extra, floor = cal["discrepancy"], cal["sigma"], cal["floor"]
    setting = cmp.setting_for(
        rec,
        gravity=rover.ground.gravity,
        window_end=duration,
        extra_sigma=extra,
        discrepancy=disc,
        floor=floor,
    )
    init = initial_conditions(rec, setting)
    setting = released(setting, cal, init)
    run = drop_runner(rec.scenario.attitude, {k: v["value"] for k, v in init.items()}, duration, None, base)
    set_up = set_up_fit(rec.scenario.attitude, init, duration, None, base, setting.channels)
    out = {}
    for label, variant in (("as_described", start), ("fitted", model)):
        t, raw = run(variant)
        slopes = set_up(variant) if fit_set_up else ()
        sim = {n: raw[cmp.CHANNELS[n]] for n in setting.channels}
        out[label] = cmp.compare(setting, t, sim, slopes).summary()
    return out


def run_diagnosis(
    rec: Recording,
    candidates: list[Candidate],
    *,
    rover,
    duration: float = 1.0,
    rounds: int = 3,
    budget: int = 30,
    holdout: str | None = None,
    calibrations: list[Recording] = (),
    calibration_rounds: int = 2,
    overrides: dict | None = None,
    solver: dict | None = None,
    progress: Callable[[str], None] | None = None,
    fit_set_up: bool = True,
    also: Sequence[tuple[Recording, Sequence[Recording]]] = (),
    threads: int | None = None,
    economy: bool = True,
) -> dict:
    """The whole diagnosis of `rec`; returns the report (plain data) with the comparisons kept
    under the private key "_comparisons" for plotting. With calibrations, the model is first
    calibrated on them (`calibration_rounds` rounds of re-tuning, then their discrepancy). With
    `also` (more recordings of the same rig and change, each with its own calibrations, e.g. another
    attitude), every recording is diagnosed jointly (run_joint_diagnosis, which `threads` and
    `economy` are passed to)."""
    if also:
        if holdout:
            raise ValueError("holdout: not with several recordings (the others are what the fit did not see)")
        return run_joint_diagnosis(
            [(rec, list(calibrations)), *[(r, list(c)) for r, c in also]],
            candidates,
            rover=rover,
            duration=duration,
            rounds=rounds,
            budget=budget,
            calibration_rounds=calibration_rounds,
            overrides=overrides,
            solver=solver,
            progress=progress,
            fit_set_up=fit_set_up,
            threads=threads,
            economy=economy,
        )
    start = time.perf_counter()
    gravity = rover.ground.gravity
    base = Variant(overrides=dict(overrides or {}))
    extra, disc, cal_summary, floor, calibrated, cal = None, None, None, None, Variant(), None
    if calibrations:
        if progress:
            progress(f"calibrating on {', '.join(c.source for c in calibrations)}")
        cal = calibration(
            list(calibrations),
            list(rec.channels),
            gravity=gravity,
            duration=duration,
            overrides=base,
            solver=solver,
            rover=rover,
            fit_rounds=calibration_rounds,
            progress=progress,
            fit_set_up=fit_set_up,
        )
        disc, extra, floor = cal["discrepancy"], cal["sigma"], cal["floor"]
        calibrated = cal["model"]
        cal_summary = {
            "recordings": cal["summaries"],
            "transfer_reduced_chi2": cal["transfers"],
            "floor": floor,
            "fit": cal["fit"],
            "model": calibrated.as_dict(),
        }
    setting = cmp.setting_for(
        rec,
        gravity=gravity,
        window_end=duration,
        holdout=holdout,
        extra_sigma=extra,
        discrepancy=disc,
        floor=floor,
    )
    init = initial_conditions(rec, setting)
    setting = released(setting, cal, init)
    if cal_summary is not None:
        cal_summary["release"] = setting.reach.summary() if setting.reach else None
    run = drop_runner(rec.scenario.attitude, {k: v["value"] for k, v in init.items()}, duration, solver, base)
    set_up = (
        set_up_fit(rec.scenario.attitude, init, duration, solver, base, setting.channels)
        if fit_set_up
        else None
    )
    evaluator = identify.Evaluator(run, rover, setting, set_up)
    evaluator.base = calibrated  # the calibrated numbers are part of the model every run starts from
    baseline, done, closing = identify.improve(
        evaluator, candidates, rounds=rounds, budget=budget, progress=progress
    )
    final, fitted = identify.outcome(baseline, done)
    model = evaluator.base.as_dict()
    first = next((r for r in done if r.adopted), None)
    return {
        "settings": {
            "recording": rec.source,
            "scenario": rec.scenario.source,
            "channels": setting.channels,
            "attitude": rec.scenario.attitude,
            "window_end": duration,
            "candidates": [c.name for c in candidates],
            "rounds": rounds,
            "budget": budget,
            "holdout": holdout,
            "holdout_from": setting.holdout_from,
            "overrides": dict(overrides or {}),
            "calibrations": [c.source for c in calibrations],
        },
        "noise": setting.sigma,
        "alignment": setting.align,
        "initial": init,
        "calibration": cal_summary,
        "baseline": {**baseline.summary(), "indices": paper_indices(baseline)},
        "rounds": [r.as_dict(baseline.chi2) for r in done],
        "verdict": closing,
        "named": first.fit.candidate if first else None,
        "tied": first.decision.get("tied", []) if first else [],
        "final": {
            **final.summary(),
            "fitted": fitted,
            "model": model,
            "indices": paper_indices(final),
            "intervals": {
                r.fit.candidate: {k: list(v) for k, v in r.fit.intervals.items()} for r in done if r.adopted
            },
            "phases": final.phase_errors(),
        },
        "runs": evaluator.runs,
        "wall_s": time.perf_counter() - start,
        "run_wall_s": evaluator.wall_s,
        "_comparisons": (
            baseline,
            [r.fit.comparison for r in done if r.adopted],
            [r.fit.candidate for r in done if r.adopted],
        ),
    }


# A joint diagnosis's economy (its runs multiply by the recordings): the grid screened on the first
# recording, the JOINT_SCREEN best of each kind then on every recording; refinements and fits stop
# once their simplex's chi^2 spread is below CONVERGED dispersions (half a unit of support); the
# named candidate's fit goes on from its refinement with at most JOINT_POLISH runs.
JOINT_SCREEN = 3
CONVERGED = 0.5
JOINT_POLISH = 8


def _threads(threads: int | None, recordings: int) -> int:
    """Runs of one trial at the same time: given, else one per recording up to the cores."""
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads: must be at least 1, got {threads}")
        return threads
    return max(1, min(recordings, os.cpu_count() or 1))


def _part(rec: Recording, cal: dict | None, *, gravity, duration, solver, base, fit_set_up) -> joint.Part:
    """One recording's own share of a joint diagnosis: its setting (with its calibration's
    discrepancy, noise and floor), its run from its own release, its set-up slopes."""
    setting = cmp.setting_for(
        rec,
        gravity=gravity,
        window_end=duration,
        extra_sigma=cal["sigma"] if cal else None,
        discrepancy=cal["discrepancy"] if cal else None,
        floor=cal["floor"] if cal else None,
    )
    init = initial_conditions(rec, setting)
    setting = released(setting, cal, init)
    values = {k: v["value"] for k, v in init.items()}
    run = drop_runner(rec.scenario.attitude, values, duration, solver, base)
    attitude = rec.scenario.attitude
    set_up = set_up_fit(attitude, init, duration, solver, base, setting.channels) if fit_set_up else None
    return joint.Part(run, setting, set_up)


def run_joint_diagnosis(
    recordings: list[tuple[Recording, list[Recording]]],
    candidates: list[Candidate],
    *,
    rover,
    duration: float = 1.0,
    rounds: int = 3,
    budget: int = 30,
    calibration_rounds: int = 2,
    overrides: dict | None = None,
    solver: dict | None = None,
    progress: Callable[[str], None] | None = None,
    fit_set_up: bool = True,
    threads: int | None = None,
    economy: bool = True,
) -> dict:
    """Several recordings of the same rig with the same change (each with its own calibration
    drops, in its own set-up), diagnosed as one (joint.py): one set of physical numbers, every
    recording's own nuisances, candidates ranked by cross-recording prediction. The model is first
    re-tuned jointly on every set-up's first calibration drop, then each recording gets the
    discrepancy and floor of its own set-up's calibrations. The report is run_diagnosis's, for the
    first recording where it has one recording's figures, with every recording's under
    "recordings". `threads`: the recordings' runs of a trial at the same time (default: one per
    recording, up to the cores; 1 when diagnoses already run side by side). `economy` (default):
    the screening, convergence and polish above; False runs round 3's full joint grid and fits."""
    start = time.perf_counter()
    threads = _threads(threads, len(recordings))
    thrift = {"screen": JOINT_SCREEN, "converged": CONVERGED} if economy else {}
    gravity = rover.ground.gravity
    base = Variant(overrides=dict(overrides or {}))
    calibrated, fit_summary = Variant(), None
    own = {"gravity": gravity, "duration": duration, "solver": solver, "base": base, "fit_set_up": fit_set_up}
    with_cals = [(r, c) for r, c in recordings if c]
    if with_cals and calibration_rounds:
        from archimede_fidelity.candidates import CANDIDATES

        if progress:
            progress("calibrating jointly on " + ", ".join(c[0].source for _, c in with_cals))
        cal_parts = [
            _part(c[0], None, **own)
            for _, c in with_cals
        ]
        evaluator = joint.JointEvaluator(cal_parts, rover, threads)
        numbers = [c for c in CANDIDATES.values() if c.kind == "description"]
        _, done, closing = identify.improve(
            evaluator, numbers, rounds=calibration_rounds, budget=15, progress=progress,
            polish_budget=JOINT_POLISH if economy else None, **thrift,
        )
        calibrated = evaluator.base
        fit_summary = {
            "verdict": closing,
            "adopted": {r.fit.candidate: r.fit.values for r in done if r.adopted},
            "runs": evaluator.runs,
        }
    def own_calibration(item):
        rec, cals = item
        if not cals:
            return None
        return calibration(
            cals,
            list(rec.channels),
            gravity=gravity,
            duration=duration,
            overrides=base,
            solver=solver,
            calibrated=calibrated,
            fit_set_up=fit_set_up,
        )

    if threads > 1:
        with ThreadPoolExecutor(min(threads, len(recordings))) as pool:
            own_cals = list(pool.map(own_calibration, recordings))
    else:
        own_cals = [own_calibration(item) for item in recordings]
    parts, cal_summaries = [], []
    for (rec, _), cal in zip(recordings, own_cals, strict=True):
        parts.append(_part(rec, cal, **own))
        reach = parts[-1].setting.reach
        cal_summaries.append(
            {"recordings": cal["summaries"], "transfer_reduced_chi2": cal["transfers"], "floor": cal["floor"],
             "release": reach.summary() if reach else None}
            if cal
            else None
        )
    evaluator = joint.JointEvaluator(parts, rover, threads)
    evaluator.base = calibrated
    baseline, done, closing = identify.improve(
        evaluator, candidates, rounds=rounds, budget=budget, progress=progress,
        polish_budget=JOINT_POLISH if economy else None, **thrift,
    )
    final, fitted = identify.outcome(baseline, done)
    first = next((r for r in done if r.adopted), None)
    settings = [p.setting for p in parts]
    return {
        "settings": {
            "recordings": [r.source for r, _ in recordings],
            "scenarios": [r.scenario.source for r, _ in recordings],
            "attitudes": [r.scenario.attitude for r, _ in recordings],
            "channels": [s.channels for s in settings],
            "window_end": duration,
            "candidates": [c.name for c in candidates],
            "rounds": rounds,
            "budget": budget,
            "overrides": dict(overrides or {}),
            "calibrations": [[c.source for c in cals] for _, cals in recordings],
            "threads": threads,
            "economy": economy,
        },
        "noise": [s.sigma for s in settings],
        "alignment": [s.align for s in settings],
        "calibration": {
            "per_recording": cal_summaries,
            "floor": joint.JointSetting(tuple(settings)).floor,
            "fit": fit_summary,
            "model": calibrated.as_dict(),
        },
        "baseline": {**baseline.summary(), "indices": paper_indices(baseline.parts[0])},
        "rounds": [r.as_dict(baseline.chi2) for r in done],
        "verdict": closing,
        "named": first.fit.candidate if first else None,
        "tied": first.decision.get("tied", []) if first else [],
        "final": {
            **final.summary(),
            "fitted": fitted,
            "model": evaluator.base.as_dict(),
            "indices": paper_indices(final.parts[0]),
            "intervals": {
                r.fit.candidate: {k: list(v) for k, v in r.fit.intervals.items()} for r in done if r.adopted
            },
            "phases": final.phase_errors(),
        },
        "runs": evaluator.runs + (fit_summary["runs"] if fit_summary else 0),
        "wall_s": time.perf_counter() - start,
        "run_wall_s": evaluator.wall_s,
        "_comparisons": (
            baseline.parts[0],
            [r.fit.comparison.parts[0] for r in done if r.adopted],
            [r.fit.candidate for r in done if r.adopted],
        ),
    }
