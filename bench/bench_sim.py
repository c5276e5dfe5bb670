"""Simulator benchmark: derivation and build, per-call costs, integrators on the drop, obstacle run.

Run: scripts/run.sh python bench/bench_sim.py [--sections a,b] [--baseline REV]
(writes bench/results/sim.json and prints it; --sections reruns some sections into the existing file).
Every speed figure comes with an in-run baseline (the same M and F through sympy's lambdify with
CSE and numpy, as a pure-Python implementation would do; a previous revision of the simulator built
from git and run beside the current one) so figures can be read as ratios; the accuracy of each
integrator is the bogie pins' largest deviation from a tight-tolerance run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from _results import publish

RESULTS = Path(__file__).resolve().parent / "results" / "sim.json"
REPO = Path(__file__).resolve().parent.parent
SLOW = ("rk45", "radau", "rk4")  # run once
# The simulator before issue 9 item 7's fourth round (main at 8703e15; before the round's first, aff8d0c;
# before issue 9's first speed work, dense solves and one tolerance pair for every configuration, 6ffef6f).
# `against_previous` runs it (its packages exported from git, in a process of their own, with their own
# defaults) beside the current one.
BASELINE_REVISION = "8703e15"
# Issue 9 item 7's target for every shipped configuration: this many times real time, both pins within
# this much of the tight reference.
TARGET_REAL_TIME_FACTOR = 10.0
TARGET_PIN_ERROR_M = 0.5e-3
BASELINE_PACKAGES = ("archimede_description", "archimede_driver", "archimede_sim")
REPEATS = 5  # interleaved runs of each configuration with each runtime (medians; the machine is shared)


def _best(fn, repeat=5, number=1):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


def cold_start(out: dict):
    """Fresh derivation + code generation, then a compile into an empty cache."""
    from archimede_sim.model import derive
    from archimede_sim.model import runtime as model

    with tempfile.TemporaryDirectory() as tmp:
        figures = derive.generate(Path(tmp) / "archimede_model.c")
        os.environ["ARCHIMEDE_CACHE"] = tmp
        t = time.perf_counter()
        model.build_library()
        build_s = time.perf_counter() - t
        del os.environ["ARCHIMEDE_CACHE"]
    out["cold"] = {"derive_s": figures["derive_s"], "codegen_s": figures["codegen_s"], "build_s": build_s,
                   "total_s": figures["derive_s"] + figures["codegen_s"] + build_s, "ops": figures["ops"]}


def warm_start(out: dict):
    """A new process that imports the package, finds the cached library and is ready to run."""
    code = ("import time; t = time.perf_counter(); from archimede_sim.studies.scenarios import drop_model; "
            "drop_model(); print(time.perf_counter() - t)")
    t = time.perf_counter()
    inner = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 check=True).stdout.strip())
    out["warm_start"] = {"process_s": time.perf_counter() - t, "import_and_model_s": inner}


def per_call(out: dict):
    import sympy as sm

    from archimede_sim.model import derive
    from archimede_sim.studies.scenarios import drop_model

    m, x0 = drop_model()
    x_air = x0.copy()
    x_ground = x0.copy()
    x_ground[2] = 0.2
    n = 2000

    h, stats = np.array([1e-4, 1.0]), np.zeros(3, dtype=np.int64)
    solver = m.solver(1e-3, 1e-6, h, stats, sub=n, step=1e-9)  # n fixed steps of 1 ns

    def c_rhs(x, model=m):
        y = x.copy()
        return _best(lambda: model.advance("rk4", y, 0.0, n * 1e-9, solver), repeat=5) / (4 * n)

    def c_implicit(x):
        y = x.copy()
        return _best(lambda: m.advance("implicit_euler", y, 0.0, n * 1e-9, solver), repeat=5) / n

    calls = {
        "rhs_no_contact_us": c_rhs(x_air) * 1e6,
        "rhs_4_wheels_in_contact_us": c_rhs(x_ground) * 1e6,
        "implicit_euler_step_us": c_implicit(x_ground) * 1e6,
        "python_wrapper_rhs_us": _best(lambda: m.rhs(0.0, x_ground), number=2000) * 1e6,
        "python_mass_and_force_us": _best(lambda: m.mass_and_force(x_ground), number=2000) * 1e6,
    }
    # What an extension costs: the same RHS with a compiled extension (the hub compliance, a spring
    # and damper on four joints) in the same run.
    from archimede_sim.model.extensions import steer_hub_compliance

    m_ext, _ = drop_model(extensions=(steer_hub_compliance(),))
    calls["rhs_with_extension_us"] = c_rhs(x_ground, m_ext) * 1e6
    calls["extension_overhead_ratio"] = calls["rhs_with_extension_us"] / calls["rhs_4_wheels_in_contact_us"]
    M, f = m.mass_and_force(x_ground)
    calls["numpy_solve_23_us"] = _best(lambda: np.linalg.solve(M, f), number=2000) * 1e6
    # Baseline: the same M and F lambdified with CSE to numpy (a pure-Python implementation).
    t = time.perf_counter()
    model, funcs = derive.derive()
    exprs = derive._plain(funcs["mass_forcing"], model)
    q = sm.symbols("q[0:23]")
    u = sm.symbols("u[0:23]")
    p = sm.symbols(f"p[0:{len(derive.PARAMETERS)}]")
    mapping = {sm.Symbol(f"q[{i}]", real=True): q[i] for i in range(23)}
    mapping.update({sm.Symbol(f"u[{i}]", real=True): u[i] for i in range(23)})
    mapping.update({sm.Symbol(f"p[{i}]", real=True): p[i] for i in range(len(p))})
    exprs = [e.xreplace(mapping) for e in exprs]
    fn = sm.lambdify([q, u, p], exprs, modules="numpy", cse=True)
    calls["baseline_lambdify_build_s"] = time.perf_counter() - t
    qv, uv, pv = list(x_ground[:23]), list(x_ground[23:]), list(m.p)
    calls["baseline_lambdify_mass_forcing_us"] = _best(lambda: fn(qv, uv, pv), number=200) * 1e6
    calls["speedup_rhs_vs_lambdify_mass_forcing"] = (calls["baseline_lambdify_mass_forcing_us"]
                                                     / calls["rhs_4_wheels_in_contact_us"])
    out["per_call"] = calls


def drop_integrators(out: dict):
    from archimede_sim.model.integrators import DEFAULT_INTEGRATOR, tolerances
    from archimede_sim.studies.scenarios import run_drop

    reference = run_drop(integrator="dopri5", rtol=1e-8, atol=1e-10)
    rows = {"reference": {"integrator": "dopri5", "rtol": 1e-8, "atol": 1e-10, "wall_s": reference.wall_s}}
    cases = [
        ("rk45", {"rtol": 1e-3}), ("dopri5", {"rtol": 1e-3}), ("dopri5", {"rtol": 1e-4, "atol": 1e-7}),
        ("radau", {"rtol": 1e-3}), ("implicit_euler", {"step": 1e-4}), ("implicit_euler", {"step": 5e-5}),
        ("rosenbrock2", {}), ("rosenbrock2", {"rtol": 1e-3, "atol": 3e-4}), ("ros34pw2", {}),
        ("ros34pw2", {"rtol": 1e-3, "atol": 2e-4}), ("rk4", {"step": 1e-5}),
    ]
    for name, kw in cases:
        # best of three: the machine is shared, the minimum is the run least disturbed
        result = min((run_drop(integrator=name, **kw) for _ in range(1 if name in SLOW else 3)),
                     key=lambda r: r.wall_s)
        error = float(np.max(np.abs(result.channels["Bl_z"] - reference.channels["Bl_z"])))
        label = name + "".join(f"_{k}{v:g}" for k, v in kw.items())
        rows[label] = {"wall_s": result.wall_s, "real_time_factor": result.real_time_factor,
                       "left_pin_max_error_m": error, "rhs_evaluations": result.info["rhs_evaluations"],
                       "rtol": result.rtol, "atol": result.atol, **kw}
        if name in ("rosenbrock2", "ros34pw2"):
            rows[label].update(accepted_steps=result.info["accepted_steps"],
                               rejected_steps=result.info["rejected_steps"])
        print(label, rows[label], flush=True)
    # The target (10 x real time, 0.5 mm) against same-run baselines: ROS2 and implicit Euler at
    # 1e-4 s, interleaved with the default integrator so all see the same machine load.
    runs = [(run_drop(integrator="implicit_euler", step=1e-4).wall_s,
             run_drop(integrator="rosenbrock2").wall_s, run_drop().wall_s) for _ in range(5)]
    rows["default_wall_ratios"] = {
        "integrator": DEFAULT_INTEGRATOR,
        "vs_implicit_euler_1e-4_median": float(np.median([d / e for e, _, d in runs])),
        "vs_rosenbrock2_median": float(np.median([d / r for _, r, d in runs])),
        "runs_s": runs, "load_average": list(os.getloadavg())}
    # Robustness of the accuracy: the default's tolerances scaled by 0.7, 1 and 1.4 each.
    rtol, atol = tolerances(DEFAULT_INTEGRATOR, None, None)
    errors = [_max_deviation(run_drop(rtol=rtol * a, atol=atol * b), reference, "Bl_z")
              for a in (0.7, 1.0, 1.4) for b in (0.7, 1.0, 1.4)]
    rows["default_tolerance_neighbourhood"] = {"left_pin_max_error_m": max(errors), "errors_m": errors}
    # The authors' configuration has its own defaults (scenarios.AUTHORS_TOLERANCES): the same check
    # against its own reference, on both pins.
    from archimede_sim.studies.scenarios import authors_tolerances

    for attitude in ("horizontal", "skewed"):
        authors_ref = run_drop(attitude, authors_config=True, integrator="dopri5", rtol=1e-8, atol=1e-10)
        for integrator, suffix in ((DEFAULT_INTEGRATOR, ""), ("rosenbrock4", "_rosenbrock4")):
            rtol, atol = authors_tolerances(integrator)
            runs = [run_drop(attitude, authors_config=True, integrator=integrator, rtol=rtol * a,
                             atol=atol * b) for a in (0.7, 1.0, 1.4) for b in (0.7, 1.0, 1.4)]
            errors = [max(_max_deviation(r, authors_ref, pin) for pin in ("Bl_z", "Br_z")) for r in runs]
            rows[f"authors_config_tolerance_neighbourhood_{attitude}{suffix}"] = {
                "integrator": integrator, "rtol": rtol, "atol": atol, "pin_max_error_m": max(errors),
                "errors_m": errors,
                "steps_centre": runs[4].info["accepted_steps"] + runs[4].info["rejected_steps"],
                "rhs_evaluations_centre": runs[4].info["rhs_evaluations"]}
    out["drop_1s_horizontal"] = rows


def _max_deviation(result, reference, channel: str) -> float:
    return float(np.max(np.abs(result.channels[channel] - reference.channels[channel])))


def obstacle(out: dict):
    from archimede_sim.studies.scenarios import run_obstacle

    reference = run_obstacle(2.0, integrator="dopri5", rtol=1e-7, atol=1e-9)
    rows = {"reference": {"integrator": "dopri5", "rtol": 1e-7, "atol": 1e-9, "wall_s": reference.wall_s}}
    for name, kw in (("implicit_euler", {}), ("implicit_euler", {"step": 1e-4}), ("rosenbrock2", {}),
                     ("ros34pw2", {}), ("dopri5", {"rtol": 1e-3})):
        result = min((run_obstacle(2.0, integrator=name, **kw) for _ in range(3)), key=lambda r: r.wall_s)
        name = name + "".join(f"_{k}{v:g}" for k, v in kw.items())
        rows[name] = {"wall_s": result.wall_s, "sim_s": result.sim_s,
                      "real_time_factor": result.real_time_factor,
                      "right_pin_rise_m": float(result.channels["Br_z"].max() - result.channels["Br_z"][0]),
                      **{f"{pin}_max_error_m": _max_deviation(result, reference, pin)
                         for pin in ("Bl_z", "Br_z", "G_z")},
                      **kw}
    out["obstacle_2mps"] = rows


# Run in the previous revision's process: its configurations at their defaults, one per request line.
_WORKER = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
import bench_sim
runs = {name: run for name, run, _, _ in bench_sim._configurations()}
for line in sys.stdin:
    r = runs[line.strip()]()
    print(json.dumps({"wall_s": r.wall_s, "sim_s": r.sim_s, "rtol": r.rtol, "atol": r.atol,
                      "info": {k: v for k, v in r.info.items() if isinstance(v, (int, float))},
                      "channels": {pin: r.channels[pin].tolist() for pin in ("Bl_z", "Br_z")}}), flush=True)
"""


