"""Which physics the model left out, how sure that is, and how much fitting it helps.

  diagnose  every candidate on its coarse grid, then the best REFINE_PER_KIND of each kind
            (extension, description) refined by a short fit, nuisances fitted in every run;
  decide    candidates ranked by an information criterion on chi^2 scaled by the dispersion of
            the best fit over the residual's effective sample count (a smooth model error is not
            N independent samples): support = what a candidate's chi^2 gains over the model as it
            is, less k ln(N_eff) for its k parameters. Supported only beyond SUPPORT; two within
            TIE of each other cannot be told apart on this recording (and the measurement that
            would separate them is named); "nothing missing" when the model is within the noise
            or its calibrations' drop-to-drop spread (there even a supported candidate fits only
            what a repeated drop differs by), else, none supported, "not explained by the
            catalog";
  fit       the chosen candidate, bounded Nelder-Mead in the unit cube of its ranges, and its
            parameters' 95 % intervals from the chi^2 curvature;
  improve   rounds of the above, each adopting its verdict into the model the next starts from;
  calibrate what a model calibrated on another recording of the same rig still misses there,
            added to every run on the recording diagnosed (compare.Setting.discrepancy).
Each run goes through an Evaluator: a run function (a drop, or a re-simulated drive) and a setting
that compares a run with its recording (`setting.compare_run(t, raw)`), says where they differ
(`setting.locate(comparison)`) and what would separate two candidates (`setting.separating(a, b)`):
compare.Setting for drops, drive_compare.DriveSetting for drives. The comparisons they make have
chi2, n, reduced, residuals and fitted_mask per channel, rms and rms_text, phase_errors (the
phases, or a drive's segments), summary, holdout_chi2 and raw (the run's own outputs).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from archimede_description import with_overrides
from archimede_fidelity.candidates import Candidate
from archimede_fidelity.compare import Comparison, Nuisance, Setting
from archimede_fidelity.locate import Location
from archimede_fidelity.recording import CHANNELS
from archimede_sim.model.extensions import Variant

REFINE_PER_KIND = 2
REFINE_BUDGET = 10  # runs per refinement
SUPPORT = 10.0  # information-criterion units a candidate must gain to be named
TIE = 2.0  # within this of the best: cannot be told apart on this recording
RELATIVE_TIE = 0.05  # or within this share of the best's support: model-form detail, not evidence
NOISE_MATCH = 1.5  # reduced chi^2 at or below: the model matches within the noise
F95_SET_UP = 9.28  # F(3, 3) at 95 %, three release numbers: a nominal drop's excess over its floor's
HOLDOUT_TRIES = 3    # supported candidates tried in turn when a held-out part rejects a fit
UNEXPLAINED = 4.0  # reduced chi^2 above this after the rounds: residual left unexplained (RMS > 2 sigma)

RunFunction = Callable[[Variant], tuple[np.ndarray, dict[str, np.ndarray]]]


@dataclass
class Trial:
    values: dict[str, float]
    chi2: float
    shift: float
    wall_s: float
    parts: tuple[float, ...] = ()  # chi^2 per recording when several are diagnosed jointly (joint.py)


class Evaluator:
    """Runs the model (its base variant plus a candidate at values) and compares every run with the
    recording; counts runs and their wall time. With `set_up` (variant -> the set-up's Nuisances,
    archimede_fidelity.nuisance), the release height and attitude are fitted with every run, by the
    slopes of the model as it is (taken again whenever a round changes the base)."""

    def __init__(
        self,
        run: RunFunction,
        rover,
        setting: Setting,
        set_up: Callable[[Variant], tuple[Nuisance, ...]] | None = None,
    ):
        self.run, self.rover, self.setting = run, rover, setting
        self.base = Variant()
        self.runs = 0
        self.wall_s = 0.0
        self.samples = 1
        self.base_chi2 = math.nan
        self.set_up = set_up
        self._slopes: tuple[Variant | None, tuple[Nuisance, ...]] = (None, ())
        self._model_rover: tuple[Variant | None, object] = (None, rover)

    def nuisances(self) -> tuple[Nuisance, ...]:
        """The set-up's slopes for the current base (taken once per base)."""
        if self.set_up is None:
            return ()
        if self._slopes[0] is not self.base:
            start = time.perf_counter()
            slopes = self.set_up(self.base)
            self.runs += 2 * len(slopes)
            self.wall_s += time.perf_counter() - start
            self._slopes = (self.base, slopes)
        return self._slopes[1]

    def setting_n(self) -> int:
        return self.samples

    def variant(self, candidate: Candidate | None, values: dict[str, float] | None) -> Variant:
        if candidate is None:
            return self.base
        return self.base.plus(candidate.variant(self.model_rover(), values))

    def model_rover(self):
        """The rover as the model now has it (the base's re-tuned numbers applied): what a
        candidate's numbers are relative to. Built on the description itself, a re-tuning a
        calibration or an earlier round adopted (a mass, a preload scale) would be undone by the next
        candidate touching the same number, e.g. a payload fitted as the calibration's lighter
        chassis put back."""
        if not self.base.overrides:
            return self.rover
        if self._model_rover[0] is not self.base:
            self._model_rover = (self.base, with_overrides(self.rover, self.base.overrides))
        return self._model_rover[1]

    def compare(
        self, candidate: Candidate | None = None, values: dict[str, float] | None = None
    ) -> Comparison:
        nuisances = self.nuisances()
        start = time.perf_counter()
        try:
            t, raw = self.run(self.variant(candidate, values))
        finally:
            self.runs += 1
            self.wall_s += time.perf_counter() - start
        # a drive's setting takes no set-up nuisances: passed only when there are some
        comp = self.setting.compare_run(t, raw, nuisances) if nuisances else self.setting.compare_run(t, raw)
        self.samples = comp.n
        return comp

    def trial(self, candidate: Candidate, values: dict[str, float]) -> tuple[Trial, Comparison | None]:
        start = time.perf_counter()
        try:
            comp = self.compare(candidate, values)
        except (FloatingPointError, ValueError):  # a run the integrator (or the events) cannot carry
            return Trial(dict(values), math.inf, math.nan, time.perf_counter() - start), None
        parts = tuple(getattr(comp, "part_chi2", ()))
        return Trial(dict(values), comp.chi2, comp.shift, time.perf_counter() - start, parts), comp


