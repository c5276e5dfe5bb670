"""`archimede sim fidelity`: where a drop recording and the model differ, which physics the model
left out, fitted with intervals (docs/fidelity.md); and `make-case`, the blind proof's generator.

  archimede sim fidelity [--reference REC.csv] [--scenario S.json] [--calibration CAL.csv ...] ... --out DIR
      fidelity.json  settings, noise, alignment, initial conditions, the calibration, the model as
                     described, every round (location, candidates with their trials and support,
                     decision, verdict, fit with intervals), the closing verdict, and final.model
                     (what `archimede sim drop --fitted` runs)
      fidelity.png   every channel against the model before and after the rounds
  archimede sim fidelity --drive RUN.mcap [--resim DIR] [--mode bus|motors] [--model FILE] ... --out DIR
      the same for a drive recording and its re-simulation (`archimede resim`): the drive catalog
      (drive_candidates), fidelity.json, fidelity.png, and drive-model.json, the fitted model
      `up sim --set sim.model=FILE` and `resim --model FILE` load
  archimede sim fidelity make-drive-case --out DIR --answers DIR [--effect E] [--seed N]
      DIR/<case>/recording.mcap, a concealed-effect drive (drive_generator); its answer apart
  archimede sim fidelity make-case --out DIR --answers DIR [--simulator own|mujoco] [--effect E] [--seed N]
      DIR/<case>/recording.csv (+ .scenario.json), calibration.csv and calibration2.csv; the answer
      in --answers,
      apart: nothing the diagnosis reads.
Every output is written whole, then moved into place. Bad input fails naming what is wrong,
before any file is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from archimede_description.arguments import UsageError, finite_number, integer, overridden_rover
from archimede_description.outputs import write_json
from archimede_sim.studies.reference import default_reference


def _share(text: str) -> float:
    from archimede_description.arguments import positive_number

    return positive_number("--holdout-share", high=0.8)(text)


def build_parser() -> argparse.ArgumentParser:
    from archimede_fidelity.candidates import CANDIDATES

    p = argparse.ArgumentParser(prog="archimede sim fidelity", description=__doc__.split("\n")[0])
    p.add_argument("action", nargs="?", choices=("diagnose", "make-case", "make-drive-case"),
                   default="diagnose")
    p.add_argument(
        "--reference",
        type=Path,
        help="the recording (CSV, docs/fidelity.md; default: the package's left-pin experiment)",
    )
    p.add_argument(
        "--scenario", type=Path, help="its scenario JSON (default: <recording>.scenario.json if any)"
    )
    p.add_argument(
        "--calibration",
        type=Path,
        action="append",
        help="a recording of the same rig with nothing changed: what the model misses there is "
        "added to every run (its scenario beside it); give two for the repeatability floor",
    )
    p.add_argument(
        "--also",
        type=Path,
        action="append",
        help="another recording of the same rig with the same change, in another set-up (its scenario "
        "beside it): diagnosed jointly, candidates ranked by how well a fit on one predicts the other",
    )
    p.add_argument(
        "--also-calibration",
        type=Path,
        action="append",
        help="with one --also: a calibration drop in its set-up (give two for its floor)",
    )
    p.add_argument("--calibration-rounds", type=integer("--calibration-rounds", low=0, high=1000), default=2,
                   help="rounds of re-tuning the model's numbers on the first calibration (default 2; 0: "
                        "only its discrepancy)")
    p.add_argument("--candidates", help=f"comma-separated candidates (default all: {', '.join(CANDIDATES)})")
    p.add_argument("--rounds", type=integer("--rounds", low=1, high=1000), default=3,
                   help="rounds (default 3)")
    p.add_argument("--budget", type=integer("--budget", low=1, high=1000), default=30,
                   help="runs per fit (default 30)")
    p.add_argument(
        "--holdout",
        choices=("rebound", "settling", "rest"),
        help="hold the recording out of every fit from this phase on",
    )
    p.add_argument("--duration", type=finite_number("--duration", low=0.3, high=5.0, unit="s"), default=1.0,
                   help="simulated time after the release [s]")
    p.add_argument("--drive", type=Path, help="a drive recording (.mcap) to diagnose instead of a drop")
    p.add_argument("--resim", type=Path,
                   help="with --drive: its re-simulation's folder (`archimede resim --out DIR`): the "
                        "diagnosis runs in the mode it ran in, and checks it re-simulated the same recording")
    p.add_argument("--mode", choices=("bus", "motors"),
                   help="with --drive: how the re-simulations take the commands (default bus, or --resim's)")
    p.add_argument("--model", type=Path,
                   help="with --drive: the fitted model to start from (default: the recording's own)")
    p.add_argument("--terrain",
                   help="with --drive: the ground to re-simulate on (flat, a shipped terrain's name or a "
                        "terrain file); needed for a recording without the simulator's set-up")
    p.add_argument("--holdout-share", type=_share,
                   help="with --drive: hold the last share of the drive out of every fit (0-0.8)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        metavar="KEY=VALUE",
        help="override a rover-description number under every run (repeatable)",
    )
    p.add_argument("--quiet", action="store_true", help="no line per run")
    p.add_argument("--out", type=Path, help="output folder")
    p.add_argument("--answers", type=Path, help="make-case: the folder for the sealed answer")
    p.add_argument(
        "--simulator", choices=("own", "mujoco"), default="mujoco", help="make-case: which simulator"
    )
    p.add_argument("--effect", help="make-case: the concealed effect (default: drawn from the seed)")
    p.add_argument("--seed", type=integer("--seed", low=0, high=2**63 - 1), default=0,
                   help="make-case: seed, a whole number from 0 (default 0)")
    p.add_argument("--name", default="case", help="make-case: the case's name (default 'case')")
    return p


def _rover(overrides):
    """The description with --set applied, and the overrides."""
    values, rover = overridden_rover(overrides)
    return rover, values


def cmd_make_case(args) -> int:
    from archimede_description import load_rover
    from archimede_fidelity import generator

    if args.out is None or args.answers is None:
        raise UsageError("make-case needs --out (the case) and --answers (its sealed answer, apart)")
    if args.answers.resolve() == args.out.resolve() or args.answers.resolve().is_relative_to(
        args.out.resolve()
    ):
        raise UsageError("--answers: must lie outside --out (the diagnosis must never find the answer)")
    effects = generator.OWN_EFFECTS if args.simulator == "own" else generator.MUJOCO_EFFECTS
    effect = args.effect
    if effect is None:
        import numpy as np

        effect = str(np.random.default_rng(args.seed).choice(effects))
    if effect not in effects:
        raise UsageError(
            f"--effect: {effect!r} is not one the {args.simulator} simulator has; known: {', '.join(effects)}"
        )
    if not args.name.replace("-", "").replace("_", "").isalnum():
        raise UsageError(f"--name: letters, digits, - and _ only, got {args.name[:40]!r}")
    case = generator.write_case(
        args.out, args.answers, args.name, args.simulator, effect, args.seed, load_rover()
    )
    other = generator.OTHER_ATTITUDE
    print(
        f"wrote {case / 'recording.csv'}, {case / 'calibration.csv'}, {case / 'calibration2.csv'} "
        f"and the {other} set-up's {case / f'recording_{other}.csv'}, calibration_{other}.csv, "
        f"calibration2_{other}.csv (answer sealed in {args.answers})"
    )
    return 0


def cmd_make_drive_case(args) -> int:
    from archimede_description import load_rover
    from archimede_fidelity import drive_generator

    if args.out is None or args.answers is None:
        raise UsageError("make-drive-case needs --out (the case) and --answers (its sealed answer, apart)")
    answers, out = args.answers.resolve(), args.out.resolve()
    if answers == out or answers.is_relative_to(out):
        raise UsageError("--answers: must lie outside --out (the diagnosis must never find the answer)")
    effect = args.effect
    if effect is None:
        import numpy as np

        effect = str(np.random.default_rng(args.seed).choice(drive_generator.EFFECTS))
    if effect not in drive_generator.EFFECTS:
        known = ", ".join(drive_generator.EFFECTS)
        raise UsageError(f"--effect: {effect!r} is not a drive effect; known: {known}")
    if not args.name.replace("-", "").replace("_", "").isalnum():
        raise UsageError(f"--name: letters, digits, - and _ only, got {args.name[:40]!r}")
    case = drive_generator.write_case(args.out, args.answers, args.name, effect, args.seed, load_rover())
    print(f"wrote {case / 'recording.mcap'} (answer sealed in {args.answers})")
    return 0


def cmd_diagnose(args) -> int:
    from archimede_fidelity import plots
    from archimede_fidelity.candidates import select
    from archimede_fidelity.diagnosis import run_diagnosis
    from archimede_fidelity.events import EventError
    from archimede_fidelity.recording import RecordingError, load_recording

    if args.out is None:
        raise UsageError("--out: needed (the folder for fidelity.json and fidelity.png)")
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out: {args.out} exists and is not a folder")
    if args.drive is not None:
        return cmd_diagnose_drive(args)
    drive_only = [o for o, v in (("--resim", args.resim), ("--mode", args.mode), ("--model", args.model),
                                 ("--holdout-share", args.holdout_share), ("--terrain", args.terrain))
                  if v is not None]
    if drive_only:
        raise UsageError(f"{drive_only[0]}: only with --drive")
    names = [n.strip() for n in args.candidates.split(",") if n.strip()] if args.candidates else None
    try:
        candidates = select(names)
    except KeyError as exc:
        raise UsageError(f"--candidates: {exc.args[0]}") from None
    rover, overrides = _rover(args.overrides)
    path = args.reference or default_reference()
    if path is None:
        raise UsageError("--reference: needed (this install carries no experiment copy)")
    try:
        rec = load_recording(path, args.scenario)
        cals = [load_recording(c) for c in args.calibration or ()]
    except RecordingError as exc:
        raise UsageError(f"--reference/--calibration: {exc}") from None
    also = _also(args)
    progress = None if args.quiet else (lambda line: print(f"  {line}", flush=True))
    try:
        report = run_diagnosis(
            rec,
            candidates,
            rover=rover,
            duration=args.duration,
            rounds=args.rounds,
            budget=args.budget,
            holdout=args.holdout,
            calibrations=cals,
            calibration_rounds=args.calibration_rounds,
            overrides=overrides,
            progress=progress,
            also=also,
        )
    except (RecordingError, EventError) as exc:
        raise UsageError(f"the recording: {exc}") from None
    baseline, fits, labels = report.pop("_comparisons")
    write_json(args.out / "fidelity.json", report)
    series = [("model as described", baseline)]
    for k, comp in enumerate(fits):
        series.append(("+ " + " + ".join(labels[: k + 1]), comp))
    plots.plot_diagnosis(
        args.out / "fidelity.png",
        series,
        title=f"{rec.scenario.attitude} drop: model against {Path(rec.source).name}",
    )
    _print_report(report)
    print(f"wrote {args.out / 'fidelity.json'}, {args.out / 'fidelity.png'}")
    return 0


def _also(args) -> list:
    """The --also recordings with their calibrations (every --also-calibration goes with the one
    --also), loaded, or a UsageError naming what was wrong."""
    if args.also_calibration and len(args.also or ()) != 1:
        raise UsageError("--also-calibration: needs exactly one --also (whose set-up it calibrates)")
    if args.also and args.holdout:
        raise UsageError("--holdout: not with --also (the other recording is what the fit did not see)")
    from archimede_fidelity.recording import RecordingError, load_recording

    try:
        cals = [load_recording(c) for c in args.also_calibration or ()]
        return [(load_recording(a), cals) for a in args.also or ()]
    except RecordingError as exc:
        raise UsageError(f"--also/--also-calibration: {exc}") from None


def _resim_mode(folder: Path, drive: Path) -> str:
    """The mode a re-simulation of `drive` ran in, from its folder's resim.json."""
    from archimede_description.inputs import InputFileError, load_json

    try:
        report = load_json(folder / "resim.json" if folder.is_dir() else folder, "re-simulation report")
    except InputFileError as exc:
        raise UsageError(f"--resim: {exc}") from None
    if not isinstance(report, dict) or report.get("mode") not in ("bus", "motors"):
        raise UsageError(f"--resim: {folder} is not an `archimede resim` folder (no resim.json with a mode)")
    ran_on = Path(str(report.get("recording", "")))
    if ran_on.resolve() != drive.resolve():
        raise UsageError(f"--resim: {folder} re-simulated {ran_on}, not --drive {drive}")
    return report["mode"]


