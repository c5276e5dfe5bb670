"""Candidate physics for the fidelity tool: what the model may have left out, each with the
parameters a fit may vary and the range it may vary them over.

Two kinds, so that a diagnosis can tell them apart: an EXTENSION adds physics the model does not
have (the paper's Section 4 names wheel-axle play, steering-hub compliance and S-structure
backlash); a DESCRIPTION candidate re-tunes numbers the model already has (the module damping
c_q, the preloads m0, the preload sharpness f). Missing physics is only named when it explains more of the
difference than re-tuning does.

Ranges are physical, not convenient: a drive-train gap beyond 0.6 rad (34 degrees) or a
backlash beyond 0.03 rad would be visible on the prototype by hand.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from archimede_sim import extensions as ext
from archimede_sim.model import joint_preloads


@dataclass(frozen=True)
class Parameter:
    """One fitted number: its bounds, whether it varies over decades (log), and the coarse values
    a diagnosis tries first."""

    name: str
    low: float
    high: float
    scan: tuple[float, ...]
    log: bool = False
    unit: str = ""

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"parameter {self.name}: low {self.low} must be below high {self.high}")
        if self.log and self.low <= 0:
            raise ValueError(f"parameter {self.name}: a log-scaled range must be positive")
        for v in self.scan:
            if not self.low <= v <= self.high:
                raise ValueError(f"parameter {self.name}: scan value {v} outside [{self.low}, {self.high}]")

    def from_unit(self, s: float) -> float:
        """The value at s in [0, 1] of the (log-)range: the fit works in that cube."""
        s = min(max(float(s), 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.low) + s * (math.log(self.high) - math.log(self.low)))
        return self.low + s * (self.high - self.low)

    def to_unit(self, value: float) -> float:
        if self.log:
            return (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return (value - self.low) / (self.high - self.low)


@dataclass(frozen=True)
class Setup:
    """What a candidate at given values asks of a run."""

    extensions: tuple[ext.Extension, ...] = ()
    extension_values: dict[str, float] = field(default_factory=dict)
    overrides: dict[str, float] = field(default_factory=dict)

    def plus(self, other: Setup) -> Setup:
        """Both setups' extensions, values and overrides in one (other's win on a clash)."""
        names = {e.name for e in self.extensions}
        return Setup(self.extensions + tuple(e for e in other.extensions if e.name not in names),
                     {**self.extension_values, **other.extension_values},
                     {**self.overrides, **other.overrides})


@dataclass(frozen=True)
class Candidate:
    name: str
    kind: str                    # "extension" (new physics) or "description" (re-tuned number)
    physics: str                 # one sentence: what it is and what it would change
    parameters: tuple[Parameter, ...]
    setup: Callable[[object, dict[str, float]], Setup]  # (rover, values) -> Setup

    def values(self, unit_point) -> dict[str, float]:
        return {p.name: p.from_unit(s) for p, s in zip(self.parameters, unit_point, strict=True)}

    def scan_points(self) -> list[dict[str, float]]:
        """The coarse grid: every combination of the parameters' scan values."""
        points = [{}]
        for p in self.parameters:
            points = [{**pt, p.name: v} for pt in points for v in p.scan]
        return points


def _with(e: ext.Extension, values: dict[str, float]) -> Setup:
    """The extension at the candidate's values (its other parameters at their defaults)."""
    return Setup((e,), {f"{e.name}.{k}": v for k, v in values.items()})


def _drive_train_play(rover, values):
    return _with(ext.drive_train_play(torque_limit=rover.motors.stall_torque), values)


def _steer_hub(rover, values):
    return _with(ext.steer_hub_compliance(), values)


def _backlash(rover, values):
    ss = rover.s_structure
    return _with(ext.s_structure_backlash(joint_preloads(rover), ss.stiffness, ss.sharpness), values)


def _preload_rate(rover, values):
    return _with(ext.preload_rate_softening(joint_preloads(rover), rover.s_structure.sharpness), values)


def _joint_friction(rover, values):
    return _with(ext.module_joint_friction(), values)


def _module_damping(rover, values):
    return Setup(overrides={"s_structure.damping": values["damping"]})


def _preload_scale(rover, values):
    from archimede_description import WHEELS

    pre = rover.s_structure.preload
    return Setup(overrides={f"s_structure.preload.{w}.{tau}.m0": getattr(pre[w], tau).m0 * values["scale"]
                            for w in WHEELS for tau in ("tau_1", "tau_2")})


def _preload_sharpness(rover, values):
    return Setup(overrides={"s_structure.sharpness": values["sharpness"]})