@dataclass
class Score:
    candidate: Candidate
    trials: list[Trial]
    comparison: Comparison | None = None  # of the best trial
    support: float = -math.inf
    refined: bool = False
    in_sample_support: float = -math.inf  # the joint fit's own, beside the cross-validated support
    screened: list[Trial] = field(default_factory=list)  # on the first recording alone (diagnose's screen)
    screened_out: bool = False  # its screen was too far behind: never run on every recording

    @property
    def name(self) -> str:
        return self.candidate.name

    @property
    def kind(self) -> str:
        return self.candidate.kind

    @property
    def best(self) -> Trial:
        if not self.trials:  # screened out
            return Trial({}, math.inf, math.nan, 0.0)
        return min(self.trials, key=lambda tr: tr.chi2)

    def as_dict(self, chi2_base: float) -> dict:
        b = self.best
        return {
            "name": self.name,
            "kind": self.kind,
            "physics": self.candidate.physics,
            "support": self.support,
            "in_sample_support": self.in_sample_support,
            "refined": self.refined,
            "explained": 1.0 - b.chi2 / chi2_base if chi2_base > 0 and math.isfinite(b.chi2) else 0.0,
            "best": asdict(b),
            "trials": [asdict(t) for t in self.trials],
            **({"screened": [asdict(t) for t in self.screened], "screened_out": self.screened_out}
               if self.screened else {}),
        }


def _fmt(values: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4g}" for k, v in values.items())


def _screen(evaluator, candidates: list[Candidate], keep: int, progress) -> list[Score]:
    """Every candidate's grid on the first recording alone; the `keep` best of each kind by it then
    on every other recording too (their grid points completed), the rest screened out. Why: the
    grid is most of a round's runs and most candidates are far behind on any one drop; the verdict
    still rests on trials with every recording (the cross-validated support), now only of those
    still in the running."""
    scores, firsts = [], {}
    for cand in candidates:
        score = Score(cand, [])
        for values in cand.scan_points():
            tr, comp = evaluator.screen_trial(cand, values)
            score.screened.append(tr)
            firsts[(cand.name, tuple(values.items()))] = comp
            if progress:
                n1 = max(comp.n, 1) if comp is not None else 1
                progress(f"screen {cand.name} {_fmt(values)}: #1 chi2/N {tr.chi2 / n1:.3g}")
        scores.append(score)
    for kind in ("extension", "description"):
        ranked = sorted(
            (s for s in scores if s.kind == kind), key=lambda s: min(t.chi2 for t in s.screened)
        )
        for k, score in enumerate(ranked):
            if k >= keep or not math.isfinite(min(t.chi2 for t in score.screened)):
                score.screened_out = True
                continue
            for tr1 in score.screened:
                first = firsts[(score.name, tuple(tr1.values.items()))]
                if first is None:
                    score.trials.append(Trial(dict(tr1.values), math.inf, math.nan, tr1.wall_s))
                    continue
                tr, comp = evaluator.complete_trial(score.candidate, tr1.values, first)
                score.trials.append(tr)
                if comp is not None and (score.comparison is None or comp.chi2 < score.comparison.chi2):
                    score.comparison = comp
                if progress:
                    n = max(evaluator.setting_n(), 1)
                    progress(f"{score.name} {_fmt(tr1.values)}: chi2/N {tr.chi2 / n:.3g}")
    return scores


