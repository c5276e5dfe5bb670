"""Fidelity: where a simulated drop and a real recording differ, which physics the model left out,
and how much a fit of that physics improves the match.

Three steps, each a pure function of arrays and a run function (no files, no plotting):
  locate    split the recording into the phases of a drop (free fall, compression, rebound,
            settling, rest) and say how much of the squared difference each holds, with the
            features a modeller reads first (depth, timing, rebound, settling time);
  diagnose  try every candidate (archimede_sim.candidates) on a coarse grid and rank them by how
            much of the difference each explains; missing physics is named only when it beats
            re-tuning a number the model already has;
  fit       fit the chosen candidate's parameters (bounded Nelder-Mead in the unit cube of their
            ranges) and compare before and after, phase by phase.

What is compared: the recording from its impact on (compression, rebound, settling, rest), where
the candidates' physics acts. Before the impact only gravity acts on the rover, so a difference in
free fall is a property of the measurement (its time base, the camera's scale), not of the model:
`locate` reports it separately (the recording's apparent gravity), and no fit may chase it.
Why the time shift is fitted, and only a little: the recording's impact is detected from the
braking it shows, which a camera places only to within a frame. So the shift may move within one
frame interval of the impact alignment (9.1 ms for the prototype's 110 frames/s), for every run,
and is reported. A wider search would let the shift hide real timing errors of the model (a
compression that is too fast) instead of showing them. The vertical offset between the filmed
marker and the model's pin comes from the release heights (metrics.marker_offset).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from archimede_sim import metrics
from archimede_sim.candidates import Candidate

SHIFT_GRID = 0.0005      # s: grid step of the shift search before its parabolic refinement
IMPACT_SPEED_WINDOW = 0.03  # s before the impact whose samples give the falling speed
EARLY_WINDOW = 0.04  # s after the impact over which the early braking is averaged
SETTLE_BAND = 0.002      # m: settled once within this of the rest height for good (or 5 % of the deflection)
REST_SHARE = 0.2         # the last 20 % of the window gives the rest height
EARLY_MISMATCH = 2.0  # m/s^2 apart in early braking (and half the recording's) gets a finding
IMPACT_SPEED_MISMATCH = 0.05  # 5 % apart at the impact gets a finding
FREE_FALL_MISMATCH = 0.02  # a recording whose free fall is 2 % off g gets a finding
PHASES = ("free fall", "compression", "rebound", "settling", "rest")

# A run: candidate setup -> (t, z) of the simulated point, on the simulation clock.
RunFunction = Callable[[object], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Phase:
    name: str
    start: float  # s, on the recording's own clock
    end: float


def drop_phases(t, z, gravity: float | None = None) -> list[Phase]:
    """The phases of a recorded drop, on its own clock: free fall to the impact (the first braking,
    metrics.touchdown_time), compression to the lowest point, rebound to the next peak, settling
    until it stays within SETTLE_BAND (or 5 % of the deflection) of its rest height, then rest."""
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    touchdown = metrics.touchdown_time(t, z, gravity)
    lowest = int(np.argmin(z))
    rising = np.nonzero(np.diff(z[lowest:]) < 0)[0]
    peak = lowest + int(rising[0]) if rising.size else t.size - 1
    rest = float(np.median(z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]))
    band = max(SETTLE_BAND, 0.05 * (rest - z[lowest]))
    outside = np.nonzero(np.abs(z - rest) > band)[0]
    settle = int(outside[-1]) + 1 if outside.size else 0
    settle = min(max(settle, peak), t.size - 1)
    bounds = [t[0], touchdown, t[lowest], t[peak], t[settle], t[-1]]
    return [Phase(name, float(a), float(b))
            for name, a, b in zip(PHASES, bounds[:-1], bounds[1:], strict=True)]


def impact_speed(t, z, touchdown: float, guard: float, gravity: float | None = None) -> float:
    """Falling speed [m/s] `guard` s before the detected impact (the braking starts a little before
    it is detected), from the samples of the IMPACT_SPEED_WINDOW ending there (z + g t^2 / 2 is
    linear in free fall, its slope the speed at t = 0). Two series are compared at the same guard,
    the coarser one's sample interval: not extrapolated to the detected impact, whose lag differs
    between a stiff model and a soft prototype."""
    g = metrics.resolve_gravity(gravity)
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    end = touchdown - guard
    m = (t >= end - IMPACT_SPEED_WINDOW) & (t <= end)
    if m.sum() < 2:
        raise ValueError(f"fewer than 2 samples in the {IMPACT_SPEED_WINDOW * 1e3:.0f} ms before the impact")
    slope = np.polyfit(t[m], z[m] + 0.5 * g * t[m] ** 2, 1)[0]
    return float(-(slope - g * end))


def drop_features(t, z, phases: list[Phase], guard: float, gravity: float | None = None) -> dict[str, float]:
    """What a modeller reads off a drop, on the series' own clock: the falling speed `guard` s before
    the impact, the mean deceleration [m/s^2] over the EARLY_WINDOW after it,
    deflection (rest minus lowest), time from impact to the lowest point, first rebound above rest,
    settling time after impact."""
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    by = {p.name: p for p in phases}
    rest = float(np.median(z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]))
    lowest = int(np.argmin(z))
    after = z[lowest:]
    rising = np.nonzero(np.diff(after) < 0)[0]
    peak = float(after[int(rising[0])]) if rising.size else float(after.max())
    impact = by["compression"].start
    rate = np.gradient(z, t)
    early = (float(np.interp(impact + EARLY_WINDOW, t, rate)) - float(np.interp(impact, t, rate)))
    early /= EARLY_WINDOW
    return {"impact_speed": impact_speed(t, z, impact, guard, gravity),
            "early_deceleration": early,
            "rest_height": rest, "deflection": rest - float(z[lowest]),
            "impact_to_lowest": float(t[lowest]) - by["compression"].start,
            "rebound_above_rest": peak - rest,
            "settling_time": by["rest"].start - by["compression"].start}


@dataclass
class Comparison:
    """A simulated series against the recording over a window, with the fitted time shift."""

    t_ref: np.ndarray       # recording samples in the window, on the recording's clock
    z_ref: np.ndarray
    z_sim: np.ndarray       # the simulation at those samples (shifted clock)
    shift: float            # s added to the recording's clock to put it on the simulation's
    shift_impact: float     # the impact alignment's shift, for reference
    phases: list[Phase]
    t_series: np.ndarray | None = None  # the whole simulated series (simulation clock)
    z_series: np.ndarray | None = None

    @property
    def residual(self) -> np.ndarray:
        return self.z_sim - self.z_ref

    @property
    def fitted(self) -> np.ndarray:
        """The samples the cost uses: from the impact on (see the module docstring)."""
        return self.t_ref >= self.phases[1].start

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residual[self.fitted] ** 2)))

    def phase_errors(self) -> list[dict]:
        """Per phase: samples, RMS [m], share of the fitted squared difference (free fall: outside
        the fit, share against the same total), mean difference (sim - real)."""
        r = self.residual
        total = float(np.sum(r[self.fitted] ** 2)) or 1.0
        rows = []
        for p in self.phases:
            last = p.name == PHASES[-1]
            m = (self.t_ref >= p.start) & (self.t_ref <= p.end if last else self.t_ref < p.end)
            n = int(m.sum())
            rows.append({"phase": p.name, "start": p.start, "end": p.end, "samples": n,
                         "rms": float(np.sqrt(np.mean(r[m] ** 2))) if n else 0.0,
                         "share": float(np.sum(r[m] ** 2)) / total,
                         "mean_difference": float(np.mean(r[m])) if n else 0.0})
        return rows


def compare(t_sim, z_sim, t_ref, z_ref, *, window_end: float, phases: list[Phase] | None = None,
            gravity: float | None = None, fit_shift: bool = True) -> Comparison:
    """The simulation against the recording on the recording's samples up to `window_end` of the
    simulation clock, the shift fitted within one recording frame of the impact alignment (or that
    alignment alone with fit_shift=False)."""
    t_sim, z_sim = np.asarray(t_sim, dtype=float), np.asarray(z_sim, dtype=float)
    t_ref, z_ref = np.asarray(t_ref, dtype=float), np.asarray(z_ref, dtype=float)
    phases = phases if phases is not None else drop_phases(t_ref, z_ref, gravity)
    impact = metrics.touchdown_time(t_sim, z_sim, gravity) - phases[1].start

    def cost(shift: float) -> float:
        tt = t_ref + shift
        m = (tt >= t_sim[0]) & (tt <= min(window_end, t_sim[-1])) & (t_ref >= phases[1].start)
        return float(np.mean((np.interp(tt[m], t_sim, z_sim) - z_ref[m]) ** 2)) if m.any() else math.inf

    shift = impact
    if fit_shift:
        frame = float(np.median(np.diff(t_ref)))
        grid = impact + np.arange(-frame, frame + 1e-12, SHIFT_GRID)
        costs = np.array([cost(s) for s in grid])
        k = int(np.argmin(costs))
        shift = float(grid[k])
        if 0 < k < grid.size - 1:  # parabola through the three best: sub-grid shift
            c0, c1, c2 = costs[k - 1], costs[k], costs[k + 1]
            denom = c0 - 2 * c1 + c2
            if denom > 0:
                shift += 0.5 * SHIFT_GRID * (c0 - c2) / denom
    tt = t_ref + shift
    m = (tt >= t_sim[0]) & (tt <= min(window_end, t_sim[-1]))
    return Comparison(t_ref[m], z_ref[m], np.interp(tt[m], t_sim, z_sim), shift, impact, phases, t_sim, z_sim)


def drop_runner(*, attitude: str = "horizontal", authors_config: bool = False, duration: float = 1.0,
                solver: dict | None = None) -> RunFunction:
    """A run function for the Table 2 drop: a candidate's setup -> (t, left-pin height)."""
    from archimede_sim.scenarios import run_drop

    def run(setup):
        result = run_drop(attitude, authors_config=authors_config, duration=duration,
                          overrides=setup.overrides or None, extensions=setup.extensions,
                          extension_values=setup.extension_values, **(solver or {}))
        return result.t, result.channels["Bl_z"]

    return run