class _Previous:
    """The simulator of `revision` (its packages exported from git) answering runs in its own process."""

    def __init__(self, revision: str, tmp: Path):
        paths = [f"ros2_ws/src/{p}" for p in BASELINE_PACKAGES]
        archive = subprocess.run(["git", "archive", revision, *paths], cwd=REPO, capture_output=True)
        if archive.returncode != 0:
            raise RuntimeError(archive.stderr.decode(errors="replace").strip())
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive.stdout, check=True)
        src = tmp / "ros2_ws" / "src"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([*(str(src / p) for p in BASELINE_PACKAGES),
                                                            os.environ.get("PYTHONPATH", "")]),
               "ARCHIMEDE_DESCRIPTION": str(src / "archimede_description" / "config" / "archimede.yaml")}
        self.proc = subprocess.Popen([sys.executable, "-c", _WORKER, str(Path(__file__).resolve().parent)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)

    def run(self, name: str):
        self.proc.stdin.write(name + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the previous revision's process ended on {name}")
        data = json.loads(line)
        channels = {pin: np.array(v) for pin, v in data.pop("channels").items()}
        return SimpleNamespace(**data, channels=channels, real_time_factor=data["sim_s"] / data["wall_s"])

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def _configurations():
    """Each shipped configuration as (name, run(**solver), tight reference run)."""
    from archimede_sim.studies.scenarios import rest_state, run_drop, run_obstacle, simulate
    from archimede_sim.studies.terrain import Terrain

    def drive(**kw):
        """Driving straight at 0.2 m/s on level ground, motors in the loop: the closed loop's plant."""
        from archimede_description import load_rover
        from archimede_sim.model.runtime import Model
        from archimede_sim.studies.scenarios import _gammas

        rover = load_rover()
        model = Model(rover, Terrain.flat(0.0, half_size=3.0), gammas=_gammas(rover, True))
        x0 = simulate(model, rest_state(model), 0.3, **kw).states[-1].copy()
        return simulate(model, x0, 1.0, drive_rate=0.2 / rover.geometry.wheel_radius, **kw)

    tight = {"integrator": "dopri5", "rtol": 1e-8, "atol": 1e-10}
    return [
        ("drop_horizontal_nominal", lambda **kw: run_drop(**kw), tight),
        ("drop_horizontal_authors", lambda **kw: run_drop(authors_config=True, **kw), tight),
        ("drop_skewed_nominal", lambda **kw: run_drop("skewed", **kw), tight),
        ("drop_skewed_authors", lambda **kw: run_drop("skewed", authors_config=True, **kw), tight),
        ("obstacle_2mps", lambda **kw: run_obstacle(2.0, **kw),
         {"integrator": "dopri5", "rtol": 1e-7, "atol": 1e-9}),
        ("driving_flat_0.2mps", drive, tight),
    ]


def _figures(results, reference) -> dict:
    first = results[0]
    return {"real_time_factor_median": float(np.median([r.real_time_factor for r in results])),
            "cpu_real_time_factor_median": float(np.median([r.sim_s / r.info["cpu_s"] for r in results])),
            "real_time_factor_best": float(max(r.real_time_factor for r in results)),  # least disturbed
            "wall_s": [r.wall_s for r in results], "cpu_s": [r.info["cpu_s"] for r in results],
            "rtol": first.rtol, "atol": first.atol,
            "steps": first.info.get("accepted_steps", 0) + first.info.get("rejected_steps", 0),
            "rhs_evaluations": first.info["rhs_evaluations"],
            **{f"{pin}_max_error_m": _max_deviation(first, reference, pin) for pin in ("Bl_z", "Br_z")}}


def _meets_target(figures: dict) -> dict:
    """Issue 9 item 7's target on one configuration's figures: by wall time (the machine's load counts
    against it), by processor time (what the run itself costs) and on both pins."""
    pins = max(figures["Bl_z_max_error_m"], figures["Br_z_max_error_m"]) <= TARGET_PIN_ERROR_M
    return {"wall": pins and figures["real_time_factor_median"] >= TARGET_REAL_TIME_FACTOR,
            "cpu": pins and figures["cpu_real_time_factor_median"] >= TARGET_REAL_TIME_FACTOR, "pins": pins}


def against_previous(out: dict, revision: str = BASELINE_REVISION):
    """Every shipped configuration at its defaults, the current simulator against the one of `revision`
    (built from git, in its own process, run with the defaults of then), interleaved run by run: median
    real-time factors, the same-run ratio and both pins' largest deviation from a tight reference."""
    rows: dict = {"baseline_revision": revision, "load_average_before": list(os.getloadavg())}
    with tempfile.TemporaryDirectory() as tmp:
        try:
            previous = _Previous(revision, Path(tmp))
        except RuntimeError as exc:
            rows["baseline_unavailable"] = str(exc)
            out["against_previous"] = rows
            return
        try:
            for name, run, tight in _configurations():
                reference = run(**tight)
                now, then = [], []
                try:
                    for _ in range(REPEATS):
                        now.append(run())
                        then.append(previous.run(name))
                except RuntimeError as exc:  # the previous revision has no such configuration
                    rows[name] = {"baseline_unavailable": str(exc)}
                    previous.close()
                    previous = _Previous(revision, Path(tmp) / name)
                    continue
                pairs = list(zip(now, then, strict=True))
                current = _figures(now, reference)
                rows[name] = {"current": current, "previous": _figures(then, reference),
                              "sim_s": now[0].sim_s, "reference": tight,
                              "load_average": list(os.getloadavg()),
                              "current_meets_target": _meets_target(current),
                              "wall_ratio_current_over_previous_median":
                                  float(np.median([a.wall_s / b.wall_s for a, b in pairs])),
                              "cpu_ratio_current_over_previous_median":
                                  float(np.median([a.info["cpu_s"] / b.info["cpu_s"] for a, b in pairs]))}
                print(name, rows[name], flush=True)
        finally:
            previous.close()
    rows["load_average_after"] = list(os.getloadavg())
    out["against_previous"] = rows


def real_data(out: dict):
    from archimede_sim.model.integrators import DEFAULT_INTEGRATOR
    from archimede_sim.studies.metrics import drop_indices, marker_offset
    from archimede_sim.studies.reference import LEFT_PIN_DROP, load_reference
    from archimede_sim.studies.scenarios import run_drop

    ref = load_reference(LEFT_PIN_DROP)
    rows = {}
    for label, authors in (("a_nominal", False), ("b_authors_config", True)):
        for name, kw in ((DEFAULT_INTEGRATOR, {}), ("dopri5", {"rtol": 1e-5, "atol": 1e-8})):
            result = run_drop(authors_config=authors, integrator=name, duration=1.2, **kw)
            t, z = result.t, result.channels["Bl_z"]
            rows[f"{label}_{name}"] = drop_indices(t, z, ref.t, ref.z).as_dict()
            rows[f"{label}_{name}_marker"] = drop_indices(
                t, z, ref.t, ref.z, marker_offset=marker_offset(t, z, ref.t, ref.z)).as_dict()
            rows[f"{label}_{name}"]["real_time_factor"] = result.real_time_factor
    rows["paper_sa"] = {"at_rest_error": 0.007, "deflection_error": 0.126}
    out["real_data_horizontal_drop"] = rows


SECTIONS = ("cold_start", "warm_start", "per_call", "drop_integrators", "obstacle", "against_previous",
            "real_data")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sections", help=f"comma-separated subset of {','.join(SECTIONS)} (default: all)")
    parser.add_argument("--baseline", default=BASELINE_REVISION, help="git revision of the previous runtime")
    args = parser.parse_args()
    names = SECTIONS if not args.sections else tuple(args.sections.split(","))
    unknown = sorted(set(names) - set(SECTIONS))
    if unknown:
        parser.error(f"--sections: unknown {', '.join(unknown)} (choose from {', '.join(SECTIONS)})")
    out: dict = {}
    if args.sections and RESULTS.is_file():
        out = json.loads(RESULTS.read_text())
    out["machine"] = {"cpus": os.cpu_count(), "load_average": list(os.getloadavg())}
    for name in names:
        t = time.perf_counter()
        step = globals()[name]
        step(out, args.baseline) if name == "against_previous" else step(out)
        print(f"{name}: {time.perf_counter() - t:.1f} s", flush=True)
    publish(RESULTS, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
