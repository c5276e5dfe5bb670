"""Several recordings of the same rig, with the same concealed change, diagnosed as one.

Why: on one drop, look-alikes (a backlash, a late preload, a soft preload, a bending module, a
weaker preload, a payload) all soften the legs at impact and differ by less than the rig's form
error; a lab separates them by measuring more, not by fitting harder. A second drop in another
set-up (the skewed attitude loads the legs unevenly) shows each of them differently, and one set
of physical numbers must explain both.

Each recording keeps what is its own: its run from its own release, its time shift, its filmed
points' offsets, its set-up nuisances, its calibration's discrepancy and floor. The physics is
shared: every candidate's trial runs the same variant from every recording's set-up, and the
trial's chi^2 is the sum. The chi^2 of each recording is kept with the trial, so identify.rank can
score a candidate by how well its best trial on the others predicts each recording (leave one
recording out), which is where a look-alike fitted to one drop fails on the next.

A JointComparison looks like a compare.Comparison to identify (chi2, n, reduced, residuals and
fitted_mask per channel, phase_errors, rms_text, summary), its channels named "#k channel".
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from archimede_fidelity import identify
from archimede_fidelity.compare import Comparison, Nuisance, Setting
from archimede_sim.model.extensions import Variant


def _key(k: int, channel: str) -> str:
    return f"#{k + 1} {channel}"


@dataclass(frozen=True)
class JointSetting:
    """The settings of every recording, as one for identify: channels and sigma by "#k channel",
    the floor the parts' mean (the report's summary; the verdicts hold each recording to its own,
    identify.matches)."""

    parts: tuple[Setting, ...]

    @property
    def channels(self) -> list[str]:
        return [_key(k, c) for k, s in enumerate(self.parts) for c in s.channels]

    @property
    def sigma(self) -> dict[str, float]:
        return {_key(k, c): v for k, s in enumerate(self.parts) for c, v in s.sigma.items()}

    @property
    def floor(self) -> float | None:
        floors = [s.floor for s in self.parts if s.floor is not None]
        return float(np.mean(floors)) if floors else None

    def locate(self, comp: JointComparison):
        """Where the first recording differs (the report's location; the others are in summary)."""
        return self.parts[0].locate(comp.parts[0])

    def separating(self, a: JointComparison, b: JointComparison) -> str:
        return "; ".join(
            f"recording {k + 1}: {s.separating(pa, pb)}"
            for k, (s, pa, pb) in enumerate(zip(self.parts, a.parts, b.parts, strict=True))
        )


@dataclass
class JointComparison:
    setting: JointSetting
    parts: list[Comparison]

    @property
    def chi2(self) -> float:
        return float(sum(p.chi2 for p in self.parts))

    @property
    def part_chi2(self) -> tuple[float, ...]:
        return tuple(float(p.chi2) for p in self.parts)

    @property
    def n(self) -> int:
        return int(sum(p.n for p in self.parts))

    @property
    def reduced(self) -> float:
        return self.chi2 / max(self.n, 1)

    @property
    def shift(self) -> float:
        return self.parts[0].shift

    @property
    def holdout_chi2(self) -> float | None:
        return None

    def _split(self, key: str) -> tuple[Comparison, str]:
        k, channel = key[1:].split(" ", 1)
        return self.parts[int(k) - 1], channel

    @property
    def residuals(self) -> dict[str, np.ndarray]:
        return {_key(k, c): r for k, p in enumerate(self.parts) for c, r in p.residuals.items()}

    def fitted_mask(self, key: str) -> np.ndarray:
        part, channel = self._split(key)
        return part.fitted_mask(channel)

    def rms(self, key: str) -> float:
        part, channel = self._split(key)
        return part.rms(channel)

    def rms_text(self, key: str) -> str:
        part, channel = self._split(key)
        return f"{key.split(' ', 1)[0]} " + part.rms_text(channel)

    def phase_errors(self) -> list[dict]:
        """Every recording's phases, their shares of the joint chi^2."""
        rows = []
        total = self.chi2 or 1.0
        for k, p in enumerate(self.parts):
            for row in p.phase_errors():
                rows.append({**row, "phase": f"{row['phase']} (recording {k + 1})",
                             "share": row["share"] * p.chi2 / total})
        return rows

    def summary(self) -> dict:
        return {
            "chi2": self.chi2,
            "samples": self.n,
            "reduced_chi2": self.reduced,
            "rms": {key: self.rms(key) for key in self.setting.channels},
            "set_up": {
                _key(k, name): {"change": v, "sigma": sd}
                for k, p in enumerate(self.parts)
                for name, (v, sd) in p.nuisances.items()
            },
            "recordings": [p.summary() for p in self.parts],
        }


@dataclass
class Part:
    """One recording's own: its run (from its release), its setting, its set-up slopes."""

    run: identify.RunFunction
    setting: Setting
    set_up: Callable[[Variant], tuple[Nuisance, ...]] | None = None


class JointEvaluator(identify.Evaluator):
    """identify.Evaluator over several recordings: one variant, every recording's run and
    comparison, the chi^2 summed (the per-recording ones kept for the cross-validated rank).

    `threads`: the recordings' runs of one trial at the same time (each run is compiled C called
    through ctypes, which lets go of the interpreter, and builds its own model), for a diagnosis
    that has the cores to itself; 1 runs them one after another. `screen_trial` runs the first
    recording alone and `complete_trial` the others for a screened trial (identify.diagnose's
    screening): a candidate a first drop already rules out costs one run, not one per recording."""

    def __init__(self, parts: list[Part], rover, threads: int = 1):
        super().__init__(parts[0].run, rover, JointSetting(tuple(p.setting for p in parts)))
        self.parts = parts
        self.threads = max(1, int(threads))
        self._part_slopes: tuple[Variant | None, list[tuple[Nuisance, ...]]] = (None, [])

    def part_nuisances(self) -> list[tuple[Nuisance, ...]]:
        if self._part_slopes[0] is not self.base:
            start = time.perf_counter()
            slopes = self._map(lambda p: p.set_up(self.base) if p.set_up else (), self.parts)
            self.runs += sum(2 * len(s) for s in slopes)
            self.wall_s += time.perf_counter() - start
            self._part_slopes = (self.base, slopes)
        return self._part_slopes[1]

    def _map(self, fn, items: list) -> list:
        if self.threads < 2 or len(items) < 2:
            return [fn(x) for x in items]
        with ThreadPoolExecutor(min(self.threads, len(items))) as pool:
            return list(pool.map(fn, items))

    def _compare_parts(self, variant: Variant, which: list[int]) -> list[Comparison]:
        slopes = self.part_nuisances()

        def one(k: int) -> Comparison:
            part, nuis = self.parts[k], slopes[k]
            t, raw = part.run(variant)
            return part.setting.compare_run(t, raw, nuis) if nuis else part.setting.compare_run(t, raw)

        start = time.perf_counter()
        try:
            return self._map(one, which)
        finally:
            self.runs += len(which)
            self.wall_s += time.perf_counter() - start

    def compare(self, candidate=None, values=None) -> JointComparison:
        comps = self._compare_parts(self.variant(candidate, values), list(range(len(self.parts))))
        joint = JointComparison(self.setting, comps)
        self.samples = joint.n
        return joint

    def screen_trial(self, candidate, values) -> tuple[identify.Trial, Comparison | None]:
        """The trial on the first recording alone (its chi^2, its comparison)."""
        start = time.perf_counter()
        try:
            (comp,) = self._compare_parts(self.variant(candidate, values), [0])
        except (FloatingPointError, ValueError):
            return identify.Trial(dict(values), math.inf, math.nan, time.perf_counter() - start), None
        return identify.Trial(dict(values), comp.chi2, comp.shift, time.perf_counter() - start,
                              (comp.chi2,)), comp

    def complete_trial(
        self, candidate, values, first: Comparison
    ) -> tuple[identify.Trial, JointComparison | None]:
        """A screened trial on every other recording, joined with its first recording's comparison."""
        start = time.perf_counter()
        try:
            rest = self._compare_parts(self.variant(candidate, values), list(range(1, len(self.parts))))
        except (FloatingPointError, ValueError):
            return identify.Trial(dict(values), math.inf, math.nan, time.perf_counter() - start), None
        joint = JointComparison(self.setting, [first, *rest])
        self.samples = joint.n
        return identify.Trial(dict(values), joint.chi2, joint.shift, time.perf_counter() - start,
                              joint.part_chi2), joint
