"""How far one physical change carries from one simulator to another, and what the catalog could
name with a perfect nominal model: the ceiling of the blind proof.

Why: the blind bench's accuracy on the independent rig mixes two losses. One is the tool's (noise,
set-up spread, calibration, ranking); the other is the catalog's forms, whose sensitivities on the
Kane model differ from the rig's, so that the same change shows another signature. This separates
them, noise-free and from each set-up's nominal release:
  - the change of an effect is a simulator's drop with it less the same simulator's drop without it;
  - its transfer error is how far the generator's own form of that change on the Kane model lies
    from the rig's change, relative to the rig's change (0: the change carries exactly);
  - the oracle names the catalog candidate whose change on the Kane model as described, at its best
    numbers (a grid, then the closest few refined), comes closest to the effect's change in every
    set-up at once. It sees the change itself, without the rig's nominal difference, noise or
    set-up spread: a diagnosis of noisy recordings should not be expected to name more with this
    catalog (though it can be right by chance where the oracle is not).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable

import numpy as np

from archimede_fidelity import generator
from archimede_fidelity.candidates import CANDIDATES, Candidate

# each recorded channel's noise (simulator names), the middle of the generator's ranges (film): the
# units a change is read in
SIGMA = {"Bl_z": 2.5e-4, "Br_z": 2.5e-4, "G_z": 2.5e-4, "pitch": 9e-4, "roll": 9e-4}
GRID_POINTS = {1: 9, 2: 5, 3: 4}  # grid points per parameter, by the candidate's parameter count
REFINE = 5  # the closest candidates on the grid, each then refined from its best grid point
REFINE_RUNS = 24  # grid-point evaluations per refinement (each a drop in every set-up)
STEP = 1e-3  # s: the common clock every change is read on
ATTITUDES = ("horizontal", generator.OTHER_ATTITUDE)

Change = dict[str, dict[str, np.ndarray]]  # attitude -> simulator channel -> change on the clock


def clock() -> np.ndarray:
    return np.arange(0.0, generator.DURATION, STEP)


def _on_clock(run) -> dict[str, np.ndarray]:
    t, channels = run
    return {c: np.interp(clock(), t, channels[c]) for c in SIGMA}


def effect_change(
    simulator: str, effect: str, p: dict, rover, attitudes: Iterable[str] = ATTITUDES
) -> Change:
    """The effect's change on `simulator` (generator.simulate) in each set-up."""
    out = {}
    for att in attitudes:
        init = generator.nominal_release(att)
        with_it = _on_clock(generator.simulate(simulator, effect, p, init, rover))
        without = _on_clock(generator.simulate(simulator, "none", {}, init, rover))
        out[att] = {c: with_it[c] - without[c] for c in SIGMA}
    return out


def distance(a: Change, b: Change | None = None) -> float:
    """Mean squared difference in noise units, summed over channels and set-ups (b None: of a from 0)."""
    total = 0.0
    for att, chans in a.items():
        for c, x in chans.items():
            d = x - (b[att][c] if b is not None else 0.0)
            total += float(np.mean((d / SIGMA[c]) ** 2))
    return total


def transfer_error(rig_change: Change, own_change: Change) -> float:
    """RMS of (rig change - own change) over the RMS of the rig change (inf for no rig change)."""
    size = distance(rig_change)
    return float(np.sqrt(distance(rig_change, own_change) / size)) if size > 0 else float("inf")


def grid(candidate: Candidate, points: int | None = None) -> list[dict[str, float]]:
    """An even grid over the candidate's unit cube (log axes evenly in decades), its ends included."""
    n = points or GRID_POINTS.get(len(candidate.parameters), 3)
    axes = [[p.from_unit(s) for s in np.linspace(0.0, 1.0, n)] for p in candidate.parameters]
    names = [p.name for p in candidate.parameters]
    return [dict(zip(names, v, strict=True)) for v in itertools.product(*axes)]


Base = tuple[tuple[str, float], ...]  # description overrides the model runs with (a calibration's)


def _candidate_run(task):
    """One candidate grid point in one set-up on the Kane model (as described, or with the base's
    overrides, the candidate's numbers relative to them): its drop, on the clock (None if the run
    fails: a grid corner can be beyond what the integrator holds)."""
    from archimede_description import load_rover
    from archimede_description.rover import with_overrides
    from archimede_sim.model.extensions import Variant
    from archimede_sim.studies.scenarios import run_drop

    name, values, attitude, base = task
    rover = with_overrides(load_rover(), dict(base)) if base else load_rover()
    v = Variant(overrides=dict(base))
    if name is not None:
        v = v.plus(CANDIDATES[name].variant(rover, values))
    try:
        r = run_drop(
            attitude,
            duration=generator.DURATION,
            overrides=v.overrides or None,
            extensions=v.extensions,
            extension_values=v.extension_values,
            initial=generator.nominal_release(attitude),
        )
    except (ArithmeticError, RuntimeError, ValueError):
        return None
    return _on_clock((r.t, r.channels))


