"""The fidelity tool on drives, proven blind: concealed-effect drives it has never seen, answers read last.

Run: nice scripts/run.sh python bench/bench_fidelity_drive_blind.py [--cases 8] [--workers 2] [--seed 5]
     [--rounds 1] [--budget 10] [--deadline-min M]
(writes bench/results/fidelity_drive_blind.json, prints it; a few minutes per case per worker)

  1. makes the cases (archimede_fidelity.drive_generator): a scripted course through the stack's
     /cmd_vel path (kinematics core, driver core, in-process bus, simulated motors and rover), an
     effect written independently of the drive catalog (or none), sensor noise, a recorder's clock
     of its own, a spread of set-ups (flat or obstacle ground, start, command rate). The answers
     (and a second recording of each effect on the other course, for the held-out check) go to a
     separate folder;
  2. diagnoses every case from its recording alone, as `archimede sim fidelity --drive` does, all
     drive candidates, each in a worker process that is given the case folder only;
  3. only then reads the answers: named-effect accuracy (the first adopted candidate among the
     effect's right names), "nothing missing" on the no-effect cases, the true effect among the ones
     it could not tell apart, the parameter error where the fitted parameter is the effect's own
     magnitude, the fitted model against the recorded one on the second recording (held out: no fit
     saw it; RMS per channel and reduced chi^2, as ratios), and the wall time per diagnosis.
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

from _results import publish

RESULTS = Path(__file__).resolve().parent / "results" / "fidelity_drive_blind.json"


def _true_value(answer: dict) -> tuple[str, float] | None:
    """(fitted parameter, its true value) where the generator's magnitude means the catalog's number."""
    e, m = answer["effect"], answer["magnitudes"]
    return {
        "worn_tyres": ("scale", m.get("scale")),
        "weak_motors": ("scale", m.get("scale")),
        "slow_motors": ("scale", m.get("scale")),
        "latency": ("latency", m.get("delay")),
        "low_traction": ("scale", m.get("factor")),
    }.get(e)


def _diagnose(job) -> dict:
    """One case, from its folder alone (the answers are elsewhere and not named here)."""
    case, rounds, budget = job
    from archimede_fidelity.drive_candidates import select_drive
    from archimede_fidelity.drive_diagnosis import run_drive_diagnosis
    from archimede_fidelity.drive_log import read_drive

    folder = Path(case)
    start = time.perf_counter()
    try:
        report = run_drive_diagnosis(read_drive(folder / "recording.mcap"), select_drive(None), rounds=rounds,
                                     budget=budget)
    except Exception as exc:  # a failed diagnosis is a figure too, not a crash of the bench
        return {"case": folder.name, "error": f"{type(exc).__name__}: {exc}",
                "wall_s": time.perf_counter() - start}
    report.pop("_comparisons")
    fitted = report.pop("_fitted")
    adopted = [r for r in report["rounds"] if r["adopted"]]
    return {
        "case": folder.name,
        "named": report["named"],
        "tied": report["tied"],
        "verdict": report["verdict"],
        "first_round": report["rounds"][0]["verdict"] if report["rounds"] else None,
        "findings": report["rounds"][0]["location"]["findings"] if report["rounds"] else [],
        "adopted": [r["fit"]["candidate"] for r in adopted],
        "fits": {r["fit"]["candidate"]: {"values": r["fit"]["values"], "intervals": r["fit"]["intervals"],
                                         "identifiable": r["fit"]["identifiable"],
                                         "interval_basis": r["fit"].get("interval_basis")} for r in adopted},
        "model": fitted.as_dict(),
        "baseline_reduced_chi2": report["baseline"]["reduced_chi2"],
        "final_reduced_chi2": report["final"]["reduced_chi2"],
        "runs": report["runs"],
        "runs_cached": report["runs_cached"],
        "wall_s": time.perf_counter() - start,
        "wall_per_run_s": report["run_wall_s"] / max(report["runs"], 1),
    }


def _held_out(job) -> dict:
    """The fitted model against the recording's own on the second recording (no fit saw it)."""
    second, model = job
    from archimede_fidelity.drive_compare import setting_for_drive
    from archimede_fidelity.drive_log import read_drive
    from archimede_fidelity.resim import resimulate
    from archimede_kinematics.model import model_from_rover
    from archimede_sim.plant.fitted import parse_fitted

    drive = read_drive(Path(second))
    out = {}
    for label, fitted in (("as_recorded", None), ("fitted", parse_fitted(model, "the fitted model"))):
        result = resimulate(drive, model=fitted)
        setting = setting_for_drive(drive, result.outputs, model_from_rover(drive.scenario.rover),
                                    start=result.start, end=result.end, exclude=("command",))
        comp = setting.compare_run(None, result.outputs)
        summary = comp.summary()
        out[label] = {"reduced_chi2": comp.reduced, "rms": summary["rms"]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--budget", type=int, default=10)
    ap.add_argument("--deadline-min", type=float, default=None,
                    help="stop diagnosing this many minutes after the bench started (making the cases "
                    "counts); the cases not done are listed as unfinished")
    args = ap.parse_args()
    from archimede_description import load_rover
    from archimede_fidelity import drive_candidates, drive_diagnosis, drive_generator  # noqa: F401 - before the fork

    rover = load_rover()
    load_start = os.getloadavg()
    bench_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as cases_dir, tempfile.TemporaryDirectory() as answers_dir:
        start = time.perf_counter()
        folders = []
        for name, effect, seed in drive_generator.plan(args.cases, args.seed):
            case = drive_generator.write_case(Path(cases_dir), Path(answers_dir), name, effect, seed, rover)
            folders.append(str(case))
            print(f"[drive-blind] made {name}", flush=True)
        made_s = time.perf_counter() - start
        start = time.perf_counter()
        deadline = bench_start + 60.0 * args.deadline_min if args.deadline_min else None
        results = []
        with multiprocessing.get_context("fork").Pool(args.workers) as pool:
            pending = pool.imap_unordered(_diagnose, [(f, args.rounds, args.budget) for f in folders])
            for _ in folders:
                try:
                    res = pending.next(None if deadline is None else max(deadline - time.perf_counter(), 0.1))
                except multiprocessing.TimeoutError:  # the rest stopped: reported as unfinished
                    pool.terminate()
                    break
                results.append(res)
                print(f"[drive-blind] {res['case']}: {res.get('named') or res.get('error') or 'nothing'} "
                      f"({res['wall_s']:.0f} s)", flush=True)
        results.sort(key=lambda r: r["case"])
        unfinished = sorted({Path(f).name for f in folders} - {r["case"] for r in results})
        diag_s = time.perf_counter() - start
        # only now: the answers
        answers = {r["case"]: json.loads((Path(answers_dir) / f"{r['case']}.json").read_text())
                   for r in results}
        judged = [r for r in results if "error" not in r and r["named"]]
        jobs = [(str(Path(answers_dir) / f"{r['case']}.second.mcap"), r["model"]) for r in judged]
        with multiprocessing.get_context("fork").Pool(args.workers) as pool:
            held = dict(zip([r["case"] for r in judged], pool.map(_held_out, jobs), strict=True))
    rows = []
    for r in results:
        a = answers[r["case"]]
        row = {"case": r["case"], "effect": a["effect"], "right": a["right"], "magnitudes": a["magnitudes"],
               "obstacle": a["obstacle"], **{k: v for k, v in r.items() if k != "model"}}
        if "error" in r:
            row["correct"] = False
        elif a["effect"] == "none":
            row["correct"] = r["named"] is None and r["verdict"].startswith("nothing missing")
        else:
            row["correct"] = r["named"] in a["right"]
            row["among_tied"] = row["correct"] or any(t in a["right"] for t in r["tied"])
        truth = _true_value(a)
        if truth and "error" not in r and r["named"] in a["right"]:
            name, value = truth
            fit = r["fits"][r["named"]]
            interval = fit["intervals"].get(name)
            row["parameter"] = {"name": name, "true": value, "fitted": fit["values"][name],
                                "interval": interval,
                                "covered": interval is not None and interval[0] <= value <= interval[1],
                                "identifiable": fit["identifiable"][name],
                                "relative_error": abs(fit["values"][name] - value) / abs(value)}
        if r["case"] in held:
            h = held[r["case"]]
            ratios = [h["fitted"]["rms"][c] / h["as_recorded"]["rms"][c] for c in h["fitted"]["rms"]
                      if h["fitted"]["rms"][c] is not None and h["as_recorded"]["rms"][c]]
            row["held_out"] = {k: v["reduced_chi2"] for k, v in h.items()}
            row["held_out_rms_ratio"] = statistics.fmean(ratios) if ratios else None
            row["held_out_chi2_ratio"] = h["fitted"]["reduced_chi2"] / h["as_recorded"]["reduced_chi2"]
        rows.append(row)

    def acc(sel):
        sel = list(sel)
        right = sum(r["correct"] for r in sel)
        return {"right": right, "of": len(sel), "share": right / len(sel) if sel else None}

    effect_rows = [r for r in rows if r["effect"] != "none"]
    none_rows = [r for r in rows if r["effect"] == "none"]
    params = [r["parameter"] for r in rows if "parameter" in r]
    changed = [r for r in effect_rows if r.get("held_out_chi2_ratio") is not None]

    def median(values):
        values = [v for v in values if v is not None]
        return statistics.median(values) if values else None

    figures = {
        "cases": len(rows),
        "unfinished": unfinished,
        "workers": args.workers,
        "seed": args.seed,
        "rounds": args.rounds,
        "budget": args.budget,
        "named_effect_accuracy": acc(effect_rows),
        "true_effect_among_tied": sum(r.get("among_tied", False) for r in effect_rows),
        "nothing_missing_on_no_effect": acc(none_rows),
        "parameter_error": {
            "right_named_with_a_true_value": len(params),
            "within_20_percent": sum(p["relative_error"] <= 0.2 for p in params),
            "median_relative_error": median(p["relative_error"] for p in params),
            "interval_covers_truth": sum(p["covered"] for p in params),
            "interval_relative_half_width_median": median(
                (p["interval"][1] - p["interval"][0]) / 2 / abs(p["true"]) for p in params if p["interval"]),
        },
        "held_out_rms_ratio_median": median(r["held_out_rms_ratio"] for r in changed),
        "held_out_chi2_ratio_median": median(r["held_out_chi2_ratio"] for r in changed),
        "held_out_improved": sum(r["held_out_chi2_ratio"] < 1.0 for r in changed),
        "held_out_of": len(changed),
        "diagnosis_wall_s": {"mean": statistics.fmean(r["wall_s"] for r in rows),
                             "max": max(r["wall_s"] for r in rows)},
        "runs_per_diagnosis": {"mean": statistics.fmean(r.get("runs", 0) for r in rows),
                               "cached_mean": statistics.fmean(r.get("runs_cached", 0) for r in rows)},
        "make_cases_s": made_s,
        "diagnose_all_s": diag_s,
        "load_average": os.getloadavg(),
        "load_average_start": load_start,
        "rows": rows,
    }
    publish(RESULTS, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