def diagnose(
    evaluator: Evaluator,
    candidates: list[Candidate],
    progress: Callable[[str], None] | None = None,
    refine_budget: int = REFINE_BUDGET,
    screen: int | None = None,
    converged: float | None = None,
) -> list[Score]:
    """Every candidate on its coarse grid, then the best REFINE_PER_KIND of each kind refined, so
    that a grid which misses a number the model has cannot make new physics look necessary (nor
    the reverse). `screen` (several recordings, joint.JointEvaluator): the grid first on the first
    recording alone, only the `screen` best of each kind on the others (_screen). `converged`: a
    refinement stops once its simplex's chi^2 spread is below that many dispersions (a gain the
    support, in dispersions, cannot tell from none)."""
    if screen is not None and hasattr(evaluator, "screen_trial"):
        scores = _screen(evaluator, candidates, screen, progress)
    else:
        scores = []
        for cand in candidates:
            score = Score(cand, [])
            for values in cand.scan_points():
                tr, comp = evaluator.trial(cand, values)
                score.trials.append(tr)
                if comp is not None and (score.comparison is None or comp.chi2 < score.comparison.chi2):
                    score.comparison = comp
                if progress:
                    progress(
                        f"{cand.name} {_fmt(values)}: chi2/N {tr.chi2 / max(evaluator.setting_n(), 1):.3g}"
                    )
            scores.append(score)
    base = evaluator.base_chi2
    fatol = None
    if converged is not None:
        best = [s.comparison for s in scores if s.comparison is not None]
        if best:
            top = min(best, key=lambda c: c.chi2)
            fatol = converged * max(1.0, top.chi2 / _effective_samples(top))
    for kind in ("extension", "description"):
        ranked = sorted(
            (s for s in scores if s.kind == kind and math.isfinite(s.best.chi2)), key=lambda s: s.best.chi2
        )
        for rank_k, score in enumerate(ranked[:REFINE_PER_KIND]):
            if refine_budget < 1:
                break
            # the runner-up only when its grid gain is at least half the leader's: a refinement
            # can close such a gap, not a larger one
            if (
                rank_k
                and math.isfinite(base)
                and (base - score.best.chi2) < 0.5 * (base - ranked[0].best.chi2)
            ):
                break
            result = fit(
                evaluator, score.candidate, score.best.values, budget=refine_budget, progress=progress,
                fatol=fatol,
            )
            score.trials.extend(result.history)
            score.refined = True
            if result.comparison is not None and (
                score.comparison is None or result.comparison.chi2 < score.comparison.chi2
            ):
                score.comparison = result.comparison
    return scores


def _effective_samples(comp: Comparison) -> float:
    """N (1 - rho) / (1 + rho), rho the lag-one autocorrelation of the weighted residual per channel:
    a smooth residual is few independent samples, white noise all of them."""
    total = 0.0
    for c in comp.setting.channels:
        r = comp.residuals[c][comp.fitted_mask(c)]
        if r.size < 3:
            total += r.size
            continue
        r = r - r.mean()
        denom = float(r @ r)
        rho = float(r[1:] @ r[:-1]) / denom if denom > 0 else 0.0
        rho = min(max(rho, 0.0), 0.98)
        total += r.size * (1 - rho) / (1 + rho)
    return max(total, 2.0)


def match_level(comp: Comparison) -> float:
    """chi^2/N at or below which one recording's model matches: the noise's, or its calibrations'
    floor."""
    return NOISE_MATCH * max(1.0, comp.setting.floor or 0.0)


def spread_level(comp: Comparison) -> float:
    """chi^2/N one recording reaches with nothing changed, at 95 %, by its calibrations' spread: the
    floor's excess over the noise (floor - 1) is one nominal drop predicted from another, and what
    differs from drop to drop is the release state, three numbers (height, pitch, roll) whose
    linear part the set-up nuisances take; what is left of them is a residual of at most three
    independent shapes. A third nominal drop's excess over the floor's is then F(3, 3)-distributed:
    at 95 % it reaches F95_SET_UP times it. Capped where the closing verdict calls a residual
    unexplained. Why: rig drops repeat to chi^2/N 1.1-5.5 between nominal pairs, and 1.5 times one
    pair's floor called a third nominal drop "not explained". A recording released farther from
    its calibrations than they lie apart may read more (reach.py: what the calibrations' model-form
    excess lets the release difference carry)."""
    floor = comp.setting.floor
    level = match_level(comp)
    if floor and floor > 1.0:
        level = max(level, min(1.0 + F95_SET_UP * (floor - 1.0), UNEXPLAINED * floor))
    return max(level, 1.0 + release_excess(comp))