def candidate_changes(
    candidates: list[Candidate],
    attitudes: Iterable[str] = ATTITUDES,
    points: int | None = None,
    map_: Callable = map,
    base: Base = (),
) -> dict[str, list[tuple[dict[str, float], Change]]]:
    """Every candidate's change at every grid point, in every set-up (grid points whose run failed in
    some set-up are left out), from the model with `base`. `map_`: a pool's map, to spread the runs
    (the tasks name catalog candidates, so that they pickle)."""
    attitudes = tuple(attitudes)
    tasks = [(None, {}, att, base) for att in attitudes]
    for cand in candidates:
        tasks += [(cand.name, values, att, base) for values in grid(cand, points) for att in attitudes]
    runs = list(map_(_candidate_run, tasks))
    nominal = {att: runs[k] for k, att in enumerate(attitudes)}
    out: dict[str, list[tuple[dict[str, float], Change]]] = {}
    k = len(attitudes)
    for cand in candidates:
        rows = []
        for values in grid(cand, points):
            per = runs[k : k + len(attitudes)]
            k += len(attitudes)
            if any(r is None for r in per):
                continue
            rows.append((values, {att: {c: r[c] - nominal[att][c] for c in SIGMA}
                                  for att, r in zip(attitudes, per, strict=True)}))
        out[cand.name] = rows
    return out


def oracle(change: Change, changes: dict[str, list[tuple[dict[str, float], Change]]]) -> list[dict]:
    """The candidates by how close their best grid point comes to `change`: name, the distance left
    (noise units, as distance), its share of the change's own, the grid point (refine: closer)."""
    size = distance(change)
    rows = []
    for name, points in changes.items():
        if not points:
            continue
        values, best = min(((v, distance(change, ch)) for v, ch in points), key=lambda x: x[1])
        rows.append({"name": name, "left": best, "share_left": best / size if size > 0 else float("inf"),
                     "values": values, "refined": False})
    return sorted(rows, key=lambda r: r["left"])


_NOMINAL: dict[tuple[str, Base], dict[str, np.ndarray]] = {}  # a worker's nominal drops, once each


def _change_at(name: str, values: dict[str, float], attitudes: tuple[str, ...], base: Base) -> Change | None:
    out = {}
    for att in attitudes:
        if (att, base) not in _NOMINAL:
            _NOMINAL[att, base] = _candidate_run((None, {}, att, base))
        run = _candidate_run((name, values, att, base))
        if run is None:
            return None
        out[att] = {c: run[c] - _NOMINAL[att, base][c] for c in SIGMA}
    return out


def refine(task) -> dict:
    """(change, an oracle row, runs, base): the row with its numbers refined by a bounded simplex in the
    candidate's unit cube from its grid point, the first steps half a grid cell. Why: a grid of a
    few points a decade apart leaves a softer floor or a payload far from its number, and then a
    look-alike nearer on the grid wins; a ceiling must be every candidate at its best."""
    from scipy.optimize import minimize

    change, row, runs, base = task
    cand = CANDIDATES[row["name"]]
    attitudes = tuple(change)
    size = distance(change)
    x0 = np.array([p.to_unit(row["values"][p.name]) for p in cand.parameters])
    half = 0.5 / (GRID_POINTS.get(len(x0), 3) - 1)
    simplex = [x0] + [np.clip(x0 + half * (1 if x0[k] < 0.5 else -1) * np.eye(len(x0))[k], 0, 1)
                      for k in range(len(x0))]
    best = {"left": row["left"], "values": row["values"]}

    def objective(x):
        values = cand.values(np.clip(x, 0.0, 1.0))
        ch = _change_at(cand.name, values, attitudes, base)
        left = distance(change, ch) if ch is not None else float("inf")
        if left < best["left"]:
            best.update(left=left, values=values)
        return left if np.isfinite(left) else 1e300

    minimize(objective, x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(x0),
             options={"maxfev": runs, "initial_simplex": np.array(simplex), "xatol": 1e-3})
    return {**row, "left": best["left"], "values": best["values"], "refined": True,
            "share_left": best["left"] / size if size > 0 else float("inf")}


def refined_oracles(
    effects: list[Change], changes, keep: int = REFINE, runs: int = REFINE_RUNS, map_: Callable = map,
    base: Base = (),
) -> list[list[dict]]:
    """oracle of each change, its `keep` closest candidates refined (refine) from the model with
    `base` (the one `changes` were made on), ranked again. Every refinement is one task of `map_`."""
    rankings = [oracle(change, changes) for change in effects]
    tasks = [(change, row, runs, base) for change, ranking in zip(effects, rankings, strict=True)
             for row in ranking[:keep]]
    refined = iter(map_(refine, tasks))
    out = []
    for ranking in rankings:
        top = [next(refined) for _ in ranking[:keep]]
        out.append(sorted(top + ranking[keep:], key=lambda r: r["left"]))
    return out
