"""`archimede sim`: drop and obstacle runs and the Section 3.5 sweeps, to a folder.

(`archimede sim fidelity` is the archimede_fidelity package's, above this one; the stack's
command line routes it there.) The thin shell around the runners (`archimede_sim.studies.scenarios`),
the indices (`metrics`), the figures (`plots`) and the studies (`sweep`): it
parses and checks the arguments, runs, and writes every output atomically (a temporary file
renamed into place), so an interrupted run leaves either the previous file or none, never a
truncated one.

The files of `drop` and `obstacle` in --out DIR: archimede_sim.studies.run_files.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from archimede_description.arguments import (
    UsageError,
    finite_number,
    integer,
    non_negative_number,
    overridden_rover,
    parse_finite,
    parse_integer,
    positive_number,
)
from archimede_description.inputs import shown
from archimede_description.outputs import output_folder, write_json
from archimede_driver.scheduling import MAX_PRIORITY, RESPONDER_PRIORITY
from archimede_sim.plant.engine import LOCKSTEP_S
from archimede_sim.studies.reference import default_reference
from archimede_sim.studies.run_files import write_run
from archimede_sim.studies.scenarios import OBSTACLE_SPEEDS
from archimede_sim.studies.sweep import SWEEP_DAMPING_FACTORS, SWEEP_SHARPNESS_FACTORS

# Bounds of the solver options. The studies run 1 to 10 s; the time series of 600 s (one row per 1 ms
# control period) is already some 200 MB in memory. A fixed step above the 1 ms control period would
# be cut to it silently, one below 1e-7 s would take hours per simulated second; tolerances outside
# these make the adaptive integrators either stall or mean nothing.
MAX_DURATION = 600.0
STEP_RANGE = (1e-7, 1e-3)
RTOL_RANGE = (1e-10, 0.1)
ATOL_RANGE = (1e-14, 0.1)
MAX_WORLD = 1e6  # m: a start position beyond any terrain file (terrain.MAX_EXTENT)


def _speed(text: str) -> float:
    try:
        value = parse_finite("--speed", text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"--speed must be one of 0.34, 1, 2 (m/s), got {shown(text)}") \
            from None
    for allowed in OBSTACLE_SPEEDS:
        if abs(value - allowed) < 1e-9:
            return allowed
    raise argparse.ArgumentTypeError(f"--speed must be one of 0.34, 1, 2 (m/s), got {text!r}")


MAX_LIST = 100  # values in one --sharpness or --damping list: each is a row of drops


def _float_list(name: str):
    def parse(text: str) -> tuple[float, ...]:
        parts = text.split(",")
        if len(parts) > MAX_LIST:
            raise argparse.ArgumentTypeError(f"{name} takes at most {MAX_LIST} values, got {len(parts)}")
        return tuple(positive_number(name, high=1e6)(part.strip()) for part in parts)
    return parse


def _count(name: str, high: int = 10_000):
    def parse(text: str) -> int:
        return parse_integer(name, text, 1, high)
    return parse


def _add_solver_options(p: argparse.ArgumentParser, duration_default: float | None) -> None:
    p.add_argument("--out", required=True, type=output_folder("--out"), help="output folder (created)")
    from archimede_sim.model.integrators import DEFAULT_INTEGRATOR, INTEGRATORS
    from archimede_sim.studies.scenarios import AUTHORS_INTEGRATOR

    p.add_argument("--integrator", choices=INTEGRATORS,
                   help=f"integrator (see docs/sim-model.md; default {DEFAULT_INTEGRATOR}, with "
                        f"--authors-config {AUTHORS_INTEGRATOR}; rk45 is the paper's)")
    p.add_argument("--step", type=finite_number("--step", low=STEP_RANGE[0], high=STEP_RANGE[1], unit="s"),
                   help="step [s] of the fixed-step integrators (default: theirs)")
    p.add_argument("--rtol", type=finite_number("--rtol", low=RTOL_RANGE[0], high=RTOL_RANGE[1]),
                   help="relative tolerance (default: the integrator's)")
    p.add_argument("--atol", type=finite_number("--atol", low=ATOL_RANGE[0], high=ATOL_RANGE[1]),
                   help="absolute tolerance (default: the integrator's)")
    p.add_argument("--duration", type=positive_number("--duration", high=MAX_DURATION, unit="s"),
                   default=duration_default,
                   help="simulated time [s]" + (f" (default {duration_default})" if duration_default else ""))
    p.add_argument("--set", dest="overrides", action="append", metavar="KEY=VALUE",
                   help="override a rover-description number by its dotted key (repeatable)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="archimede sim", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True,
                                metavar="{drop,obstacle,sweep,terrains,serve}")

    drop = sub.add_parser("drop", help="the paper's drop test (Table 2 initial conditions)")
    drop.add_argument("--attitude", choices=("horizontal", "skewed"), default="horizontal")
    drop.add_argument("--authors-config", action="store_true",
                      help="the authors' drop-script configuration "
                           "(friction off, module damping, bogie angle)")
    drop.add_argument("--reference", type=Path, help="Time,Amplitude,Smoothed CSV of the left pin height")
    drop.add_argument("--fitted", type=Path,
                      help="a `sim fidelity` report (fidelity.json): run the model with what it fitted")
    _add_solver_options(drop, 1.0)

    obstacle = sub.add_parser("obstacle", help="the paper's case 2: driving over the trapezoid")
    obstacle.add_argument("--speed", type=_speed, required=True, help="0.34, 1 or 2 m/s")
    obstacle.add_argument("--terrain", type=Path, help="terrain JSON (default: the shipped trapezoid)")
    _add_solver_options(obstacle, None)

    sweep = sub.add_parser("sweep", help="Section 3.5: RMS over (f, c_q) and the preload band (Dask)")
    sweep.add_argument("--study", choices=("grid", "preload", "both"), default="both")
    sweep.add_argument("--sharpness", type=_float_list("--sharpness"),
                       help=f"comma-separated f values (default: the description's f times "
                            f"{', '.join(map(str, SWEEP_SHARPNESS_FACTORS))})")
    sweep.add_argument("--damping", type=_float_list("--damping"),
                       help=f"comma-separated c_q values [N m s/rad] (default: the description's c_q "
                            f"times {', '.join(map(str, SWEEP_DAMPING_FACTORS))})")
    sweep.add_argument("--samples", type=_count("--samples"), default=30, help="preload draws (default 30)")
    sweep.add_argument("--seed", type=integer("--seed", low=0, high=2**32 - 1), default=0,
                       help="seed of the preload draws (default 0)")
    sweep.add_argument("--authors-config", action="store_true", help="run every drop in the authors' config")
    sweep.add_argument("--reference", type=Path,
                       help="left-pin CSV for the RMS (default: the package's copy of the experiment)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_count("--workers", 256),
                       help="LocalCluster workers (default: all cores)")
    where.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--connect-timeout", type=positive_number("--connect-timeout", high=3600.0, unit="s"),
                       default=10.0,
                       help="seconds to wait for --scheduler (default 10)")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_solver_options(sweep, 1.0)

    terrains = sub.add_parser("terrains", help="regenerate the shipped terrain files")
    terrains.add_argument("--out", type=output_folder("--out"),
                          help="folder (default: the package's terrains/)")

    serve = sub.add_parser("serve", help="the simulated rover behind a fake bus on a pseudo-terminal, "
                                         "ground truth on ROS 2 (docs/sim-closed-loop.md)")
    serve.add_argument("--link", help="path to make a symlink to the pseudo-terminal (default: one of this "
                                      "process's own, printed at start)")
    serve.add_argument("--terrain", default="flat",
                       help="a shipped terrain's name or a terrain JSON file (default: flat)")
    for axis in ("x", "y"):
        where = finite_number(f"--{axis}", low=-MAX_WORLD, high=MAX_WORLD, unit="m")
        serve.add_argument(f"--{axis}", type=where, default=0.0, help=f"start {axis} of G in the terrain [m]")
    serve.add_argument("--rate", type=positive_number("--rate", high=1000.0, unit="Hz"), default=50.0,
                       help="ground-truth and IMU publishing rate [Hz of real time] (default 50)")
    serve.add_argument("--clock-rate", type=positive_number("--clock-rate", high=1000.0, unit="Hz"),
                       default=200.0, help="/clock messages per second of simulated time (default 200)")
    serve.add_argument("--priority", type=integer("--priority", low=0, high=MAX_PRIORITY),
                       default=RESPONDER_PRIORITY,
                       help=f"SCHED_FIFO priority of the bus's responder, 0 for normal scheduling (default "
                            f"{RESPONDER_PRIORITY}; refused without privileges, then normal)")
    serve.add_argument("--lockstep", type=non_negative_number("--lockstep", high=1.0, unit="s"),
                       default=LOCKSTEP_S,
                       help=f"the most simulated time the rover may run ahead of the driver's last packet "
                            f"(default {LOCKSTEP_S:g} s; 0: real time whatever the driver does)")
    from archimede_sim.model.integrators import COMPILED_LOOP, DEFAULT_INTEGRATOR

    serve.add_argument("--integrator", default=DEFAULT_INTEGRATOR, choices=COMPILED_LOOP,
                       help=f"integrator (default {DEFAULT_INTEGRATOR})")
    serve.add_argument("--model", default="",
                       help="a fitted model (what `sim fidelity` on a drive wrote, drive-model.json) to run "
                            "the rover with (default: the model as described)")
    return parser


# ------------------------------------------------------------------ commands

def _serve_terrain(spec: str):
    """A shipped terrain by name, else a terrain file."""
    from archimede_sim.studies.terrain import TerrainError, terrain_from_spec

    try:
        return terrain_from_spec(spec)
    except (TerrainError, OSError) as exc:
        raise UsageError(f"--terrain {spec!r}: {exc}") from None


def cmd_serve(args) -> int:
    """The simulated rover's engine behind a fake bus's responder process (`BusHost`), and the
    ground-truth node with /clock, until SIGINT or SIGTERM. The link appears only once the rover
    has settled, so a driver that opens it talks to a ready simulator."""
    import signal
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from archimede_description import load_rover
    from archimede_driver.bus_host import BusHost, default_link
    from archimede_driver.fakebus_server import engine_chunk
    from archimede_sim.plant import scenario_record
    from archimede_sim.plant.fitted import FittedModelError, build_engine, load_fitted
    from archimede_sim.plant.node import GroundTruthNode

    terrain = _serve_terrain(args.terrain)
    rover = load_rover()
    try:
        model = load_fitted(args.model) if args.model else None
        engine = build_engine(range(1, 9), model, rover=rover, terrain=terrain, start_xy=(args.x, args.y),
                              integrator=args.integrator)
    except FittedModelError as exc:
        raise UsageError(f"--model: {exc}") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    scenario = scenario_record.document(terrain=terrain, spec=args.terrain, start_xy=(args.x, args.y),
                                        integrator=args.integrator, lockstep_s=args.lockstep,
                                        rover=engine.rover, model=model)
    link = args.link or default_link("simbus")
    chunk = engine_chunk(engine.physics_step)
    if 0.0 < args.lockstep < chunk:
        raise UsageError(f"--lockstep must be 0 (off) or at least the engine's chunk, {chunk:g} s; got "
                         f"{args.lockstep:g}")
    host = BusHost(engine, engine.ids, engine.rover.motors.baudrate, link, chunk=chunk,
                   priority=args.priority, name="sim serve", lockstep=args.lockstep)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # The node first, then the engine: simulated time starts with /clock and the ground truth on the
    # graph, not the second or two rclpy and DDS take to come up (a recorder missed them, and the
    # stack saw /clock begin at 2 s).
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = GroundTruthNode(engine, host.runner, rate_hz=args.rate, clock_hz=args.clock_rate,
                           scenario=scenario)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def close_ros() -> None:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    try:
        host.start()
    except RuntimeError as exc:
        close_ros()
        raise UsageError(f"cannot serve on --link {link}: {exc}") from None
    code = 0
    try:
        print(f"sim serve: rover on {terrain.name or args.terrain} at ({args.x}, {args.y}) m, "
              f"{args.integrator}; /clock at {args.clock_rate:g} Hz (the stack runs on simulated time)"
              + (f"; fitted model: {model.describe()}" if model else ""), flush=True)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
            if not host.alive:
                print("sim serve: the bus's responder process died", flush=True)
                code = 1
                break
    finally:
        host.stop()
        pacing = host.runner.pacing
        torque_on = engine.torque_on
        print(f"sim serve: stopped at sim time {engine.time:.3f} s after {pacing.wall_s:.3f} s of real time "
              f"(behind by {pacing.lag_s:.3f} s), {torque_on} motors with torque on", flush=True)
        close_ros()
    return code


def _load_reference(path: Path | None):
    if path is None:
        return None
    from archimede_sim.studies.reference import ReferenceError, load_reference

    try:
        return load_reference(path)
    except ReferenceError as exc:
        raise UsageError(f"--reference: {exc}") from None


def _solver_kwargs(args) -> dict:
    from archimede_sim.studies.scenarios import drop_integrator

    integrator = args.integrator or drop_integrator(getattr(args, "authors_config", False))
    kwargs = {"integrator": integrator, "rtol": args.rtol, "atol": args.atol}
    if args.step is not None:
        kwargs["step"] = args.step
    return kwargs


def _load_fitted(path: Path | None):
    """The model variant a fidelity report (or a fitted-model file) fitted, extensions.Variant, and
    its plain form; none without a path."""
    from archimede_sim.model.extensions import Variant
    from archimede_sim.plant.fitted import FittedModelError, load_fitted

    if path is None:
        return Variant(), {}
    try:
        model = load_fitted(path)
    except FittedModelError as exc:
        raise UsageError(f"--fitted: {exc}") from None
    return model.variant, model.variant.as_dict()


def cmd_drop(args) -> int:
    overrides, rover = overridden_rover(args.overrides)
    reference = _load_reference(args.reference)
    fitted_model, fitted = _load_fitted(args.fitted)
    from archimede_sim.model.extensions import Variant
    from archimede_sim.studies.scenarios import run_drop

    setup = fitted_model.plus(Variant(overrides=overrides))  # --set on top of what was fitted
    result = run_drop(args.attitude, authors_config=args.authors_config, overrides=setup.overrides or None,
                      extensions=setup.extensions, extension_values=setup.extension_values,
                      duration=args.duration, **_solver_kwargs(args))
    settings = {"scenario": "drop", "attitude": args.attitude, "authors_config": args.authors_config,
                "duration": args.duration, "step": args.step, "overrides": overrides, "fitted": fitted}
    label = " (authors' configuration)" if args.authors_config else ""
    summary = write_run(args.out, result, settings, title=f"{args.attitude} drop{label}", reference=reference,
                        gravity=rover.ground.gravity)
    _report(args.out, summary)
    return 0


def cmd_obstacle(args) -> int:
    overrides, _ = overridden_rover(args.overrides)
    terrain = None
    if args.terrain is not None:
        from archimede_sim.studies.terrain import TerrainError, load_terrain

        try:
            terrain = load_terrain(args.terrain)
        except TerrainError as exc:
            raise UsageError(f"--terrain: {exc}") from None
    from archimede_sim.studies.scenarios import run_obstacle

    result = run_obstacle(args.speed, overrides=overrides or None, duration=args.duration, terrain=terrain,
                          **_solver_kwargs(args))
    settings = {"scenario": "obstacle", "speed": args.speed, "duration": float(result.sim_s),
                "step": args.step,
                "terrain": str(args.terrain) if args.terrain else "trapezoid_obstacle",
                "overrides": overrides}
    summary = write_run(args.out, result, settings, title=f"obstacle at {args.speed:g} m/s")
    _report(args.out, summary)
    return 0


def _plot_grid(out: Path, grid) -> None:
    from archimede_sim.studies import plots

    plots.plot_grid_map(out / "rms_map.png", grid.sharpness, grid.damping, grid.rms,
                        label="RMS of B_l z vs experiment", unit="mm", scale=1e3, best=grid.best)
    plots.plot_grid_map(out / "wall_time_map.png", grid.sharpness, grid.damping, grid.wall_s,
                        label="computation time", unit="s", scale=1.0)


def _plot_band(out: Path, band, reference, gravity: float) -> None:
    """The band, with the experiment aligned to the band's mean by the impact when both fall."""
    from archimede_sim.studies import plots
    from archimede_sim.studies.metrics import touchdown_time

    aligned = None
    if reference is not None and band.samples.shape[0]:
        try:
            shift = (touchdown_time(band.t, band.mean, gravity)
                     - touchdown_time(reference.t, reference.z, gravity))
            aligned = (reference.t + shift, reference.z)
        except ValueError:
            aligned = None  # too short a run to find its touchdown: the band alone
    plots.plot_band(out / "preload_band.png", band.t, band.mean, band.std, samples=band.samples,
                    reference=aligned,
                    title=f"left pin under preload uncertainty ({band.samples.shape[0]} drops)")


