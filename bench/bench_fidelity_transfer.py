"""The ceiling of the blind proof: how far each concealed change carries from the MuJoCo rig to the
Kane model, and what the catalog names with a perfect nominal model (archimede_fidelity.transfer).

Run: nice scripts/run.sh python bench/bench_fidelity_transfer.py [--cases 32] [--seed 2030]
     [--workers 2] [--points N] [--refine K] [--runs N] [--base JSON] [--out PATH]
(writes bench/results/fidelity_transfer.json or PATH, prints it; about 25 minutes on 2 workers)

For the blind bench's plan (the same seed gives the same effects and magnitudes, in both set-ups,
from their nominal releases, noise-free):
  - rig cases: the rig's change against the generator's own form of the same change on the Kane
    model (the transfer error), and the oracle's name for the rig's change;
  - own cases: the oracle's name for the own simulator's change, the control (its forms are the
    Kane model's, so what it misses there the catalog cannot tell apart even without noise).
The oracle sees the change itself: a diagnosis of noisy recordings should not be expected to name
more with this catalog.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import statistics
import time
from pathlib import Path

from _results import publish

RESULTS = Path(__file__).resolve().parent / "results" / "fidelity_transfer.json"


def _changes(job):
    from archimede_description import load_rover
    from archimede_fidelity import generator, transfer

    name, simulator, effect, seed = job
    rover = load_rover()
    p = generator.case_magnitudes(effect, seed)
    own_form = simulator == "own" or effect in generator.OWN_EFFECTS
    return {
        "case": name,
        "simulator": simulator,
        "effect": effect,
        "magnitudes": p,
        "change": transfer.effect_change(simulator, effect, p, rover),
        "own_change": (transfer.effect_change("own", effect, p, rover)
                       if simulator != "own" and own_form else None),
    }


def _overrides(text: str) -> dict[str, float]:
    """--base: a JSON object of dotted description keys to finite numbers, or a clear error."""
    import math

    try:
        obj = json.loads(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc})") from None
    if not isinstance(obj, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object of key: number, got {type(obj).__name__}")
    for k, v in obj.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise argparse.ArgumentTypeError(f"{k}: must be a finite number, got {v!r}")
    return {k: float(v) for k, v in obj.items()}


def _share(rows, sim, key="oracle"):
    from archimede_fidelity.generator import RIGHT

    rows = [r for r in rows if r["simulator"] == sim]
    right = sum(r[key] in RIGHT[r["effect"]] for r in rows)
    return {"right": right, "of": len(rows), "share": right / len(rows) if rows else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=32)
    ap.add_argument("--seed", type=int, default=2030)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--points", type=int, default=None, help="grid points per parameter (default by count)")
    ap.add_argument("--refine", type=int, default=None, help="closest candidates refined per change "
                    "(default transfer.REFINE)")
    ap.add_argument("--runs", type=int, default=None, help="evaluations per refinement (default "
                    "transfer.REFINE_RUNS)")
    ap.add_argument("--base", type=_overrides, default={},
                    help="description overrides (dotted keys, absolute values, as a calibration's model "
                    "gives) the candidates' changes are made on, in place of the model as described")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args()
    from archimede_fidelity import generator, transfer
    from archimede_fidelity.candidates import select

    args.refine = transfer.REFINE if args.refine is None else args.refine
    args.runs = transfer.REFINE_RUNS if args.runs is None else args.runs
    base = tuple(sorted(args.base.items()))
    if base:  # an unknown key or a number out of its bounds fails here, naming it, not in the workers
        from archimede_description import load_rover
        from archimede_description.rover import with_overrides

        try:
            with_overrides(load_rover(), dict(base))
        except (KeyError, ValueError) as exc:
            ap.error(f"argument --base: {exc}")
    start = time.perf_counter()
    plan = [job for job in generator.plan(args.cases, args.seed) if job[2] != "none"]
    cands = select(None)
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        changes = transfer.candidate_changes(cands, points=args.points, map_=pool.map, base=base)
        print(f"[transfer] catalog grids: {sum(len(v) for v in changes.values())} points", flush=True)
        effects = pool.map(_changes, plan)
        print(f"[transfer] {len(effects)} changes made", flush=True)
        rankings = transfer.refined_oracles([e["change"] for e in effects], changes, args.refine, args.runs,
                                            map_=lambda f, xs: pool.map(f, xs, chunksize=1), base=base)
    rows = []
    for e, ranking in zip(effects, rankings, strict=True):
        grid_ranking = transfer.oracle(e["change"], changes)
        right = generator.RIGHT[e["effect"]]
        ranks = [k + 1 for k, r in enumerate(ranking) if r["name"] in right]
        row = {
            "case": e["case"],
            "simulator": e["simulator"],
            "effect": e["effect"],
            "size": transfer.distance(e["change"]) ** 0.5,
            "oracle": ranking[0]["name"],
            "oracle_right": ranking[0]["name"] in right,
            "grid_oracle": grid_ranking[0]["name"],
            "right_rank": ranks[0] if ranks else None,
            "share_left": ranking[0]["share_left"],
            "top3": [(r["name"], round(r["share_left"], 3)) for r in ranking[:3]],
        }
        if e["own_change"] is not None:
            row["transfer_error"] = transfer.transfer_error(e["change"], e["own_change"])
        rows.append(row)
        carried = f", transfer error {row['transfer_error']:.2f}" if "transfer_error" in row else ""
        print(f"[transfer] {row['case']} {row['simulator']} {row['effect']}: oracle {row['oracle']} "
              f"(right at {row['right_rank']}){carried}", flush=True)
    errors = [r["transfer_error"] for r in rows if "transfer_error" in r]
    publish(args.out, {
        "cases": args.cases,
        "seed": args.seed,
        "effects": len(rows),
        "grid_points": sum(len(v) for v in changes.values()),
        "base": dict(base),
        "refined_per_change": args.refine,
        "runs_per_refinement": args.runs,
        "grid_oracle_named_right_mujoco": _share(rows, "mujoco", "grid_oracle"),
        "grid_oracle_named_right_own": _share(rows, "own", "grid_oracle"),
        "oracle_named_right_mujoco": _share(rows, "mujoco"),
        "oracle_named_right_own": _share(rows, "own"),
        "transfer_error_median": statistics.median(errors) if errors else None,
        "transfer_error_range": [min(errors), max(errors)] if errors else None,
        "wall_s": time.perf_counter() - start,
        "rows": rows,
    })


if __name__ == "__main__":
    main()
