"""How far a recording's release lies beyond its calibrations', and what drop-to-drop spread that
lets in.

Why: a floor is one calibration predicted from the other, so it measures how the model's
discrepancy with the rig changes over *their* release spacing. A recording released farther from
them (in pitch or roll) can differ from its calibrations by more, with nothing changed. On the
independent rig, two no-effect drops released about 7 mrad from calibrations that lay under
3 mrad apart read chi^2/N 2.1 and 1.9 against floors of 1.0 and 0.9, and were "explained" by a
look-alike. The discrepancy's change grows with the release difference, its chi^2 excess as the
square of it (a linear sensitivity), taken per release number since two drops cannot say which
one the rig is sensitive to. That reach is bounded by the calibrations' own model-form excess,
their chi^2/N against the calibrated model without any discrepancy: what the recording would read
if the discrepancy did not carry over at all. On the own simulator that excess is nil, so
nothing widens there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RELEASE = ("pitch", "roll")  # the release numbers a recording measures (its free fall's attitude)

State = dict[str, tuple[float, float]]  # release number -> (value, sigma)


def release_state(initial: dict[str, dict]) -> State:
    """A drop's release as its recording measured it (diagnosis.initial_conditions' "recorded"
    entries). Why not the release height: no recording measures it (the filmed points' offsets
    are unknown), and the set-up change fitted for it on a calibration, which has no discrepancy
    to add, takes up model-form error too (on the rig it ran to its 1.5 mm limit on both)."""
    return {
        name: (float(initial[name]["value"]), float(initial[name]["sigma"]))
        for name in RELEASE
        if name in initial and str(initial[name].get("source", "")).startswith("recorded")
    }


@dataclass(frozen=True)
class Reach:
    """The calibrations' release states and model-form excess, and the recording's release."""

    calibrations: tuple[State, ...]
    form_excess: float
    recording: State | None = None

    def at(self, initial: dict[str, dict]) -> Reach:
        return Reach(self.calibrations, self.form_excess, release_state(initial))

    def ratio(self) -> tuple[float, str, float, float]:
        """The largest over the release numbers of the recording's distance from the
        calibrations' mean over their distance apart (at least twice their measurement sigma, so
        two drops released alike do not make any distance infinite): (ratio, number, distance,
        spacing)."""
        best = (0.0, "", 0.0, 0.0)
        for name in RELEASE:
            cals = [c[name] for c in self.calibrations if name in c]
            if self.recording is None or name not in self.recording or len(cals) < 2:
                continue
            values = [v for v, _ in cals]
            spacing = max(values) - min(values)
            floor = 2.0 * math.sqrt(sum(s * s for _, s in cals) / len(cals))
            distance = abs(self.recording[name][0] - sum(values) / len(values))
            r = distance / max(spacing, floor, 1e-12)
            if r > best[0]:
                best = (r, name, distance, spacing)
        return best

    def excess(self, floor: float | None, quiet: float) -> float:
        """The chi^2/N excess over the noise a nominal drop released where the recording was may
        read: the pair's own (at least `quiet`, what a pair hides within the noise) times the ratio
        squared, at most the form excess; nil when the recording lies no farther out than the
        calibrations lie apart."""
        r = self.ratio()[0]
        if r <= 1.0 or self.form_excess <= 0.0:
            return 0.0
        pair = max((floor or 1.0) - 1.0, quiet)
        return min(self.form_excess, pair * r * r)

    def summary(self) -> dict:
        """The report's: how far out the recording was released, and where."""
        r, name, distance, spacing = self.ratio()
        return {"ratio": r, "number": name, "distance": distance, "spacing": spacing,
                "form_excess": self.form_excess}

    def describe(self) -> str:
        _, name, distance, spacing = self.ratio()
        return (
            f"released {distance * 1e3:.1f} mrad in {name} from its calibrations' mean, which lie "
            f"{spacing * 1e3:.1f} mrad apart"
        )


def from_calibrations(summaries: list[dict]) -> Reach | None:
    """The calibrations' Reach from their comparison summaries (diagnosis.calibrate's, with the
    initial condition under "initial"): None with fewer than two."""
    if len(summaries) < 2:
        return None
    states = tuple(release_state(s["initial"]) for s in summaries)
    return Reach(states, min(s["reduced_chi2"] for s in summaries) - 1.0)