def cmd_sweep(args) -> int:
    from archimede_sim.studies import sweep

    overrides, rover = overridden_rover(args.overrides)
    sharpness = args.sharpness or tuple(k * rover.s_structure.sharpness for k in SWEEP_SHARPNESS_FACTORS)
    damping = args.damping or tuple(k * rover.s_structure.damping for k in SWEEP_DAMPING_FACTORS)
    reference_path = args.reference or default_reference()
    if args.study in ("grid", "both") and reference_path is None:
        raise UsageError("--reference: needed for the grid study (this install carries no experiment copy)")
    reference = _load_reference(reference_path) if reference_path else None
    settings = sweep.RunSettings(authors_config=args.authors_config, duration=args.duration,
                                 overrides=overrides, **_solver_kwargs(args))
    results: dict = {"settings": {"authors_config": args.authors_config, "duration": args.duration,
                                  "overrides": overrides, **_solver_kwargs(args),
                                  "reference": str(reference_path) if reference_path else None}}
    progress = not args.no_progress
    with contextlib.ExitStack() as stack:
        try:
            client = stack.enter_context(
                sweep.dask_client(args.workers, args.scheduler, connect_timeout=args.connect_timeout))
        except sweep.SchedulerError as exc:
            raise UsageError(f"--scheduler: {exc}") from None
        results["settings"]["scheduler"] = client.scheduler.address
        if args.study in ("grid", "both"):
            grid = sweep.grid_study(client, sharpness, damping, reference, settings, progress)
            results["grid"] = grid.as_dict()
            _plot_grid(args.out, grid)
        if args.study in ("preload", "both"):
            band = sweep.preload_study(client, args.samples, args.seed, settings, progress=progress)
            results["preload"] = band.as_dict()
            _plot_band(args.out, band, reference, rover.ground.gravity)
    write_json(args.out / "sweep.json", results)
    if "grid" in results:
        best = results["grid"]["best"]
        print("grid: " + ("every run failed" if best is None else
                          f"lowest RMS {best['rms_m'] * 1e3:.2f} mm at f = {best['sharpness']:g}, "
                          f"c_q = {best['damping']:g}"))
    if "preload" in results:
        print(f"preload: {results['preload']['ok']} of {args.samples} drops, largest 1-sigma of the "
              f"left pin {results['preload']['max_std_m'] or 0.0:.4g} m")
    print(f"wrote {args.out / 'sweep.json'} and its plots")
    return 0