def release_excess(comp: Comparison) -> float:
    """What the recording's release beyond its calibrations' lets a nominal drop read over the
    noise (reach.Reach.excess; 0 without two calibrations, or for a drive, whose setting has no
    release)."""
    reach = getattr(comp.setting, "reach", None)
    return reach.excess(comp.setting.floor, NOISE_MATCH - 1.0) if reach is not None else 0.0


def within_spread(comp: Comparison) -> bool:
    """Every recording within its calibrations' drop-to-drop spread (spread_level)."""
    return all(p.reduced <= spread_level(p) for p in recordings(comp))


def recordings(comp: Comparison) -> list[Comparison]:
    """The comparisons a verdict holds each to its own floor: every recording of a joint one
    (joint.JointComparison.parts), else the comparison itself. Why: two set-ups' floors differ
    (a skewed drop repeats worse than a horizontal one), and a joint chi^2/N against the mean of
    the floors lets a change one recording shows plainly hide under the other's floor."""
    return list(getattr(comp, "parts", None) or [comp])


def matches(comp: Comparison) -> bool:
    """Every recording matches within its own noise or floor."""
    return all(p.reduced <= match_level(p) for p in recordings(comp))


def within_noise(comp: Comparison) -> bool:
    return all(p.reduced <= NOISE_MATCH for p in recordings(comp))


def left_unexplained(comp: Comparison) -> bool:
    """Some recording is still above UNEXPLAINED times its own floor (RMS above twice the noise)."""
    return any(p.reduced > UNEXPLAINED * max(1.0, p.setting.floor or 0.0) for p in recordings(comp))


def match_text(comp: Comparison, level: Callable[[Comparison], float] = match_level, note: str = "") -> str:
    """The chi^2/N of each recording against the level it would match at (`level`: match_level, or
    spread_level with note " at 95 %")."""
    parts = recordings(comp)
    if len(parts) == 1:
        return f"chi^2/N {comp.reduced:.2f}, at most {level(parts[0]):.2f}{note}"
    return "chi^2/N " + ", ".join(
        f"{p.reduced:.2f} (recording {k + 1}, at most {level(p):.2f}{note})" for k, p in enumerate(parts)
    )


def cross_validated_chi2(score: Score, parts: int) -> float | None:
    """Each recording predicted by the candidate's trial that fits the other recordings best (leave
    one recording out), summed: what the candidate's numbers carry from one drop to the next. None
    when no trial has every recording's chi^2."""
    trials = [t for t in score.trials if len(t.parts) == parts and all(math.isfinite(c) for c in t.parts)]
    if not trials:
        return None
    total = 0.0
    for k in range(parts):
        pick = min(trials, key=lambda t: sum(c for j, c in enumerate(t.parts) if j != k))
        total += pick.parts[k]
    return total


def rank(scores: list[Score], current: Comparison) -> dict:
    """Supports (see the module docstring) and the decision: the verdict's kind, the candidate, the
    candidates it cannot be told apart from, and the figures behind it. With several recordings
    (joint.py), the support is cross-validated: the chi^2 gained when each recording is predicted by
    the trial best on the others, less the same k ln(N_eff); the joint fit's own is kept beside it."""
    finite = [s for s in scores if s.comparison is not None and math.isfinite(s.best.chi2)]
    best_chi2 = min([s.best.chi2 for s in finite] + [current.chi2])
    best_comp = min([s.comparison for s in finite] + [current], key=lambda c: c.chi2)
    n_eff = _effective_samples(best_comp)
    phi = max(1.0, best_chi2 / n_eff)
    parts = len(getattr(current, "part_chi2", ()))
    for s in finite:
        k = len(s.candidate.parameters)
        penalty = k * math.log(max(n_eff, 2.0))
        s.in_sample_support = (current.chi2 - s.best.chi2) / phi - penalty
        cv = cross_validated_chi2(s, parts) if parts >= 2 else None
        s.support = s.in_sample_support if cv is None else (current.chi2 - cv) / phi - penalty
    ranked = sorted(finite, key=lambda s: -s.support)
    info = {
        "dispersion": phi,
        "effective_samples": n_eff,
        "reduced_chi2": current.reduced,
        "ranking": [(s.name, s.support) for s in ranked],
        "cross_validated": parts >= 2,
    }
    # Within the calibrations' drop-to-drop spread a supported candidate is no evidence either: it
    # fits what a repeated nominal drop would differ by (the support counts that as signal, since it
    # is measured against the noise, and the rig's nominal drops differ by several times the noise).
    if not ranked or ranked[0].support < SUPPORT or matches(current) or within_spread(current):
        nothing = matches(current) or within_noise(current) or within_spread(current)
        kind = "nothing" if nothing else "unexplained"
        return {**info, "verdict": kind, "candidate": None, "tied": []}
    top = ranked[0]
    tied = [s.name for s in ranked[1:] if top.support - s.support < max(TIE, RELATIVE_TIE * top.support)]
    return {**info, "verdict": top.kind, "candidate": top.name, "tied": tied}