def cmd_diagnose_drive(args) -> int:
    from archimede_fidelity import plots
    from archimede_fidelity.drive_candidates import select_drive
    from archimede_fidelity.drive_diagnosis import fitted_file_about, run_drive_diagnosis
    from archimede_fidelity.drive_log import DriveLogError, read_drive
    from archimede_fidelity.resim import ResimError
    from archimede_fidelity.resim_cli import model_and_terrain
    from archimede_sim.plant.fitted import FittedModelError, write_fitted

    drop_only = [o for o, v in (("--reference", args.reference), ("--scenario", args.scenario),
                                ("--calibration", args.calibration), ("--holdout", args.holdout),
                                ("--also", args.also),
                                ("--set", args.overrides)) if v]
    if drop_only:
        raise UsageError(f"{drop_only[0]}: only for a drop (not with --drive)")
    names = [n.strip() for n in args.candidates.split(",") if n.strip()] if args.candidates else None
    try:
        candidates = select_drive(names)
    except KeyError as exc:
        raise UsageError(f"--candidates: {exc.args[0]}") from None
    mode = args.mode
    if args.resim is not None:
        mode = mode or _resim_mode(args.resim, args.drive)
    model, terrain = model_and_terrain(args.model, args.terrain)
    try:
        drive = read_drive(args.drive)
    except DriveLogError as exc:
        raise UsageError(f"--drive: {exc}") from None
    progress = None if args.quiet else (lambda line: print(f"  {line}", flush=True))
    try:
        report = run_drive_diagnosis(drive, candidates, mode=mode or "bus", model=model, rounds=args.rounds,
                                     budget=args.budget, holdout_share=args.holdout_share, progress=progress,
                                     terrain=terrain, terrain_name=args.terrain or "")
    except (ResimError, FittedModelError, ValueError) as exc:
        raise UsageError(f"--drive: {exc}") from None
    baseline, fits, labels = report.pop("_comparisons")
    fitted = report.pop("_fitted")
    write_json(args.out / "fidelity.json", report)
    write_fitted(args.out / "drive-model.json", fitted, **fitted_file_about(report))
    series = [("model as it started", baseline)]
    for k, comp in enumerate(fits):
        series.append(("+ " + " + ".join(labels[: k + 1]), comp))
    plots.plot_drive(args.out / "fidelity.png", series,
                     title=f"drive: model against {Path(drive.source).name}")
    _print_report(report)
    print(f"fitted model: {fitted.describe()}")
    print(f"wrote {args.out / 'fidelity.json'}, {args.out / 'fidelity.png'}, {args.out / 'drive-model.json'}")
    return 0


