"""One diagnosis of a drive recording, end to end: its re-simulation, rounds, report, fitted model.

The run function is the re-simulation (resim.resimulate) with the candidate's Variant on top of
the model it started from (the recording's own, or a given one); the comparison is
drive_compare's over every channel both have except the re-computed commands (they say what the
loop did, not how the rover moved). The rounds, the verdicts with their ties and "not explained"
and the fits are archimede_fidelity.identify's, as for drops, with three differences a drive needs:
the intervals are drive_intervals' (a drive's samples are neither independent nor its residual
noise alone), the supported candidates whose best run already predicts the held-out part worse
are fitted last, and the winner's fit goes on from its refinement (a fresh fit repeated it). What
is adopted leaves as a fitted-model file (archimede_sim.plant.fitted) that `up sim` and `resim` load.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from archimede_fidelity import identify
from archimede_fidelity.candidates import Candidate
from archimede_fidelity.drive_compare import setting_for_drive
from archimede_fidelity.drive_intervals import block_intervals
from archimede_fidelity.drive_log import Drive
from archimede_fidelity.resim import resimulate
from archimede_sim.model.extensions import Variant
from archimede_sim.plant.fitted import LATENCY

EXCLUDED = ("command",)
MAX_HOLDOUT_SHARE = 0.8
POLISH_MIN = 3  # runs a refined candidate's fit goes on for at least (its budget counts the refinement's)


class DriveRunner:
    """The run function: the drive re-simulated on the model plus a Variant. A variant asked for
    again (a bounded simplex clipped onto a range's edge, an interval's step landing on a scanned
    point) is answered from the runs already made: the re-simulation is deterministic, so the
    answer is the same run, and `cached` says how many were spared."""

    KEEP = 64  # runs remembered (each a drive's outputs: a few MB at most)

    def __init__(self, drive: Drive, mode: str, model, rover, terrain=None):
        self.drive, self.mode, self.model, self.rover, self.terrain = drive, mode, model, rover, terrain
        self.cached = 0
        self._runs: dict[str, dict] = {}

    @staticmethod
    def key(variant: Variant) -> str:
        exts = tuple((e.name, e.body, e.contact) for e in variant.extensions)
        return repr((exts, sorted(variant.extension_values.items()), sorted(variant.overrides.items())))

    def __call__(self, variant: Variant):
        key = self.key(variant)
        if key in self._runs:
            self.cached += 1
            return None, self._runs[key]
        result = resimulate(self.drive, mode=self.mode, model=self.model, extra=variant, rover=self.rover,
                            terrain=self.terrain)
        if len(self._runs) >= self.KEEP:
            self._runs.pop(next(iter(self._runs)))
        self._runs[key] = result.outputs
        return None, result.outputs


def run_drive_diagnosis(
    drive: Drive,
    candidates: list[Candidate],
    *,
    mode: str = "bus",
    model=None,
    rounds: int = 2,
    budget: int = 20,
    holdout_share: float | None = None,
    progress: Callable[[str], None] | None = None,
    terrain=None,
    terrain_name: str = "",
) -> dict:
    """The whole diagnosis of `drive`; the report (plain data), with the comparisons kept under the
    private key "_comparisons" for plotting and the fitted model under "_fitted" (FittedModel).
    `terrain`: the ground to re-simulate on instead of the recording's (resim.resimulate)."""
    from archimede_description import load_rover
    from archimede_kinematics.model import model_from_rover
    from archimede_sim.plant.fitted import FittedModel

    start = time.perf_counter()
    rover = drive.scenario.rover if drive.scenario is not None else load_rover()
    base_model = model if model is not None else (drive.scenario.model if drive.scenario else FittedModel())
    first = resimulate(
        drive, mode=mode, model=base_model, rover=rover, terrain=terrain, terrain_name=terrain_name
    )
    holdout_from = None
    if holdout_share is not None:
        if not 0.0 < holdout_share <= MAX_HOLDOUT_SHARE:
            raise ValueError(f"holdout share must be in (0, {MAX_HOLDOUT_SHARE}], got {holdout_share}")
        holdout_from = first.end - holdout_share * (first.end - first.start)
    setting = setting_for_drive(
        drive,
        first.outputs,
        model_from_rover(rover),
        start=first.start,
        end=first.end,
        exclude=EXCLUDED,
        holdout_from=holdout_from,
    )
    if not setting.channels:
        raise ValueError(f"{drive.source}: the recording and its re-simulation share no channel to compare")
    runner = DriveRunner(drive, mode, base_model, rover, terrain)
    evaluator = identify.Evaluator(runner, rover, setting)
    baseline, done, closing = identify.improve(
        evaluator, candidates, rounds=rounds, budget=budget, progress=progress,
        interval_fn=block_intervals, holdout_first=True,
        polish_budget=max(budget - identify.REFINE_BUDGET, POLISH_MIN),
    )
    final, fitted = identify.outcome(baseline, done)
    total = FittedModel.from_variant(
        Variant(overrides={} if not base_model.latency else {LATENCY: base_model.latency})
        .plus(base_model.variant)
        .plus(evaluator.base),
        base_model.source,
    )
    first_adopted = next((r for r in done if r.adopted), None)
    return {
        "settings": {
            "recording": drive.source,
            "mode": mode,
            "channels": setting.channels,
            "candidates": [c.name for c in candidates],
            "rounds": rounds,
            "budget": budget,
            "holdout_share": holdout_share,
            "holdout_from": holdout_from,
            "window": {"start": setting.start, "end": setting.end},
        },
        "resim": {
            "setup": first.setup,
            "initial": first.initial,
            "model": first.model,
            "time_base": drive.time_base,
            "notes": drive.notes + first.notes,
            "wall_s": first.wall_s,
        },
        "noise": setting.sigma,
        "segments": [s.as_dict() for s in setting.segments],
        "baseline": baseline.summary(),
        "rounds": [r.as_dict(baseline.chi2) for r in done],
        "verdict": closing,
        "named": first_adopted.fit.candidate if first_adopted else None,
        "tied": first_adopted.decision.get("tied", []) if first_adopted else [],
        "final": {
            **final.summary(),
            "fitted": fitted,
            "model": total.variant.as_dict(),
            "latency_s": total.latency,
            "intervals": {
                r.fit.candidate: {k: list(v) for k, v in r.fit.intervals.items()} for r in done if r.adopted
            },
            "identifiable": {r.fit.candidate: r.fit.identifiable for r in done if r.adopted},
            "segments": final.phase_errors(),
        },
        "runs": evaluator.runs + 1 - runner.cached,
        "runs_cached": runner.cached,
        "wall_s": time.perf_counter() - start,
        "run_wall_s": evaluator.wall_s + first.wall_s,
        "_comparisons": (
            baseline,
            [r.fit.comparison for r in done if r.adopted],
            [r.fit.candidate for r in done if r.adopted],
        ),
        "_fitted": total,
    }


def fitted_file_about(report: dict) -> dict:
    """What a drive-model.json says about where it came from (for the reader; not read back)."""
    return {
        "fitted_on": report["settings"]["recording"],
        "mode": report["settings"]["mode"],
        "verdict": report["verdict"],
        "intervals": report["final"]["intervals"],
        "reduced_chi2": {
            "as_started": report["baseline"]["reduced_chi2"],
            "fitted": report["final"]["reduced_chi2"],
        },
    }