def separating_measurement(a: Comparison, b: Comparison) -> str:
    """Where two candidates' best runs differ most against the noise: the channel (recorded or not)
    and the time, so the next recording can tell them apart."""
    s = a.setting
    sig_h = min((v for c, v in s.sigma.items() if c.endswith("_z")), default=3e-4)
    sig_a = min((v for c, v in s.sigma.items() if not c.endswith("_z")), default=1e-3)
    best = (0.0, "", 0.0, 0.0)
    for name, sim_name in CHANNELS.items():
        ra, rb = getattr(a, "raw", {}).get(sim_name), getattr(b, "raw", {}).get(sim_name)
        if ra is None or rb is None:
            continue
        tt = np.linspace(0.0, min(a.t_sim[-1], b.t_sim[-1], s.window_end), 600)
        d = np.interp(tt, a.t_sim, ra) - np.interp(tt, b.t_sim, rb)
        d = d - np.median(d[-100:])  # an offset is fitted anyway
        sig = sig_h if name.endswith("_z") else sig_a
        k = int(np.argmax(np.abs(d)))
        if abs(d[k]) / sig > best[0]:
            best = (abs(d[k]) / sig, name, float(tt[k]), float(d[k]))
    if not best[1]:
        return "no channel separates them"
    unit, scale = ("mm", 1e3) if best[1].endswith("_z") else ("mrad", 1e3)
    recorded = "recorded here, " if best[1] in s.channels else "not recorded here: "
    return (
        f"{best[1]} ({recorded}they differ by {abs(best[3]) * scale:.2f} {unit}, {best[0]:.1f} sigma, "
        f"at {best[2]:.3f} s after the release)"
    )


@dataclass
class FitResult:
    candidate: str
    values: dict[str, float]
    chi2_before: float
    chi2_after: float
    runs: int
    wall_s: float
    history: list[Trial] = field(default_factory=list)
    comparison: Comparison | None = None
    intervals: dict[str, tuple[float, float]] = field(default_factory=dict)  # 95 %
    identifiable: dict[str, bool] = field(default_factory=dict)
    interval_basis: dict = field(default_factory=dict)  # what the intervals rest on, when not the curvature

    def as_dict(self) -> dict:
        extra = {"interval_basis": self.interval_basis} if self.interval_basis else {}
        return {
            **extra,
            "candidate": self.candidate,
            "values": self.values,
            "chi2_before": self.chi2_before,
            "chi2_after": self.chi2_after,
            "runs": self.runs,
            "wall_s": self.wall_s,
            "intervals": {k: list(v) for k, v in self.intervals.items()},
            "identifiable": self.identifiable,
            "rms_after": self.comparison.summary()["rms"] if self.comparison else None,
            "holdout_chi2_after": self.comparison.holdout_chi2 if self.comparison else None,
        }


def fit(
    evaluator: Evaluator,
    candidate: Candidate,
    start: dict[str, float],
    *,
    budget: int = 30,
    progress: Callable[[str], None] | None = None,
    simplex_step: float = 0.12,
    fatol: float | None = None,
) -> FitResult:
    """Bounded Nelder-Mead on chi^2 over the unit cube of the candidate's ranges, from `start`, at
    most `budget` runs, the first simplex `simplex_step` wide in the cube. Why Nelder-Mead: each run
    is an adaptive-step simulation whose chi^2 has small steps in it as step sequences change, which
    finite-difference gradients would chase. `fatol`: stop once the simplex's chi^2 spread is
    below it and its points within CONVERGED_XATOL of each other (default: run out the budget
    short of a 0.003 unit-cube simplex)."""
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
        if tr.chi2 < best[0]:
            best[:] = [tr.chi2, values, comp]
        if progress:
            progress(
                f"fit {candidate.name} {_fmt(values)}: chi2/N {tr.chi2 / max(evaluator.setting_n(), 1):.4g}"
            )
        return tr.chi2 if math.isfinite(tr.chi2) else 1e30

    x0 = np.array([p.to_unit(start[p.name]) for p in candidate.parameters])
    n = x0.size
    d = simplex_step
    simplex = [x0] + [x0 + np.eye(n)[i] * (d if x0[i] < 1.0 - d else -d) for i in range(n)]
    minimize(
        objective,
        x0,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * n,
        options={
            "maxfev": budget,
            "xatol": 0.003 if fatol is None else CONVERGED_XATOL,
            "fatol": 1e-3 if fatol is None else fatol,
            "initial_simplex": np.clip(np.array(simplex), 0.0, 1.0),
        },
    )
    return FitResult(
        candidate.name,
        best[1] or dict(start),
        evaluator.base_chi2,
        best[0],
        evaluator.runs - runs0,
        evaluator.wall_s - wall0,
        history,
        best[2],
    )