# ------------------------------------------------------------------ locate

def apparent_gravity(t, z, phases: list[Phase]) -> float:
    """The acceleration [m/s^2] a free ballistic fit (a + b t - g t^2 / 2, g free) gives over the
    recording's free fall: the description's g if its clock and scale are right. Fitted on the
    first half of the free-fall samples, then over every later one that stays on that arc (within
    the braking tolerance): a recording whose clock is off is not cut short by the impact
    detection, which assumes the right g."""
    t, z = np.asarray(t, dtype=float), np.asarray(z, dtype=float)
    falling = np.nonzero((z <= z[0] - metrics.BRAKING_TOLERANCE) & (t <= phases[1].end))[0]
    falling = falling[falling <= np.argmin(z)]
    if falling.size < 8:
        raise ValueError(f"only {falling.size} samples from the release to the lowest point: too few "
                         "to fit the free fall's acceleration")

    def arc(idx):
        design = np.column_stack([np.ones(idx.size), t[idx], -0.5 * t[idx] ** 2])
        coef, *_ = np.linalg.lstsq(design, z[idx], rcond=None)
        return coef

    first = falling[: max(4, falling.size // 4)]
    a, b, g = arc(first)
    off = np.abs(z[falling] - (a + b * t[falling] - 0.5 * g * t[falling] ** 2)) > metrics.BRAKING_TOLERANCE
    stop = int(np.argmax(off)) if off.any() else falling.size
    return float(arc(falling[: max(stop, first.size)])[2])


@dataclass
class Location:
    comparison: Comparison
    phases: list[dict]
    features: dict[str, dict[str, float]]  # feature -> {"simulated", "recorded", "difference"}
    worst_phase: str
    findings: list[str]

    def as_dict(self) -> dict:
        return {"rms": self.comparison.rms, "shift": self.comparison.shift,
                "shift_impact": self.comparison.shift_impact, "phases": self.phases,
                "features": self.features, "worst_phase": self.worst_phase, "findings": self.findings}


def locate(t_sim, z_sim, t_ref, z_ref, *, window_end: float, gravity: float | None = None) -> Location:
    """Where the simulation and the recording differ, and how, in a modeller's words."""
    comp = compare(t_sim, z_sim, t_ref, z_ref, window_end=window_end, gravity=gravity)
    rows = comp.phase_errors()
    worst = max(rows, key=lambda r: r["share"])
    ref_phases = comp.phases
    ref_keep = np.asarray(t_ref) <= window_end - comp.shift
    frame = float(np.median(np.diff(np.asarray(t_ref, dtype=float))))
    f_ref = drop_features(np.asarray(t_ref)[ref_keep], np.asarray(z_ref)[ref_keep], ref_phases, frame,
                          gravity)
    sim_keep = np.asarray(t_sim) <= window_end
    ts, zs = np.asarray(t_sim)[sim_keep], np.asarray(z_sim)[sim_keep]
    sim_phases = drop_phases(ts, zs, gravity)
    f_sim = drop_features(ts, zs, sim_phases, frame, gravity)
    features = {k: {"simulated": f_sim[k], "recorded": f_ref[k], "difference": f_sim[k] - f_ref[k]}
                for k in f_ref}
    g = metrics.resolve_gravity(gravity)
    g_ref = apparent_gravity(t_ref, z_ref, ref_phases)
    features["free_fall_gravity"] = {"simulated": g, "recorded": g_ref, "difference": g - g_ref}
    end = min(worst["end"] + comp.shift, window_end)
    findings = [f"{worst['share'] * 100:.0f} % of the squared difference is in the {worst['phase']} "
                f"phase ({worst['start'] + comp.shift:.3f}-{end:.3f} s on the simulation clock, "
                f"RMS {worst['rms'] * 1e3:.1f} mm)"]
    if abs(g_ref / g - 1.0) > FREE_FALL_MISMATCH:
        ff = rows[0]
        findings.append(f"the recording's free fall is not ballistic at g: a free fit gives {g_ref:.2f} "
                        "m/s^2 "
                        f"against {g:.2f} ({(g_ref / g - 1.0) * 100:+.0f} %), so its time base or scale is "
                        f"off there (the measurement, not the rover; free-fall RMS {ff['rms'] * 1e3:.1f} mm, "
                        "left out of every fit)")
    v = features["impact_speed"]
    if abs(v["difference"]) > IMPACT_SPEED_MISMATCH * v["simulated"]:
        energy = v["recorded"] ** 2 / v["simulated"] ** 2
        findings.append(f"a frame before the impact the recording falls at {v['recorded']:.2f} m/s, "
                        f"the model at {v['simulated']:.2f} m/s ({energy * 100:.0f} % of the model's "
                        "kinetic energy): the drops start differently (the release mechanism, the "
                        "initial conditions), or the braking is detected later in one of them")
    e = features["early_deceleration"]
    if abs(e["difference"]) > max(EARLY_MISMATCH, 0.5 * abs(e["recorded"])):
        findings.append(f"over the first {EARLY_WINDOW * 1e3:.0f} ms after the impact the model brakes at "
                        f"{e['simulated']:.1f} m/s^2 on average, the prototype at {e['recorded']:.1f}: "
                        + ("the prototype's pin keeps falling almost freely at first"
                           if e["recorded"] < e["simulated"] else "the prototype brakes harder at first"))
    d = features["deflection"]
    if abs(d["difference"]) > 0.1 * d["recorded"]:
        findings.append(f"the model's impact deflection is {d['simulated'] * 1e3:.1f} mm against the "
                        f"prototype's {d['recorded'] * 1e3:.1f} mm: "
                        + ("too stiff at impact" if d["difference"] < 0 else "too soft at impact"))
    s = features["settling_time"]
    if s["simulated"] > 1.5 * s["recorded"] + 0.02:
        findings.append(f"the model settles in {s['simulated']:.2f} s after impact against "
                        f"{s['recorded']:.2f} s: it loses energy too slowly after the impact")
    elif s["recorded"] > 1.5 * s["simulated"] + 0.02:
        findings.append(f"the model settles in {s['simulated']:.2f} s after impact against "
                        f"{s['recorded']:.2f} s: it loses energy too fast")
    r = features["rebound_above_rest"]
    if abs(r["difference"]) > max(0.002, 0.3 * abs(r["recorded"])):
        findings.append(f"its first rebound rises {r['simulated'] * 1e3:.1f} mm above rest against "
                        f"{r['recorded'] * 1e3:.1f} mm")
    return Location(comp, rows, features, worst["phase"], findings)


# ------------------------------------------------------------------ diagnose and fit

@dataclass
class Trial:
    values: dict[str, float]
    rms: float
    shift: float
    wall_s: float


@dataclass
class CandidateScore:
    name: str
    kind: str
    physics: str
    trials: list[Trial]
    baseline_rms: float
    worst_phase: str
    worst_phase_rms: tuple[float, float] = (0.0, 0.0)  # baseline, best trial

    @property
    def best(self) -> Trial:
        return min(self.trials, key=lambda tr: tr.rms)

    @property
    def explained(self) -> float:
        """Share of the baseline's mean squared difference the best trial removes."""
        return 1.0 - (self.best.rms / self.baseline_rms) ** 2

    def as_dict(self) -> dict:
        return {"name": self.name, "kind": self.kind, "physics": self.physics,
                "explained": self.explained, "best": asdict(self.best),
                "worst_phase": self.worst_phase, "worst_phase_rms": list(self.worst_phase_rms),
                "trials": [asdict(tr) for tr in self.trials]}


class Evaluator:
    """Runs the model (its base setup plus a candidate at values) and compares the run with the
    recording; counts runs and their wall time."""

    def __init__(self, run: RunFunction, rover, t_ref, z_ref, *, window_end: float, offset: float,
                 phases: list[Phase], gravity: float | None = None):
        from archimede_sim.candidates import Setup

        self.run, self.rover = run, rover
        self.t_ref, self.z_ref = np.asarray(t_ref, dtype=float), np.asarray(z_ref, dtype=float)
        self.window_end, self.offset, self.phases, self.gravity = window_end, offset, phases, gravity
        self.base = Setup()
        self.runs = 0
        self.wall_s = 0.0

    def setup(self, candidate: Candidate | None, values: dict[str, float] | None):
        if candidate is None:
            return self.base
        return self.base.plus(candidate.setup(self.rover, values))

    def compare(self, candidate: Candidate | None = None,
                values: dict[str, float] | None = None) -> Comparison:
        start = time.perf_counter()
        try:
            t, z = self.run(self.setup(candidate, values))
        finally:
            self.runs += 1
            self.wall_s += time.perf_counter() - start
        return compare(np.asarray(t), np.asarray(z) - self.offset, self.t_ref, self.z_ref,
                       window_end=self.window_end, phases=self.phases, gravity=self.gravity)

    def trial(self, candidate: Candidate, values: dict[str, float]) -> tuple[Trial, Comparison | None]:
        start = time.perf_counter()
        try:
            comp = self.compare(candidate, values)
        except (FloatingPointError, ValueError):  # a run that blows up or never falls: worst possible
            return Trial(dict(values), math.inf, math.nan, time.perf_counter() - start), None
        return Trial(dict(values), comp.rms, comp.shift, time.perf_counter() - start), comp


def _phase_rms(comp: Comparison, phase: str) -> float:
    return next(r["rms"] for r in comp.phase_errors() if r["phase"] == phase)


REFINE_BUDGET = 8  # runs: the best extension and the best re-tuning are each refined this far


def diagnose(evaluator: Evaluator, candidates: list[Candidate], baseline: Comparison,
             worst_phase: str, progress: Callable[[str], None] | None = None,
             refine_budget: int = REFINE_BUDGET) -> list[CandidateScore]:
    """Every candidate on its coarse grid, then the best of each kind (extension, description)
    refined by a short fit, so that a grid which happens to miss a number the model already has
    cannot make new physics look necessary; ranked, most explained first."""
    scores, comps = [], {}
    for cand in candidates:
        trials = []
        for values in cand.scan_points():
            tr, comp = evaluator.trial(cand, values)
            trials.append(tr)
            if comp is not None and (cand.name not in comps or comp.rms < comps[cand.name].rms):
                comps[cand.name] = comp
            if progress:
                progress(f"{cand.name} {_fmt(values)}: RMS {tr.rms * 1e3:.2f} mm")
        scores.append(CandidateScore(cand.name, cand.kind, cand.physics, trials, baseline.rms, worst_phase))
    by_name = {c.name: c for c in candidates}
    for kind in ("extension", "description"):
        top = max((s for s in scores if s.kind == kind), key=lambda s: s.explained, default=None)
        if top is None or refine_budget < 1 or not math.isfinite(top.best.rms):
            continue
        refined = fit(evaluator, by_name[top.name], top.best.values, baseline.rms, budget=refine_budget,
                      progress=progress)
        top.trials.extend(refined.history)
        if refined.comparison is not None and refined.rms_after < comps[top.name].rms:
            comps[top.name] = refined.comparison
    for score in scores:
        comp = comps.get(score.name)
        score.worst_phase_rms = (_phase_rms(baseline, worst_phase),
                                 _phase_rms(comp, worst_phase) if comp is not None else math.inf)
    return sorted(scores, key=lambda s: -s.explained)


def verdict(scores: list[CandidateScore]) -> dict:
    """What the model needs most: the candidate explaining the most. New physics is named as left
    out only when it beats every re-tuning of what the model already has; when a re-tuning wins,
    that is the verdict, and new physics is looked for again on top of it in the next round."""
    if not scores:
        return {"candidate": None, "kind": None, "text": "no candidates tried"}
    best = max(scores, key=lambda s: s.explained)
    others = [s for s in scores if s.kind != best.kind]
    rival = max(others, key=lambda s: s.explained) if others else None
    share = f"{best.explained * 100:.0f} % of the squared difference (grid, then a short fit)"
    if best.kind == "extension":
        text = f"left out: {best.name} ({best.physics}); it explains {share}"
        if rival is not None:
            text += f", the best re-tuning ({rival.name}) {rival.explained * 100:.0f} %"
    else:
        text = f"re-tune: {best.name} ({best.physics}); it explains {share}"
        if rival is not None:
            text += f", the best new physics ({rival.name}) {rival.explained * 100:.0f} %"
    return {"candidate": best.name, "kind": best.kind, "text": text}


@dataclass
class FitResult:
    candidate: str
    values: dict[str, float]
    rms_before: float
    rms_after: float
    runs: int
    wall_s: float
    history: list[Trial] = field(default_factory=list)
    comparison: Comparison | None = None

    def as_dict(self) -> dict:
        return {"candidate": self.candidate, "values": self.values, "rms_before": self.rms_before,
                "rms_after": self.rms_after, "runs": self.runs, "wall_s": self.wall_s,
                "improvement": 1.0 - self.rms_after / self.rms_before}


def fit(evaluator: Evaluator, candidate: Candidate, start: dict[str, float], rms_before: float, *,
        budget: int = 40, progress: Callable[[str], None] | None = None) -> FitResult:
    """Bounded Nelder-Mead on the RMS over the unit cube of the candidate's ranges, from `start`
    (a diagnosis's best grid point), at most `budget` runs. Why Nelder-Mead: each run is an
    adaptive-step simulation whose RMS has small steps in it as step sequences change, which
    finite-difference gradients would chase; a simplex over a few parameters does not care."""
    from scipy.optimize import minimize

    if budget < 1:
        raise ValueError(f"budget must be at least 1 run, got {budget}")
    history: list[Trial] = []
    runs0, wall0 = evaluator.runs, evaluator.wall_s
    best: list = [math.inf, None, None]

    def objective(s):
        values = candidate.values(s)
        tr, comp = evaluator.trial(candidate, values)
        history.append(tr)
        if tr.rms < best[0]:
            best[:] = [tr.rms, values, comp]
        if progress:
            progress(f"fit {candidate.name} {_fmt(values)}: RMS {tr.rms * 1e3:.3f} mm")
        return tr.rms * 1e3 if math.isfinite(tr.rms) else 1e6

    x0 = np.array([p.to_unit(start[p.name]) for p in candidate.parameters])
    n = x0.size
    simplex = [x0] + [x0 + np.eye(n)[i] * (0.15 if x0[i] < 0.85 else -0.15) for i in range(n)]
    minimize(objective, x0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * n,
             options={"maxfev": budget, "xatol": 0.005, "fatol": 0.005,
                      "initial_simplex": np.clip(np.array(simplex), 0.0, 1.0)})
    return FitResult(candidate.name, best[1] or dict(start), rms_before, best[0],
                     evaluator.runs - runs0, evaluator.wall_s - wall0, history, best[2])


def _fmt(values: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in values.items())


# ------------------------------------------------------------------ the whole loop

MIN_EXPLAINED = 0.1  # a round's best candidate must explain at least this share of what is left
RESOLUTION = 3e-4    # m: the default integrator's accuracy on the drop (bench_sim); below it, stop


@dataclass
class Round:
    """One locate -> diagnose -> fit pass, on top of what earlier rounds added."""

    location: Location
    scores: list[CandidateScore]
    verdict: dict
    fit: FitResult | None

    def as_dict(self) -> dict:
        return {"location": self.location.as_dict(), "verdict": self.verdict,
                "candidates": [s.as_dict() for s in self.scores],
                "fit": self.fit.as_dict() if self.fit else None}


def indices(comp: Comparison, t_ref, z_ref, gravity: float | None = None) -> dict[str, float]:
    """The paper's drop indices (eq. 10, 11, RMS; impact-aligned) of a compared run's marker series."""
    return metrics.drop_indices(comp.t_series, comp.z_series, t_ref, z_ref, gravity=gravity).as_dict()


def improve(evaluator: Evaluator, candidates: list[Candidate], *, rounds: int = 3, budget: int = 40,
            progress: Callable[[str], None] | None = None) -> tuple[Comparison, list[Round]]:
    """Rounds of locate, diagnose and fit, each adding what its verdict names (new physics or a
    re-tuned number) to the model the next round starts from; earlier fits stay fixed (a greedy
    forward selection). Stops when the model matches within RESOLUTION (what is left is the
    integrator's, and any candidate would fit that), or when nothing explains MIN_EXPLAINED of what
    is left. Returns the untouched model's comparison and the rounds."""
    baseline = evaluator.compare()
    current = baseline
    done: list[Round] = []
    remaining = list(candidates)
    for _ in range(rounds):
        if not remaining or current.rms < RESOLUTION:
            break
        location = locate(current.t_series, current.z_series, evaluator.t_ref, evaluator.z_ref,
                          window_end=evaluator.window_end, gravity=evaluator.gravity)
        scores = diagnose(evaluator, remaining, current, location.worst_phase, progress)
        said = verdict(scores)
        chosen = next(s for s in scores if s.name == said["candidate"])
        if chosen.explained < MIN_EXPLAINED:
            said = {**said, "text": f"stopped: the best candidate ({chosen.name}) explains only "
                                    f"{chosen.explained * 100:.0f} % of what is left"}
            done.append(Round(location, scores, said, None))
            break
        cand = next(c for c in remaining if c.name == chosen.name)
        result = fit(evaluator, cand, chosen.best.values, current.rms, budget=budget, progress=progress)
        done.append(Round(location, scores, said, result))
        evaluator.base = evaluator.setup(cand, result.values)
        current = result.comparison
        remaining = [c for c in remaining if c.name != cand.name]
    return baseline, done
