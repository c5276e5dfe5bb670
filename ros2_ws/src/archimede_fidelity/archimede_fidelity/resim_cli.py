"""`archimede resim RUN.mcap --out DIR`: a recorded drive re-simulated and compared (docs/resim.md).

  DIR/<run>.resim.mcap  the re-simulated topics under /resim/ (same types), on the recording's clocks
  DIR/resim.json        what ran (mode, set-up, start, model, time base, notes), the segments, every
                        channel's errors overall and per segment, the features, the timing
  DIR/resim.png         the path, heading, wheel speeds, steering, drive effort, yaw rate
Exit 0; 1 when nothing could be compared or the re-simulated pose ends beyond --tolerance of the
recorded one; 2 for a bad argument or a recording that cannot be re-simulated (named), before any
file is written.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from archimede_description.arguments import UsageError, positive_number
from archimede_description.outputs import output_folder, write_json

MAX_TOLERANCE_M = 1000.0


def build_parser() -> argparse.ArgumentParser:
    from archimede_fidelity.drive_loop import MODES

    p = argparse.ArgumentParser(prog="archimede resim", description=__doc__.split("\n")[0].split(": ", 1)[1])
    p.add_argument("recording", type=Path, help="a drive recording of this stack (.mcap)")
    p.add_argument("--out", required=True, type=output_folder("--out"), help="output folder (created)")
    p.add_argument(
        "--mode",
        choices=MODES,
        default="bus",
        help="bus (default): the recorded commands through the kinematics and driver cores and the "
        "bus, as the live loop; motors: the recorded wheel commands straight into the motors",
    )
    p.add_argument(
        "--model",
        type=Path,
        help="a fitted model (drive-model.json from `sim fidelity --drive`) to run instead of the "
        "recording's own",
    )
    p.add_argument(
        "--terrain",
        help="the ground to re-simulate on: flat, a shipped terrain's name or a terrain JSON file; "
        "needed for a recording without the simulator's set-up (of the rover itself), and over the "
        "recorded terrain otherwise (a what-if, said in the report)",
    )
    p.add_argument(
        "--tolerance",
        type=positive_number("--tolerance", high=MAX_TOLERANCE_M, unit="m"),
        help="exit 1 when the re-simulated pose ends further than this from the recorded one "
        "(ground truth, else odometry) [m]",
    )
    p.add_argument("--quiet", action="store_true", help="only the verdict line")
    return p


def end_error(comp) -> tuple[str, float] | None:
    """(which, metres): how far apart the recorded and re-simulated poses are at the last recorded
    moment both cover, on ground truth where recorded, else odometry."""
    import numpy as np

    for group in ("ground_truth", "odom"):
        rec = getattr(comp.setting.drive, group)
        sim = comp.raw.get(group)
        if rec is None or sim is None or not len(rec) or len(sim) < 2:
            continue
        t = min(float(rec.t[-1]), float(sim.t[-1]), comp.setting.end)
        ex = np.interp(t, sim.t, sim.values["x"]) - np.interp(t, rec.t, rec.values["x"])
        ey = np.interp(t, sim.t, sim.values["y"]) - np.interp(t, rec.t, rec.values["y"])
        return group, float(math.hypot(ex, ey))
    return None


def model_and_terrain(model: Path | None, terrain: str | None) -> tuple:
    """(fitted model or None, terrain) of a drive's re-simulation from --model and --terrain (the
    `archimede resim` and `sim fidelity --drive` options), or a UsageError naming the bad one."""
    from archimede_fidelity.resim import ResimError, terrain_named
    from archimede_sim.plant.fitted import FittedModelError, load_fitted

    try:
        fitted = load_fitted(model) if model is not None else None
    except FittedModelError as exc:
        raise UsageError(f"--model: {exc}") from None
    try:
        ground = terrain_named(terrain)
    except ResimError as exc:
        raise UsageError(str(exc)) from None
    return fitted, ground


def run(args) -> int:
    import time

    from archimede_description import DescriptionError
    from archimede_fidelity import plots, resim_bag
    from archimede_fidelity.drive_compare import setting_for_drive
    from archimede_fidelity.drive_log import DriveLogError, read_drive
    from archimede_fidelity.resim import ResimError, resimulate
    from archimede_kinematics.model import model_from_rover
    from archimede_sim.plant.fitted import FittedModelError

    start = time.perf_counter()
    model, terrain = model_and_terrain(args.model, args.terrain)
    try:
        drive = read_drive(args.recording)
        read_s = time.perf_counter() - start
        result = resimulate(
            drive, mode=args.mode, model=model, terrain=terrain, terrain_name=args.terrain or ""
        )
    except (DriveLogError, ResimError, FittedModelError) as exc:
        raise UsageError(str(exc)) from None
    except DescriptionError as exc:  # a fitted model's override the recorded rover does not have
        raise UsageError(f"--model: {exc}" if model is not None else str(exc)) from None
    rover = drive.scenario.rover if drive.scenario is not None else None
    if rover is None:
        from archimede_description import load_rover

        rover = load_rover()
    kin = model_from_rover(rover)
    # the commands the kinematics re-computed are compared, but not weighed with the physics: they
    # answer what the loop did, not how the rover moved
    setting = setting_for_drive(
        drive, result.outputs, kin, start=result.start, end=result.end, exclude=("command",)
    )
    comp = setting.compare_run(None, result.outputs)
    location = setting.locate(comp)
    errors = comp.errors()
    commands = setting_for_drive(
        drive, result.outputs, kin, start=result.start, end=result.end, channels=["command"]
    )
    if commands.channels:
        errors.update(commands.compare_run(None, result.outputs).errors())
    stem = Path(args.recording).stem
    bag = args.out / f"{stem}.resim.mcap"
    if bag.exists():
        bag.unlink()  # this folder's previous re-simulation: the writer never overwrites
    about = {
        "recording": str(args.recording),
        "mode": args.mode,
        "model": result.model,
        "time_base": drive.time_base,
    }
    counts = resim_bag.write_resim_bag(bag, drive, result, about)
    ending = end_error(comp)
    report = {
        "recording": str(args.recording),
        "mode": args.mode,
        "mode_means": (
            "the recorded commands through the kinematics and driver cores and the bus, as the live loop"
            if args.mode == "bus"
            else "the recorded wheel commands straight into the motors' "
            "goal registers (no kinematics, no driver cycle)"
        ),
        "time_base": drive.time_base,
        "stamp_shifts": drive.stamp_shifts,
        "notes": drive.notes + result.notes,
        "setup": result.setup,
        "initial": result.initial,
        "model": result.model,
        "rates": result.rates,
        "window": {"start": result.start, "end": result.end},
        "segments": [seg.as_dict() for seg in setting.segments],
        "channels": errors,
        "reduced_chi2": comp.reduced,
        "features": location.features,
        "findings": location.findings,
        "end_position_error": {"from": ending[0], "metres": ending[1]} if ending else None,
        "outputs": {"mcap": str(bag), "topics": counts},
        "timing": {
            "read_s": read_s,
            "resim_wall_s": result.wall_s,
            "resim_cpu_s": result.cpu_s,
            "simulated_s": result.end - result.start,
            "real_time_factor": (result.end - result.start) / result.wall_s if result.wall_s else None,
        },
    }
    write_json(args.out / "resim.json", report)
    plots.plot_drive(
        args.out / "resim.png",
        [(f"re-simulated ({args.mode})", comp)],
        title=f"{Path(args.recording).name} re-simulated ({args.mode})",
    )
    if not args.quiet:
        print(
            f"re-simulated {result.end - result.start:.2f} s of {args.recording} ({args.mode}) in "
            f"{result.wall_s:.2f} s; time base: {drive.time_base}"
        )
        for note in report["notes"]:
            print(f"  note: {note}")
        print("  segments: " + ", ".join(f"{s.kind} {s.start:.2f}-{s.end:.2f}" for s in setting.segments))
        for name in _headline(report["channels"]):
            e = report["channels"][name]
            print(f"  {name:<28} RMS {e['rms']:.4g} {e['unit']}, largest {e['max_abs']:.4g}")
        for finding in location.findings:
            print(f"  where: {finding}")
        print(f"wrote {bag}, {args.out / 'resim.json'}, {args.out / 'resim.png'}")
    if not comp.setting.channels:
        print(
            "archimede resim: nothing to compare: the recording and the re-simulation share no channel",
            file=sys.stderr,
        )
        return 1
    if ending is None:
        print("verdict: compared, but no pose (ground truth or odometry) to end on")
        return 1 if args.tolerance is not None else 0
    line = f"verdict: the re-simulated pose ends {ending[1] * 1e3:.1f} mm from the recorded {ending[0]}"
    if args.tolerance is not None and not ending[1] <= args.tolerance:
        print(line + f", beyond --tolerance {args.tolerance:g} m")
        return 1
    print(line + (f", within --tolerance {args.tolerance:g} m" if args.tolerance is not None else ""))
    return 0


def _headline(channels: dict) -> list[str]:
    wanted = (
        "truth.x",
        "truth.y",
        "truth.yaw",
        "odom.x",
        "odom.yaw",
        "joint.wheel_fl.velocity",
        "joint.steer_fl.position",
        "joint.wheel_fl.effort",
        "imu.wz",
    )
    return [c for c in wanted if c in channels and channels[c]["rms"] is not None]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return run(args)
    except UsageError as exc:
        print(f"archimede resim: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