def intervals(
    evaluator: Evaluator, candidate: Candidate, result: FitResult, phi: float, step: float = 0.03
) -> None:
    """95 % intervals of the fitted parameters from the chi^2 curvature along each (unit-cube step
    `step` either side; correlations between parameters are left out), scaled by the dispersion
    phi. A parameter whose chi^2 does not curve upwards is marked not identifiable here."""
    u0 = np.array([p.to_unit(result.values[p.name]) for p in candidate.parameters])
    c0 = result.chi2_after
    for i, p in enumerate(candidate.parameters):
        lo_u, hi_u = max(u0[i] - step, 0.0), min(u0[i] + step, 1.0)
        chis = []
        for u in (lo_u, hi_u):
            point = u0.copy()
            point[i] = u
            tr, _ = evaluator.trial(candidate, candidate.values(point))
            chis.append(tr.chi2)
        h1, h2 = u0[i] - lo_u, hi_u - u0[i]
        if h1 <= 0 or h2 <= 0 or not all(math.isfinite(c) for c in chis):
            curv = (
                (chis[1] - c0) / h2**2 * 2 if h1 <= 0 and h2 > 0 else (chis[0] - c0) / max(h1, 1e-9) ** 2 * 2
            )
        else:
            curv = 2 * (h2 * (chis[0] - c0) + h1 * (chis[1] - c0)) / (h1 * h2 * (h1 + h2))
        if not math.isfinite(curv) or curv <= 0:
            result.intervals[p.name] = (p.low, p.high)
            result.identifiable[p.name] = False
            continue
        half = 1.96 * math.sqrt(2.0 * phi / curv)
        lo, hi = p.from_unit(u0[i] - half), p.from_unit(u0[i] + half)
        result.intervals[p.name] = (lo, hi)
        value = result.values[p.name]
        result.identifiable[p.name] = (
            (u0[i] - half > 0 or u0[i] + half < 1)
            and half < 0.25
            and (value == 0 or (hi - lo) < abs(value) * 1.0)
        )


# ------------------------------------------------------------------ the whole loop


@dataclass
class Round:
    location: Location
    scores: list[Score]
    decision: dict
    text: str
    fit: FitResult | None = None
    adopted: bool = False

    def as_dict(self, chi2_base: float) -> dict:
        return {
            "location": self.location.as_dict(),
            "decision": self.decision,
            "verdict": self.text,
            "candidates": [s.as_dict(chi2_base) for s in sorted(self.scores, key=lambda s: -s.support)],
            "fit": self.fit.as_dict() if self.fit else None,
            "adopted": self.adopted,
        }


def _text(decision: dict, scores: list[Score], current: Comparison) -> str:
    by = {s.name: s for s in scores}
    if decision["verdict"] == "nothing":
        if not matches(current) and not within_noise(current):
            best = decision["ranking"][0] if decision["ranking"] else None
            said = (
                f"{best[0]} fits it closer (support {best[1]:.0f}), but no closer than a repeated drop "
                "differs" if best and best[1] >= SUPPORT else "no candidate is supported"
            )
            parts = recordings(current)
            wide = [(k, p) for k, p in enumerate(parts) if p.reduced > match_level(p) and release_excess(p)]
            where = "; ".join(
                (f"recording {k + 1} was " if len(parts) > 1 else "it was ")
                + p.setting.reach.describe()
                for k, p in wide
            )
            return (
                "nothing missing: the model is within the calibrations' drop-to-drop spread "
                f"({match_text(current, spread_level, '' if where else ' at 95 %')}); "
                + (f"{where}, so it may differ by more than they do (a calibration drop released like "
                   "it would tell); " if where else "")
                + said
            )
        return (
            f"nothing missing: the model matches within the noise ({match_text(current)}); "
            "no candidate is supported"
        )
    if decision["verdict"] == "unexplained":
        best = decision["ranking"][0] if decision["ranking"] else ("none", 0.0)
        return (
            f"not explained by the catalog: the model does not match ({match_text(current)}) and the best "
            f"candidate ({best[0]}) gains only {best[1]:.1f} (needs {SUPPORT:.0f})"
        )
    top = by[decision["candidate"]]
    word = "left out" if top.kind == "extension" else "re-tune"
    text = f"{word}: {top.name} ({top.candidate.physics}); support {top.support:.0f}"
    others = [s for s in scores if s.kind != top.kind and math.isfinite(s.support)]
    if others:
        rival = max(others, key=lambda s: s.support)
        other = "re-tuning" if top.kind == "extension" else "new physics"
        text += f", the best {other} ({rival.name}) {rival.support:.0f}"
    if decision["tied"]:
        names = ", ".join(decision["tied"])
        text += f"; it cannot be told apart from {names} on this recording (within {TIE:.0f} of its support)"
        seps = [
            top.comparison.setting.separating(top.comparison, by[n].comparison)
            for n in decision["tied"]
            if by[n].comparison is not None and top.comparison is not None
        ]
        if seps:
            text += "; the measurement that would separate them: " + "; ".join(seps)
    return text