def cmd_terrains(args) -> int:
    from archimede_sim.studies.terrain import write_shipped_terrains

    for path in write_shipped_terrains(args.out):
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    return 0


def _report(out: Path, summary: dict) -> None:
    line = (f"{summary['sim_s']:.3g} s simulated in {summary['wall_s']:.3g} s "
            f"({summary['real_time_factor']:.3g} x real time, {summary['integrator']})")
    if "indices" in summary:
        idx = summary["indices"]
        line += (f"; at-rest error {idx['at_rest_error'] * 100:+.2f} %, deflection error "
                 f"{idx['deflection_error'] * 100:+.2f} %, RMS {idx['rms'] * 1e3:.2f} mm")
    if "indices_marker" in summary:
        idx = summary["indices_marker"]
        line += (f"; marker {idx['marker_offset'] * 1e3:.1f} mm below B_l (release heights): at-rest "
                 f"error {idx['at_rest_error'] * 100:+.2f} %, RMS {idx['rms'] * 1e3:.2f} mm")
    print(line)
    print(f"wrote {out / 'timeseries.csv'}, {out / 'summary.json'}, {out / 'plot.png'}")


def serve_main(argv: list[str] | None = None) -> int:
    """The `sim_serve` executable the launcher starts: `archimede sim serve` by another name."""
    return main(["serve", *(sys.argv[1:] if argv is None else argv)])


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed the message naming the argument
        return int(exc.code or 0)

    commands = {"drop": cmd_drop, "obstacle": cmd_obstacle, "sweep": cmd_sweep, "terrains": cmd_terrains,
                "serve": cmd_serve}
    from archimede_description import DescriptionError

    try:
        return commands[args.command](args)
    except (UsageError, DescriptionError) as exc:  # DescriptionError: the rover file in use is bad
        print(f"archimede sim {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
