"""Fidelity, part two: which physics the model left out, and how much fitting it helps.

  diagnose  every candidate (archimede_sim.candidates) on a coarse grid, the best extension (new
            physics) and the best re-tuning (numbers the model has) each refined by a short fit;
  verdict   new physics is named as left out only when it beats every re-tuning;
  fit       the chosen candidate's parameters, bounded Nelder-Mead in the unit cube of their ranges;
  improve   rounds of locate, diagnose and fit, each adding its verdict to the model.
Each run goes through an Evaluator: the run function (a drop) and the recording, compared by
archimede_sim.fidelity.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from archimede_sim.candidates import Candidate, Setup
from archimede_sim.fidelity import Comparison, Location, Phase, RunFunction, compare, locate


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
                 phases: list[Phase], gravity: float | None = None, holdout_from: float | None = None):
        self.run, self.rover = run, rover
        self.t_ref, self.z_ref = np.asarray(t_ref, dtype=float), np.asarray(z_ref, dtype=float)
        self.window_end, self.offset, self.phases, self.gravity = window_end, offset, phases, gravity
        self.holdout_from = holdout_from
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
                       window_end=self.window_end, phases=self.phases, gravity=self.gravity,
                       holdout_from=self.holdout_from)

    def trial(self, candidate: Candidate, values: dict[str, float]) -> tuple[Trial, Comparison | None]:
        start = time.perf_counter()
        try:
            comp = self.compare(candidate, values)
        except FloatingPointError:  # a run the integrator cannot carry through: the worst possible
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
                "improvement": 1.0 - self.rms_after / self.rms_before,
                "holdout_rms_after": self.comparison.holdout_rms if self.comparison else None}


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
    adopted: bool = False  # the fit became part of the model the next round starts from

    def as_dict(self) -> dict:
        return {"location": self.location.as_dict(), "verdict": self.verdict,
                "candidates": [s.as_dict() for s in self.scores],
                "fit": self.fit.as_dict() if self.fit else None, "adopted": self.adopted}


def outcome(baseline: Comparison, rounds: list[Round]) -> tuple[Comparison, dict[str, dict[str, float]]]:
    """The model the rounds ended with: its comparison, and what was fitted into it (by candidate)."""
    adopted = [r for r in rounds if r.adopted]
    final = adopted[-1].fit.comparison if adopted else baseline
    return final, {r.fit.candidate: r.fit.values for r in adopted}


def improve(evaluator: Evaluator, candidates: list[Candidate], *, rounds: int = 3, budget: int = 40,
            progress: Callable[[str], None] | None = None) -> tuple[Comparison, list[Round]]:
    """Rounds of locate, diagnose and fit, each adding what its verdict names (new physics or a
    re-tuned number) to the model the next round starts from; earlier fits stay fixed (a greedy
    forward selection). Stops when the model matches within RESOLUTION (what is left is the
    integrator's, and any candidate would fit that), when nothing explains MIN_EXPLAINED of what
    is left, or, with a held-out part, when a fit makes the held-out part worse (it is then
    reported and not adopted: it fits the seen part at the unseen part's cost). Returns the
    untouched model's comparison and the rounds."""
    baseline = evaluator.compare()
    current = baseline
    done: list[Round] = []
    remaining = list(candidates)
    for _ in range(rounds):
        if not remaining or current.rms < RESOLUTION:
            break
        location = locate(current.t_series, current.z_series, evaluator.t_ref, evaluator.z_ref,
                          window_end=evaluator.window_end, gravity=evaluator.gravity,
                          holdout_from=evaluator.holdout_from)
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
        held, held_now = result.comparison.holdout_rms, current.holdout_rms
        if held is not None and held_now is not None and held > held_now:
            said = {**said, "text": f"rejected: {cand.name} fits the seen part better (RMS "
                                    f"{current.rms * 1e3:.2f} -> {result.rms_after * 1e3:.2f} mm) but "
                                    f"predicts the held-out part worse ({held_now * 1e3:.2f} -> "
                                    f"{held * 1e3:.2f} mm)"}
            done.append(Round(location, scores, said, result))
            break
        done.append(Round(location, scores, said, result, adopted=True))
        evaluator.base = evaluator.setup(cand, result.values)
        current = result.comparison
        remaining = [c for c in remaining if c.name != cand.name]
    return baseline, done