POLISH_STEP = 0.03  # unit-cube width of the simplex a refined candidate's fit goes on with
CONVERGED_XATOL = 0.02  # unit-cube spread of a converged simplex (two thirds of the intervals' step)


def _predicts_worse(comp: Comparison, current: Comparison) -> bool:
    held, held_now = comp.holdout_chi2, current.holdout_chi2
    return held is not None and held_now is not None and held > held_now


def fit_order(scores: list[Score], current: Comparison, holdout_first: bool = False) -> list[Score]:
    """The supported candidates a round fits in turn (at most HOLDOUT_TRIES): by support; with
    `holdout_first`, those whose best run already predicts the held-out part worse than `current`
    after the others (each group still by support)."""
    supported = [sc for sc in sorted(scores, key=lambda sc: -sc.support)
                 if sc.support >= SUPPORT and sc.comparison is not None]
    if holdout_first:
        supported.sort(key=lambda sc: _predicts_worse(sc.comparison, current))  # stable
    return supported[:HOLDOUT_TRIES]


def _fit_chosen(evaluator, chosen: Score, current: Comparison, budget: int, polish_budget: int | None,
                progress, fatol: float | None = None) -> FitResult:
    """The round's fit of `chosen`: fresh, or (refined, with a polish budget) on from its refinement."""
    if polish_budget is None or not chosen.refined:
        return fit(evaluator, chosen.candidate, chosen.best.values, budget=budget, progress=progress,
                   fatol=fatol)
    if polish_budget < 1:
        return FitResult(chosen.name, dict(chosen.best.values), current.chi2, chosen.best.chi2, 0, 0.0, [],
                         chosen.comparison)
    return fit(evaluator, chosen.candidate, chosen.best.values, budget=polish_budget, progress=progress,
               simplex_step=POLISH_STEP, fatol=fatol)


