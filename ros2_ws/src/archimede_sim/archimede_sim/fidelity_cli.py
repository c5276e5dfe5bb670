"""`archimede sim fidelity`: the thin shell around archimede_sim.fidelity and .identify for the drop test.

Outputs in --out DIR (each written atomically):
  fidelity.json  the baseline's location (phases, features, findings), every round's candidates
                 with their grid trials, the verdict, the fit (values, RMS before/after, runs, wall
                 time), and the paper's indices of the model before and after
  fidelity.png   the recording against the model before and after each round, phases shaded
"""

from __future__ import annotations

import time
from pathlib import Path

from archimede_sim.cli import (
    UsageError,
    _count,
    _load_reference,
    _overridden,
    _solver_kwargs,
    default_reference,
    write_json,
)


def add_parser(sub, add_solver_options) -> None:
    from archimede_sim.candidates import CANDIDATES

    p = sub.add_parser("fidelity", help="where the drop differs from a real recording, which physics the "
                                        "model left out, fitted (docs/fidelity.md)")
    p.add_argument("--reference", type=Path,
                   help="left-pin CSV of a real drop (default: the package's copy of the experiment)")
    p.add_argument("--attitude", choices=("horizontal", "skewed"), default="horizontal")
    p.add_argument("--authors-config", action="store_true",
                   help="start from the authors' drop-script configuration")
    p.add_argument("--candidates", help=f"comma-separated candidates (default all: {', '.join(CANDIDATES)})")
    p.add_argument("--rounds", type=_count("--rounds"), default=3,
                   help="locate-diagnose-fit rounds, each adding one candidate (default 3)")
    p.add_argument("--budget", type=_count("--budget"), default=40, help="runs per fit (default 40)")
    p.add_argument("--holdout", choices=("rebound", "settling", "rest"),
                   help="hold the recording out of every fit from this phase on, and report how well "
                        "the fitted model predicts it")
    p.add_argument("--quiet", action="store_true", help="no line per run")
    add_solver_options(p, 1.0)


def _candidates(spec: str | None):
    from archimede_sim.candidates import select

    names = [n.strip() for n in spec.split(",") if n.strip()] if spec else None
    try:
        return select(names)
    except KeyError as exc:
        raise UsageError(f"--candidates: {exc.args[0]}") from None


def cmd_fidelity(args) -> int:
    from archimede_sim import fidelity, identify, metrics, plots
    from archimede_sim.candidates import Setup

    candidates = _candidates(args.candidates)
    overrides, rover = _overridden(args.overrides)
    if args.reference is None and args.attitude != "horizontal":
        raise UsageError(f"--reference: needed for a {args.attitude} drop (the package's recording is the "
                         "horizontal one)")
    reference_path = args.reference or default_reference()
    if reference_path is None:
        raise UsageError("--reference: needed (this install carries no experiment copy)")
    reference = _load_reference(reference_path)
    gravity = rover.ground.gravity
    base_run = fidelity.drop_runner(attitude=args.attitude, authors_config=args.authors_config,
                                    duration=args.duration, solver=_solver_kwargs(args))

    def run(setup):  # the command line's --set overrides under every candidate's
        return base_run(Setup(overrides=dict(overrides)).plus(setup))

    start = time.perf_counter()
    t, z = run(Setup())
    try:
        offset = metrics.marker_offset(t, z, reference.t, reference.z, gravity)
        phases = fidelity.drop_phases(reference.t, reference.z, gravity)
    except ValueError as exc:
        raise UsageError(f"--reference: {exc}") from None
    holdout_from = next((p.start for p in phases if p.name == args.holdout), None)
    if holdout_from is not None and holdout_from >= args.duration:
        raise UsageError(f"--holdout {args.holdout}: that phase starts at {holdout_from:.3f} s, after the "
                         f"{args.duration} s window")
    evaluator = identify.Evaluator(run, rover, reference.t, reference.z, window_end=args.duration,
                                   offset=offset, phases=phases, gravity=gravity, holdout_from=holdout_from)
    progress = None if args.quiet else (lambda line: print(f"  {line}", flush=True))
    baseline, rounds = identify.improve(evaluator, candidates, rounds=args.rounds, budget=args.budget,
                                        progress=progress)
    wall = time.perf_counter() - start
    final, fitted = identify.outcome(baseline, rounds)
    report = {
        "settings": {"reference": str(reference_path), "attitude": args.attitude,
                     "authors_config": args.authors_config, "window_end": args.duration,
                     "candidates": [c.name for c in candidates], "rounds": args.rounds, "budget": args.budget,
                     "holdout": args.holdout, "holdout_from": holdout_from,
                     "overrides": overrides, **_solver_kwargs(args)},
        "marker_offset": offset,
        "baseline": {"rms": baseline.rms, "shift": baseline.shift, "holdout_rms": baseline.holdout_rms,
                     "indices": fidelity.indices(baseline, reference.t, reference.z, gravity)},
        "rounds": [r.as_dict() for r in rounds],
        "final": {"rms": final.rms, "shift": final.shift, "holdout_rms": final.holdout_rms,
                  "fitted": fitted,
                  "indices": fidelity.indices(final, reference.t, reference.z, gravity),
                  "phases": final.phase_errors()},
        "runs": evaluator.runs, "wall_s": wall, "run_wall_s": evaluator.wall_s,
    }
    out = args.out
    write_json(out / "fidelity.json", report)
    series = [("model as described", baseline.t_series, baseline.z_series, baseline.shift)]
    added = []
    for r in rounds:
        if r.adopted:
            added.append(r.fit.candidate)
            c = r.fit.comparison
            series.append(("+ " + " + ".join(added), c.t_series, c.z_series, c.shift))
    label = " (authors' configuration)" if args.authors_config else ""
    plots.plot_fidelity(out / "fidelity.png", reference.t, reference.z, series, phases,
                        title=f"{args.attitude} drop{label}: model against the recording")
    _print_report(report, rounds)
    print(f"wrote {out / 'fidelity.json'}, {out / 'fidelity.png'}")
    return 0


def _print_report(report: dict, rounds) -> None:
    for k, r in enumerate(rounds, start=1):
        print(f"round {k}:")
        for finding in r.location.findings:
            print(f"  where: {finding}")
        print(f"  which: {r.verdict['text']}")
        if r.fit:
            v = ", ".join(f"{name} {value:.4g}" for name, value in r.fit.values.items())
            print(f"  fit:   {r.fit.candidate} ({v}): RMS {r.fit.rms_before * 1e3:.2f} -> "
                  f"{r.fit.rms_after * 1e3:.2f} mm in {r.fit.runs} runs ({r.fit.wall_s:.1f} s)")
    b, f = report["baseline"]["indices"], report["final"]["indices"]
    print(f"model as described: RMS {report['baseline']['rms'] * 1e3:.2f} mm, deflection error "
          f"{b['deflection_error'] * 100:+.1f} %, at-rest error {b['at_rest_error'] * 100:+.2f} %")
    print(f"with the fitted physics: RMS {report['final']['rms'] * 1e3:.2f} mm, deflection error "
          f"{f['deflection_error'] * 100:+.1f} %, at-rest error {f['at_rest_error'] * 100:+.2f} % "
          f"({report['runs']} runs, {report['wall_s']:.1f} s)")
    held, held_before = report["final"]["holdout_rms"], report["baseline"]["holdout_rms"]
    if held is not None:
        print(f"held out from the {report['settings']['holdout']} phase on (no fit saw it): RMS "
              f"{held_before * 1e3:.2f} -> {held * 1e3:.2f} mm")


__all__ = ["add_parser", "cmd_fidelity"]