def _print_report(report: dict) -> None:
    fit = (report.get("calibration") or {}).get("fit")
    if fit:  # what the calibration drops re-tuned, before any round
        numbers = ", ".join(
            f"{c}.{n} {v:.4g}" for c, values in fit["adopted"].items() for n, v in values.items()
        )
        retuned = f"; re-tuned {numbers}" if numbers else ""
        print(f"calibration: {fit['verdict']} ({fit['runs']} runs){retuned}")
    for k, r in enumerate(report["rounds"], start=1):
        print(f"round {k}:")
        for finding in r["location"]["findings"]:
            print(f"  where: {finding}")
        print(f"  which: {r['verdict']}")
        if r["fit"]:
            f = r["fit"]
            vals = ", ".join(
                f"{n} {v:.4g} [{f['intervals'][n][0]:.3g}, {f['intervals'][n][1]:.3g}]"
                for n, v in f["values"].items()
            )
            print(
                f"  fit:   {f['candidate']} ({vals}; 95 %): chi^2 {f['chi2_before']:.4g} -> "
                f"{f['chi2_after']:.4g} "
                f"in {f['runs']} runs ({f['wall_s']:.1f} s)"
            )
    b, f = report["baseline"], report["final"]
    if "segments" in report:  # a drive: many channels, their RMS are in the report
        print(f"model as it started: chi^2/N {b['reduced_chi2']:.3g}")
        print(f"with the fitted physics: chi^2/N {f['reduced_chi2']:.3g} ({report['runs']} runs, "
              f"{report['wall_s']:.0f} s)")
        print(f"verdict: {report['verdict']}")
        return
    rms = lambda s: ", ".join(f"{c} {v * 1e3:.2f}" for c, v in s["rms"].items())  # noqa: E731
    print(f"model as described: chi^2/N {b['reduced_chi2']:.3g}, RMS {rms(b)} (mm or mrad)")
    print(
        f"with the fitted physics: chi^2/N {f['reduced_chi2']:.3g}, RMS {rms(f)} ({report['runs']} runs, "
        f"{report['wall_s']:.0f} s)"
    )
    if f.get("set_up"):  # the release as the fit puts it, against the scenario's or the recording's
        changes = (f"{k} {v['change'] * 1e3:+.2f} +- {v['sigma'] * 1e3:.2f}" for k, v in f["set_up"].items())
        print(f"set-up fitted: {', '.join(changes)} (mm or mrad)")
    print(f"verdict: {report['verdict']}")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        commands = {"make-case": cmd_make_case, "make-drive-case": cmd_make_drive_case}
        return commands.get(args.action, cmd_diagnose)(args)
    except UsageError as exc:
        print(f"archimede sim fidelity: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