CANDIDATES: dict[str, Candidate] = {c.name: c for c in (
    Candidate("drive_train_play", "extension",
              "play and wind-up in each drive train (paper Section 4: wheel-axle play): a wheel held by "
              "its drive motor still turns a little on its axle, so a foot on the ground can roll instead "
              "of being braced by friction, and the wheel's inertia no longer turns rigidly with its leg",
              (Parameter("gap", 0.0, 0.6, (0.05, 0.2, 0.5), unit="rad"),
               Parameter("stiffness", 0.05, 20.0, (0.3, 3.0), log=True, unit="N m/rad")),
              _drive_train_play),
    Candidate("steer_hub_compliance", "extension",
              "a torsional spring-damper at each steering hub in place of the stiff steer loop (paper "
              "Section 4: the wheels turned about their steer axes on impact)",
              (Parameter("stiffness", 0.1, 50.0, (0.3, 2.0, 10.0), log=True, unit="N m/rad"),),
              _steer_hub),
    Candidate("s_structure_backlash", "extension",
              "a free gap in each S-structure before its preloaded spring engages (paper Section 4: "
              "S-structure backlash): the legs start folding under a lighter load",
              (Parameter("gap", 0.0, 0.03, (0.002, 0.005, 0.01), unit="rad"),),
              _backlash),
    Candidate("preload_rate_softening", "extension",
              "the S-structure preload reaching the joint only as fast as its elastic cable stretches "
              "(paper Section 3.5: elastic cables, a cable loop, backlash): a leg folding fast at "
              "impact meets little of its preload, a leg at rest all of it",
              (Parameter("rate", 0.1, 30.0, (0.5, 1.5, 5.0), log=True, unit="rad/s"),),
              _preload_rate),
    Candidate("module_joint_friction", "extension",
              "dry friction in the eight module hinges: a folding leg loses energy at a constant torque, "
              "so it stops ringing in a few periods instead of decaying geometrically",
              (Parameter("torque", 0.0, 0.5, (0.05, 0.15, 0.3), unit="N m"),),
              _joint_friction),
    Candidate("module_damping", "description",
              "the module joints' viscous damping c_q (s_structure.damping) re-tuned: no new physics",
              (Parameter("damping", 1e-3, 1.0, (0.003, 0.03, 0.3), log=True, unit="N m s/rad"),),
              _module_damping),
    Candidate("preload_scale", "description",
              "the eight S-structure preloads m0 (s_structure.preload) scaled together: the paper measured "
              "them with some uncertainty, and a leg folds under a load the preload sets, no new physics",
              (Parameter("scale", 0.5, 1.2, (0.6, 0.75, 0.9), unit="1"),),
              _preload_scale),
    Candidate("preload_sharpness", "description",
              "the S-structures' preload sharpness f (s_structure.sharpness) re-tuned: the paper's own "
              "knob for a preload that engages smoothly (backlash, elastic cables), no new physics",
              (Parameter("sharpness", 30.0, 3.0e4, (100.0, 1000.0, 3000.0), log=True, unit="1/rad"),),
              _preload_sharpness),
)}


def select(names: list[str] | None) -> list[Candidate]:
    """The named candidates (all when None); an unknown name fails naming it and the known ones."""
    if not names:
        return list(CANDIDATES.values())
    unknown = [n for n in names if n not in CANDIDATES]
    if unknown:
        raise KeyError(f"unknown candidate {unknown[0]!r}; known: {', '.join(CANDIDATES)}")
    return [CANDIDATES[n] for n in names]


def fitted_setup(rover, fitted: dict) -> Setup:
    """The setup of a fidelity report's fitted candidates ({name: {parameter: value}}), checked
    against the registry: an unknown candidate or parameter, or a value outside its range, fails
    naming it."""
    setup = Setup()
    for name, values in fitted.items():
        if name not in CANDIDATES:
            raise ValueError(f"{name}: unknown candidate; known: {', '.join(CANDIDATES)}")
        cand = CANDIDATES[name]
        known = {p.name: p for p in cand.parameters}
        if not isinstance(values, dict) or set(values) != set(known):
            raise ValueError(f"{name}: needs exactly the parameters {sorted(known)}, got "
                             f"{sorted(values) if isinstance(values, dict) else values!r}")
        for key, value in values.items():
            p = known[key]
            if not isinstance(value, (int, float)) or not p.low <= value <= p.high:
                raise ValueError(f"{name}.{key}: must be a number in [{p.low}, {p.high}], got {value!r}")
        setup = setup.plus(cand.setup(rover, {k: float(v) for k, v in values.items()}))
    return setup