def improve(
    evaluator: Evaluator,
    candidates: list[Candidate],
    *,
    rounds: int = 3,
    budget: int = 30,
    progress: Callable[[str], None] | None = None,
    refine_budget: int = REFINE_BUDGET,
    interval_fn: Callable | None = None,
    holdout_first: bool = False,
    polish_budget: int | None = None,
    screen: int | None = None,
    converged: float | None = None,
) -> tuple[Comparison, list[Round], str]:
    """Rounds of locate, diagnose, decide and fit, each adopting its verdict into the model the
    next round starts from (a greedy forward selection). Stops when the model matches within the
    noise, when nothing is supported, or (with a held-out part) when a fit predicts the held-out
    part worse (reported, not adopted). Returns the untouched model's comparison, the rounds and
    the closing verdict. `interval_fn` (evaluator, candidate, result, dispersion) sets the fits'
    intervals (default: `intervals`, the chi^2 curvature). `holdout_first`: the supported candidates
    whose best run so far already predicts the held-out part worse than the model as it is are
    fitted only after those that do not (a candidate far ahead on the scan does not lose its round
    to one the held-out part then rejects). `polish_budget`: a candidate the diagnosis refined is
    fitted on from its refined best with a simplex POLISH_STEP wide and that many runs (0: its
    refinement is its fit) instead of a fresh fit of `budget` runs. `screen`, `converged`: as in
    diagnose (the fits stop at the same convergence, in the round's dispersions)."""
    baseline = evaluator.compare()
    current = baseline
    done: list[Round] = []
    remaining = list(candidates)
    closing = ""
    for k in range(rounds):
        location = current.setting.locate(current)
        if matches(current):
            done.append(
                Round(
                    location,
                    [],
                    {"verdict": "nothing", "candidate": None, "tied": [], "reduced_chi2": current.reduced},
                    f"nothing {'more ' if k else ''}missing: the model matches within the noise "
                    f"({match_text(current)})",
                )
            )
            break
        if not remaining:
            break
        evaluator.base_chi2 = current.chi2
        if progress:
            progress(f"round {k + 1}: chi^2/N {current.reduced:.3g}; scanning {len(remaining)} candidates")
        scores = diagnose(evaluator, remaining, progress, refine_budget, screen, converged)
        decision = rank(scores, current)
        fatol = None if converged is None else converged * decision["dispersion"]
        text = _text(decision, scores, current)
        if decision["candidate"] is None:
            if k and decision["verdict"] == "nothing":
                text = "nothing more missing: " + text.split(": ", 1)[1]
            done.append(Round(location, scores, decision, text))
            break
        # With a held-out part, a fit that predicts it worse is not adopted, and the next supported
        # candidate is tried (at most HOLDOUT_TRIES): ranked by what the fit did not see.
        accepted, rejected, rejected_fits = None, [], []
        for chosen in fit_order(scores, current, holdout_first):
            result = _fit_chosen(evaluator, chosen, current, budget, polish_budget, progress, fatol)
            if result.comparison is None or (
                chosen.comparison is not None and chosen.comparison.chi2 < result.chi2_after
            ):
                result.values, result.chi2_after = dict(chosen.best.values), chosen.best.chi2
                result.comparison = chosen.comparison
            result.chi2_before = current.chi2
            (interval_fn or intervals)(evaluator, chosen.candidate, result, decision["dispersion"])
            held, held_now = result.comparison.holdout_chi2, current.holdout_chi2
            if held is not None and held_now is not None and held > held_now:
                rejected.append(
                    f"rejected: {chosen.name} fits the seen part better (chi^2 {current.chi2:.4g} -> "
                    f"{result.chi2_after:.4g}) but predicts the held-out part worse "
                    f"({held_now:.4g} -> {held:.4g})"
                )
                rejected_fits.append(result)
                continue
            accepted = (chosen, result)
            break
        if accepted is None:
            done.append(Round(location, scores, decision, "; ".join(rejected), rejected_fits[0]))
            break
        chosen, result = accepted
        if rejected:
            text = (
                "; ".join(rejected)
                + f"; then the next supported, {chosen.name} (support {chosen.support:.0f}), predicts it "
                "better: adopted"
            )
        if chosen.name != decision["candidate"]:
            decision["adopted"] = chosen.name
        done.append(Round(location, scores, decision, text, result, adopted=True))
        evaluator.base = evaluator.variant(chosen.candidate, result.values)
        current = result.comparison
        remaining = [c for c in remaining if c.name != chosen.name]
    if left_unexplained(current):
        rows = [r for r in current.phase_errors() if r.get("fitted", True)]
        worst = max(rows, key=lambda r: r["share"])
        closing = (
            f"not explained by the catalog: after {sum(r.adopted for r in done)} adopted candidate(s) "
            f"chi^2/N {current.reduced:.1f} is left (RMS "
            + ", ".join(current.rms_text(c) for c in current.setting.channels[:12])
            + (", ..." if len(current.setting.channels) > 12 else "")
            + f"); {worst['share'] * 100:.0f} % of it in the {worst['phase']} phase"
        )
    elif any(r.adopted for r in done):
        closing = (
            "explained: "
            + " + ".join(r.fit.candidate for r in done if r.adopted)
            + f" (chi^2/N {baseline.reduced:.2f} -> {current.reduced:.2f})"
        )
    else:
        closing = done[-1].text if done else "no rounds run"
    return baseline, done, closing


def outcome(baseline: Comparison, rounds: list[Round]) -> tuple[Comparison, dict[str, dict[str, float]]]:
    adopted = [r for r in rounds if r.adopted]
    final = adopted[-1].fit.comparison if adopted else baseline
    return final, {r.fit.candidate: r.fit.values for r in adopted}


def discrepancy(comp: Comparison) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """What a (calibrated) run still misses on its recording, on the simulation clock, per channel:
    the recording less the run and the fitted offset, from the impact on (zero before it: the free
    fall is gravity's). Added to every run on another recording of the same rig."""
    s = comp.setting
    out = {}
    for c in s.channels:
        t = s.recording.t[comp.masks[c]] + comp.shift
        d = -comp.residuals[c]
        d = np.where(t - comp.shift >= s.impact, d, 0.0)
        out[c] = (t, d)
    return out
