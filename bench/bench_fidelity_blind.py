"""The fidelity tool, proven blind: concealed-effect drops it has never seen, answers read last.

Run: nice scripts/run.sh python bench/bench_fidelity_blind.py [--cases 32] [--workers 2] [--seed 7]
     [--set-up fitted|fixed] [--recordings joint|one] [--threads N] [--economy on|off] [--out PATH]
(writes bench/results/fidelity_blind.json or PATH, prints it; about a minute per case per worker;
--set-up fixed holds the release height and attitude where the recording puts them, as round 1 did,
for a same-run comparison; --recordings one diagnoses the first set-up's recording alone, as rounds
1-2 did, where the default diagnoses it jointly with the same rig's drop in the skewed set-up;
--workers 1 --threads 2 runs one diagnosis at a time with its two recordings' runs side by side,
the time a user waits for one; --economy off: round 3's full joint grid and fits)

  1. makes the cases (archimede_fidelity.generator): half by the project's own simulator with effects
     written independently of the catalog, half by an independent MuJoCo rig (its own contact,
     friction, spring form and effects); each with two calibration drops of the same rig with nothing
     changed. The answers (and a second recording of each effect, for the held-out check) go to a
     separate folder;
  2. diagnoses every case from its recording and calibrations alone, as `archimede sim fidelity
     --calibration A --calibration B` does (each in a worker process that is given the case folder only);
  3. only then reads the answers: named-effect accuracy (the first adopted candidate among the
     effect's right names; "nothing missing" for no-effect cases), the true effect among the ones it
     could not tell apart, parameter error where a fitted parameter is the effect's own magnitude and
     identifiable, what each verdict told the user (explained and right; explained wrong, with or
     without a look-alike named; not explained; nothing missing), the fitted model's RMS on the
     second recording against the model as described (held out: no fit saw it), the wall time per
     diagnosis, and how far each effect moved its recordings in their noise (its signature), so
     that accuracy can be read by how visible the effect was.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import publish

RESULTS = Path(__file__).resolve().parent / "results" / "fidelity_blind.json"
ROUNDS, BUDGET = 2, 20
# an effect's signature (what it adds to chi^2/N against a perfect model without it, _signature):
# below 2 it barely shows over the noise and the set-up spread
SIGNATURE_BINS = (("below 2", 0.0, 2.0), ("2 to 20", 2.0, 20.0), ("20 and over", 20.0, float("inf")))
FIT_SET_UP = True  # set by --set-up before the workers fork
JOINT = True  # set by --recordings before the workers fork
THREADS = 1  # set by --threads before the workers fork
ECONOMY = True  # set by --economy before the workers fork


# (effect, catalog candidate, parameter): how the answer's magnitude compares with the fitted one,
# per simulator (None: the rig's number means something else than the catalog's)
def _true_value(answer: dict, rover) -> tuple[str, float] | None:
    e, m, sim = answer["effect"], answer["magnitudes"], answer["simulator"]
    if e == "payload":
        return "mass", m["mass"]
    if e == "backlash":
        return "gap", m["gap"]
    if e == "axle_play":
        return "gap", m["gap"]
    if e == "hinge_friction":
        return "torque", m["torque"]
    if e == "damping":
        return "damping", rover.s_structure.damping * m["factor"]
    if e == "preloads":
        return "scale", statistics.fmean(m["factors"])
    if e == "low_friction":
        return "scale", m["factor"]
    if e == "weak_drive":
        return "torque_limit", m["torque"]
    if e == "soft_floor" and sim == "own":
        return "stiffness_scale", m["stiffness_factor"]
    if e == "steer_hub":
        return "stiffness", m["stiffness"]
    return None


def _diagnose(case: str) -> dict:
    """One case, from its folder alone (the answers are elsewhere and not named here)."""
    from archimede_description import load_rover
    from archimede_fidelity import generator
    from archimede_fidelity.candidates import select
    from archimede_fidelity.diagnosis import run_diagnosis
    from archimede_fidelity.recording import load_recording

    folder = Path(case)
    rec = load_recording(folder / "recording.csv")
    cals = [load_recording(folder / "calibration.csv"), load_recording(folder / "calibration2.csv")]
    also = []
    if JOINT:
        other = generator.OTHER_ATTITUDE
        also = [
            (
                load_recording(folder / f"recording_{other}.csv"),
                [load_recording(folder / f"calibration{k}_{other}.csv") for k in ("", "2")],
            )
        ]
    start = time.perf_counter()
    try:
        report = run_diagnosis(
            rec,
            select(None),
            rover=load_rover(),
            rounds=ROUNDS,
            budget=BUDGET,
            calibrations=cals,
            fit_set_up=FIT_SET_UP,
            also=also,
            threads=THREADS,
            economy=ECONOMY,
        )
    except Exception as exc:  # a failed diagnosis is a figure too, not a crash of the bench
        import traceback

        return {
            "case": folder.name,
            "error": f"{type(exc).__name__}: {exc}",
            "where": traceback.format_exc(limit=-4),
            "wall_s": time.perf_counter() - start,
        }
    report.pop("_comparisons")
    adopted = [r for r in report["rounds"] if r["adopted"]]
    return {
        "case": folder.name,
        "named": report["named"],
        "tied": report["tied"],
        "verdict": report["verdict"],
        "first_ranking": report["rounds"][0]["decision"].get("ranking", [])[:5] if report["rounds"] else [],
        "adopted": [r["fit"]["candidate"] for r in adopted],
        "fits": {
            r["fit"]["candidate"]: {
                "values": r["fit"]["values"],
                "intervals": r["fit"]["intervals"],
                "identifiable": r["fit"]["identifiable"],
            }
            for r in adopted
        },
        "model": report["final"]["model"],
        "calibrated": report["calibration"]["model"],
        "calibration_fit": report["calibration"]["fit"],
        "noise": report["noise"],
        "baseline_reduced_chi2": report["baseline"]["reduced_chi2"],
        "final_reduced_chi2": report["final"]["reduced_chi2"],
        "runs": report["runs"],
        "wall_s": time.perf_counter() - start,
    }


def _signature(args) -> dict:
    """How far the concealed effect moves each set-up's recording, in its noise: the mean over the
    channels of the effect's noise-free change (same release, with against without it) squared and
    averaged over the drop, over that channel's noise squared as the diagnosis measured it, i.e.
    what a perfect model of the rig without the effect would add to chi^2/N. Read with the answers,
    after every diagnosis: an effect whose signature is well below 1 no tool can see there."""
    answer, noise = args
    from archimede_description import load_rover
    from archimede_fidelity import generator
    from archimede_fidelity.recording import CHANNELS

    rover = load_rover()
    sim, effect, p = answer["simulator"], answer["effect"], answer["magnitudes"]
    inits = [answer["initial"]]
    if generator.OTHER_ATTITUDE in answer:
        inits.append(answer[generator.OTHER_ATTITUDE]["initial"])
    out = []
    for init, sigma in zip(inits, noise, strict=False):
        t, changed = generator.simulate(sim, effect, p, init, rover)
        t0, nominal = generator.simulate(sim, "none", {}, init, rover)
        terms = []
        for name, sim_name in CHANNELS.items():
            if name in sigma:
                d = changed[sim_name] - np.interp(t, t0, nominal[sim_name])
                terms.append(float(np.mean(d * d)) / sigma[name] ** 2)
        out.append(float(np.mean(terms)) if terms else None)
    return {"signature": out}


def _outcome(row: dict) -> str:
    """What the user was told, against the answer. A wrong "explained" with no look-alike named is
    the costly verdict (it is acted on without a second look); "not explained" and a tie send the
    user to measure more, and "nothing missing" on a real effect is a miss."""
    if "error" in row:
        return "error"
    if row["verdict"].startswith("nothing missing"):
        return "nothing"
    if row["verdict"].startswith("not explained"):
        return "not_explained"
    if row["named"] in row["right"]:
        return "explained_right"
    return "explained_wrong_tied" if row["tied"] else "explained_wrong"


OUTCOMES = ("explained_right", "explained_wrong_tied", "explained_wrong", "not_explained", "nothing", "error")


def outcomes(rows: list[dict]) -> dict:
    """Each outcome's count, and how often an "explained" verdict named the effect."""
    counts = {k: sum(_outcome(r) == k for r in rows) for k in OUTCOMES}
    explained = counts["explained_right"] + counts["explained_wrong_tied"] + counts["explained_wrong"]
    return {**counts, "explained_named_right": counts["explained_right"] / explained if explained else None}


