"""The catalog: physics the model may have left out, or numbers it may have wrong, each with its
physical meaning and the range a fit may vary it over.

Two kinds, so that a verdict can tell them apart: an EXTENSION adds physics the model does not
have (the paper's Section 4 names wheel-axle play, steering-hub compliance and S-structure
backlash; a rig also has compliant tyres and links, hinge friction, a weak drive); a DESCRIPTION
candidate re-tunes numbers the model already has (damping, preloads, sharpness, the chassis mass
and its centre, the ground's contact and friction).

Ranges cover what is physically plausible on a rover of this size, not what is convenient: a
drive-train gap beyond 0.6 rad (34 degrees) or a backlash beyond 0.05 rad would be seen by hand,
a payload beyond 0.8 kg is more than half the chassis. Each candidate builds an
archimede_sim.model.extensions.Variant (extensions, values, description overrides): the simulator's
public interface, nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import reduce

from archimede_sim.model import extensions as ext
from archimede_sim.model.extensions import Variant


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
        """The value at s in [0, 1] of the (log-)range: fits work in that cube."""
        s = min(max(float(s), 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.low) + s * (math.log(self.high) - math.log(self.low)))
        return self.low + s * (self.high - self.low)

    def to_unit(self, value: float) -> float:
        if self.log:
            return (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        return (value - self.low) / (self.high - self.low)


@dataclass(frozen=True)
class Candidate:
    name: str
    kind: str  # "extension" (new physics) or "description" (re-tuned number)
    physics: str  # what it is and what it would change
    parameters: tuple[Parameter, ...]
    variant: Callable[[object, dict[str, float]], Variant]  # (rover, values) -> Variant

    def values(self, unit_point) -> dict[str, float]:
        return {p.name: p.from_unit(s) for p, s in zip(self.parameters, unit_point, strict=True)}

    def scan_points(self) -> list[dict[str, float]]:
        points = [{}]
        for p in self.parameters:
            points = [{**pt, p.name: v} for pt in points for v in p.scan]
        return points


def _with(e: ext.Extension, values: dict[str, float]) -> Variant:
    return Variant((e,), {f"{e.name}.{k}": v for k, v in values.items()})


def scaled(*numbers: tuple[str, str]) -> Callable[[object, dict[str, float]], Variant]:
    """The variant of a DESCRIPTION candidate that scales numbers the description has: each
    (key, value) pair overrides the number at the dotted with_overrides `key` (read from the rover
    by that same name) with itself times the fitted value named `value`."""

    def variant(rover, values: dict[str, float]) -> Variant:
        return Variant(overrides={key: reduce(getattr, key.split("."), rover) * values[value]
                                  for key, value in numbers})

    return variant


def _preload_scale(rover, values):
    from archimede_description import WHEELS

    pre = rover.s_structure.preload
    return Variant(
        overrides={
            f"s_structure.preload.{w}.{tau}.m0": getattr(pre[w], tau).m0 * values["scale"]
            for w in WHEELS
            for tau in ("tau_1", "tau_2")
        }
    )


def _payload(rover, values):
    """A compact payload of `mass` at (dx forward, dy left) of G: the chassis mass and, by the
    parallel-axis theorem, its inertia (given in leg axes, x right and y forward) grow; the weight's
    moment about G comes from the centre_of_mass_offset extension."""
    m, dx, dy = values["mass"], values["dx"], values["dy"]
    c = rover.chassis
    over = {
        "chassis.mass": c.mass + m,
        "chassis.inertia.xx": max(c.inertia.xx + m * dx * dx, 0.2 * c.inertia.xx),
        "chassis.inertia.yy": max(c.inertia.yy + m * dy * dy, 0.2 * c.inertia.yy),
        "chassis.inertia.zz": max(c.inertia.zz + m * (dx * dx + dy * dy), 0.2 * c.inertia.zz),
    }
    e = ext.centre_of_mass_offset(gravity=rover.ground.gravity)
    return Variant(
        (e,),
        {
            "centre_of_mass_offset.dx": dx,
            "centre_of_mass_offset.dy": dy,
            "centre_of_mass_offset.mass": c.mass + m,
        },
        over,
    )


P = Parameter
CANDIDATES: dict[str, Candidate] = {
    c.name: c
    for c in (
        Candidate(
            "drive_train_play",
            "extension",
            "play and wind-up in each drive train (paper Section 4: wheel-axle play): a wheel held by its "
            "motor still turns a little on its axle, so a foot can roll instead of being braced",
            (
                P("gap", 0.0, 0.6, (0.05, 0.2, 0.5), unit="rad"),
                P("stiffness", 0.05, 100.0, (0.5, 10.0), log=True, unit="N m/rad"),
            ),
            lambda r, v: _with(ext.drive_train_play(torque_limit=r.motors.model("drive").stall_torque), v),
        ),
        Candidate(
            "steer_hub_compliance",
            "extension",
            "a torsional spring-damper at each steering hub in place of the stiff steer loop (paper "
            "Section 4: the wheels turned about their steer axes on impact)",
            (P("stiffness", 0.1, 50.0, (0.3, 2.0, 10.0), log=True, unit="N m/rad"),),
            lambda r, v: _with(ext.steer_hub_compliance(), v),
        ),
        Candidate(
            "s_structure_backlash",
            "extension",
            "a free gap in each S-structure before its preloaded spring engages (paper Section 4): the "
            "legs start folding under a lighter load",
            (P("gap", 0.0, 0.05, (0.003, 0.01, 0.03), unit="rad"),),
            lambda r, v: _with(ext.s_structure_backlash(), v),
        ),
        Candidate(
            "preload_rate_softening",
            "extension",
            "the S-structure preload reaching the joint only as fast as its elastic cable stretches "
            "(paper Section 3.5): a leg folding fast at impact meets little of its preload, at rest all",
            (P("rate", 0.1, 30.0, (0.5, 1.5, 5.0), log=True, unit="rad/s"),),
            lambda r, v: _with(ext.preload_rate_softening(), v),
        ),
        Candidate(
            "module_joint_friction",
            "extension",
            "dry friction in the eight module hinges: a folding leg loses energy at a constant torque, "
            "so it stops ringing in a few periods",
            (P("torque", 0.0, 0.5, (0.05, 0.15, 0.3), unit="N m"),),
            lambda r, v: _with(ext.module_joint_friction(), v),
        ),
        Candidate(
            "tyre_compliance",
            "extension",
            "radially compliant wheels (tyre, spokes) in series with the ground contact: a softer "
            "landing and a lower stance by the tyres' deflection",
            (P("stiffness", 2.0e3, 1.0e6, (5.0e3, 3.0e4, 2.0e5), log=True, unit="N/m"),),
            lambda r, v: _with(ext.tyre_compliance(), v),
        ),
        Candidate(
            "leg_module_compliance",
            "extension",
            "the leg modules bending in series with their S-structure springs: the legs give before "
            "the preload is met, and stand a little lower",
            (P("stiffness", 3.0, 1000.0, (10.0, 50.0, 300.0), log=True, unit="N m/rad"),),
            lambda r, v: _with(ext.leg_module_compliance(), v),
        ),
        Candidate(
            "drive_torque_limit",
            "extension",
            "drive motors that hold their wheels with less torque than the description's stall torque "
            "(a current limit, a slipping clutch): loaded wheels turn at impact",
            (P("torque_limit", 0.02, 5.0, (0.1, 0.4, 1.5), log=True, unit="N m"),),  # past the stall torque
            lambda r, v: _with(ext.drive_torque_limit(), v),
        ),
        Candidate(
            "module_damping",
            "description",
            "the module joints' viscous damping c_q (s_structure.damping) re-tuned",
            (P("damping", 1e-3, 1.0, (0.02, 0.07, 0.4), log=True, unit="N m s/rad"),),
            lambda r, v: Variant(overrides={"s_structure.damping": v["damping"]}),
        ),
        Candidate(
            "preload_scale",
            "description",
            "the eight S-structure preloads m0 scaled together (the paper measured them with some "
            "uncertainty): a leg folds under a load its preload sets",
            (P("scale", 0.4, 1.6, (0.7, 0.85, 1.15), unit="1"),),
            _preload_scale,
        ),
        Candidate(
            "preload_sharpness",
            "description",
            "the S-structures' preload sharpness f re-tuned: the paper's own knob for a preload that "
            "engages smoothly (backlash, elastic cables)",
            (P("sharpness", 5.0, 3.0e4, (30.0, 300.0, 3000.0), log=True, unit="1/rad"),),
            lambda r, v: Variant(overrides={"s_structure.sharpness": v["sharpness"]}),
        ),
        Candidate(
            "payload",
            "description",
            "the chassis mass and its centre re-tuned (a payload, with its inertia): the legs fold "
            "further and stand lower, and an off-centre mass tilts the rover",
            (
                P("mass", -0.3, 0.8, (-0.15, 0.15, 0.4), unit="kg"),
                P("dx", -0.08, 0.08, (0.0,), unit="m"),
                P("dy", -0.08, 0.08, (0.0,), unit="m"),
            ),
            _payload,
        ),
        Candidate(
            "ground_contact",
            "description",
            "the ground contact's stiffness k_g and damping c_g re-tuned (a softer or more lossy floor)",
            (
                P("stiffness_scale", 0.01, 20.0, (0.05, 3.0), log=True, unit="1"),
                P("damping_scale", 0.05, 20.0, (0.3, 3.0), log=True, unit="1"),
            ),
            scaled(("ground.stiffness", "stiffness_scale"), ("ground.damping", "damping_scale")),
        ),
        Candidate(
            "ground_friction",
            "description",
            "the wheel-ground friction coefficients (mu_s, mu_k) scaled together: feet slide more or less "
            "as the legs spread",
            (P("scale", 0.1, 3.0, (0.4, 2.0), unit="1"),),
            scaled(("friction.mu_static", "scale"), ("friction.mu_kinetic", "scale")),
        ),
    )
}


def select(names: list[str] | None) -> list[Candidate]:
    """The named candidates (all when None); an unknown name fails naming it and the known ones."""
    if not names:
        return list(CANDIDATES.values())
    unknown = [n for n in names if n not in CANDIDATES]
    if unknown:
        raise KeyError(f"unknown candidate {unknown[0]!r}; known: {', '.join(CANDIDATES)}")
    return [CANDIDATES[n] for n in names]