def _visibility(row: dict) -> float:
    """The larger of a row's set-ups' signatures (0 without one: a failed diagnosis)."""
    return max([x for x in row.get("signature", []) if x is not None] or [0.0])


def _held_out(args) -> dict:
    """The fitted model against the model as described on the second recording."""
    second, folder, model, calibrated = args
    from archimede_description import load_rover
    from archimede_fidelity.diagnosis import evaluate
    from archimede_fidelity.recording import load_recording
    from archimede_sim.model.extensions import Variant

    out = evaluate(
        load_recording(Path(second)),
        Variant.from_dict(model),
        rover=load_rover(),
        calibrated=Variant.from_dict(calibrated) if calibrated else None,
        calibrations=[load_recording(Path(folder) / n) for n in ("calibration.csv", "calibration2.csv")],
        fit_set_up=FIT_SET_UP,
    )
    return {k: {"reduced_chi2": v["reduced_chi2"], "rms": v["rms"]} for k, v in out.items()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=32)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--set-up", choices=("fitted", "fixed"), default="fitted")
    ap.add_argument("--recordings", choices=("joint", "one"), default="joint")
    ap.add_argument("--threads", type=int, default=None,
                    help="a joint diagnosis's runs at the same time (default: 2 // workers, at least 1)")
    ap.add_argument("--economy", choices=("on", "off"), default="on",
                    help="off: round 3's full joint grid and fits, for a same-run comparison")
    ap.add_argument("--first", type=int, default=None,
                    help="diagnose only the plan's first N cases (a dev subset of the same plan)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    global FIT_SET_UP, JOINT, THREADS, ECONOMY
    FIT_SET_UP = args.set_up == "fitted"
    JOINT = args.recordings == "joint"
    THREADS = args.threads if args.threads is not None else max(1, 2 // args.workers)
    ECONOMY = args.economy == "on"
    from archimede_description import load_rover
    from archimede_fidelity import candidates, diagnosis, generator, rig  # noqa: F401 - loaded before the workers fork
    from archimede_sim.model import extensions  # noqa: F401

    rover = load_rover()
    with tempfile.TemporaryDirectory() as cases_dir, tempfile.TemporaryDirectory() as answers_dir:
        start = time.perf_counter()
        plan = generator.plan(args.cases, args.seed)[: args.first]
        where = (Path(cases_dir), Path(answers_dir))
        jobs = [(*where, name, sim, effect, seed, rover) for name, sim, effect, seed in plan]
        # making cases and the held-out check use as many processes as the diagnoses use cores
        procs = max(args.workers, THREADS)
        with multiprocessing.get_context("fork").Pool(procs) as pool:
            folders = [str(f) for f in pool.starmap(generator.write_case, jobs)]
        print(f"[blind] made {len(folders)} cases", flush=True)
        made_s = time.perf_counter() - start
        start = time.perf_counter()
        with multiprocessing.get_context("fork").Pool(args.workers) as pool:
            results = []
            for res in pool.imap(_diagnose, folders):
                results.append(res)
                print(
                    f"[blind] {res['case']}: {res.get('named') or res.get('error') or 'nothing'} "
                    f"({res['wall_s']:.0f} s)",
                    flush=True,
                )
        diag_s = time.perf_counter() - start
        # the diagnoses kept before anything reads the answers: a fault in the summary loses none
        raw = Path(args.out).with_suffix(".diagnoses.json")
        raw.parent.mkdir(parents=True, exist_ok=True)
        raw.write_text(json.dumps(results, default=str) + "\n")
        # only now: the answers
        answers = {
            r["case"]: json.loads((Path(answers_dir) / f"{r['case']}.json").read_text()) for r in results
        }
        jobs = [
            (str(Path(answers_dir) / f"{r['case']}.second.csv"), f, r["model"], r["calibrated"])
            for r, f in zip(results, folders, strict=True)
            if "error" not in r
        ]
        ok = [r for r in results if "error" not in r]
        changed_cases = [r for r in ok if answers[r["case"]]["effect"] != "none"]
        with multiprocessing.get_context("fork").Pool(procs) as pool:
            held = dict(zip([r["case"] for r in ok], pool.map(_held_out, jobs), strict=True))
            signatures = dict(
                zip(
                    [r["case"] for r in changed_cases],
                    pool.map(_signature, [(answers[r["case"]], r["noise"]) for r in changed_cases]),
                    strict=True,
                )
            )
    rows = []
    for r in results:
        a = answers[r["case"]]
        row = {
            "case": r["case"],
            "simulator": a["simulator"],
            "effect": a["effect"],
            "right": a["right"],
            "magnitudes": a["magnitudes"],
            **{k: v for k, v in r.items() if k not in ("model", "calibrated")},
        }
        if "error" in r:
            row["correct"] = False
        elif a["effect"] == "none":
            row["correct"] = r["named"] is None and not r["verdict"].startswith("not explained")
        else:
            row["correct"] = r["named"] in a["right"]
            row["among_tied"] = r["named"] in a["right"] or any(t in a["right"] for t in r["tied"])
        truth = _true_value(a, rover)
        if truth and "error" not in r and r["named"] in a["right"]:
            name, value = truth
            fit = r["fits"].get(r["named"], {})
            if name in fit.get("values", {}):
                row["parameter"] = {
                    "name": name,
                    "true": value,
                    "fitted": fit["values"][name],
                    "interval": fit["intervals"][name],
                    "identifiable": fit["identifiable"][name],
                    "relative_error": abs(fit["values"][name] - value) / abs(value),
                }
            else:  # said, not a crash of the summary
                row["parameter_missing"] = f"{r['named']}'s fit has no {name!r}: {fit}"
        if r["case"] in signatures:
            row["signature"] = signatures[r["case"]]["signature"]
        if r["case"] in held:
            h = held[r["case"]]
            row["held_out"] = h
            row["held_out_rms_ratio"] = statistics.fmean(
                h["fitted"]["rms"][c] / h["as_described"]["rms"][c] for c in h["fitted"]["rms"]
            )
        rows.append(row)

    def acc(sel):
        sel = list(sel)
        return {
            "right": sum(r["correct"] for r in sel),
            "of": len(sel),
            "share": sum(r["correct"] for r in sel) / len(sel) if sel else None,
        }

    effect_rows = [r for r in rows if r["effect"] != "none"]
    none_rows = [r for r in rows if r["effect"] == "none"]
    params = [r["parameter"] for r in rows if "parameter" in r and r["parameter"]["identifiable"]]
    changed = [r for r in effect_rows if r.get("named") and "held_out_rms_ratio" in r]
    figures = {
        "cases": len(rows),
        "workers": args.workers,
        "seed": args.seed,
        "set_up": args.set_up,
        "recordings": args.recordings,
        "first": args.first,
        "threads": THREADS,
        "economy": args.economy,
        "rounds": ROUNDS,
        "budget": BUDGET,
        "named_effect_accuracy": acc(effect_rows),
        "named_effect_accuracy_own": acc(r for r in effect_rows if r["simulator"] == "own"),
        "named_effect_accuracy_mujoco": acc(r for r in effect_rows if r["simulator"] == "mujoco"),
        "true_effect_among_tied": sum(r.get("among_tied", False) for r in effect_rows),
        "verdicts": {sim: outcomes([r for r in effect_rows if r["simulator"] == sim])
                     for sim in ("own", "mujoco")},
        # by how far the effect moved its recordings (the larger of the two set-ups' signatures)
        "named_by_signature": {
            label: acc(r for r in effect_rows if lo <= _visibility(r) < hi)
            for label, lo, hi in SIGNATURE_BINS
        },
        "nothing_missing_on_no_effect": acc(none_rows),
        "parameter_error": {
            "identifiable_right_named": len(params),
            "within_20_percent": sum(p["relative_error"] <= 0.2 for p in params),
            "median_relative_error": statistics.median([p["relative_error"] for p in params])
            if params
            else None,
        },
        "held_out_rms_ratio_median": statistics.median([r["held_out_rms_ratio"] for r in changed])
        if changed
        else None,
        "held_out_improved": sum(r["held_out_rms_ratio"] < 1.0 for r in changed),
        "held_out_of": len(changed),
        "diagnosis_wall_s": {
            "mean": statistics.fmean(r["wall_s"] for r in rows),
            "max": max(r["wall_s"] for r in rows),
        },
        "make_cases_s": made_s,
        "diagnose_all_s": diag_s,
        "load_average": os.getloadavg(),
        "rows": rows,
    }
    publish(args.out, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
