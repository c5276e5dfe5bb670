"""Model extensions: extra generalised forces written as small C snippets, compiled into the RHS.

Why C snippets rather than Python callbacks: later work fits extension parameters by the hundred
(backlash, hub compliance, soft soil...), so an extension must cost nanoseconds per call, not the
microseconds of a Python round trip. An extension is registered with named parameters; their values
are passed at run time (like every rover number), so changing them never recompiles. Only a new
extension SOURCE makes a new build (the compiled library is cached on the source hash).

Writing one: `body` is C code run at every right-hand-side evaluation with these in scope:
  t (double, s), q[23], u[23] (const double *: the state, see derive.COORDINATES / SPEEDS),
  Q[23] (double *: ADD your generalised forces to it), each parameter as a const double named
  as registered, and the model's own numbers as it runs (after any override): the S-structure
  springs m0[8], k_spring[8], sharpness[8] (joint order fl1, fl2, fr1, ..., rr2) and the ground's
  kg, cg, sigma. The spring law itself is am_s_spring(m0, k, f, beta, &slope) (native/s_spring.h,
  eq. 1 written once): an extension that changes how the springs act calls it rather than
  re-writing it, so it always acts on the preloads the model has, never on a copy.
  Index helpers: IDX_BETA (7: beta fl1, fl2, fr1, ..., rr2), IDX_STEER (15: fl, fr, rl, rr),
  IDX_WHEEL (19), IDX_PHI (6). A joint torque tau on joint coordinate i is simply Q[i] += tau (the
  coordinates are relative joint angles). An extension may also replace an actuator
  (`replaces` = ("steer_motors",) or ("drive_motors",)): the runner then leaves those motors off.
Stiff terms (a steep friction curve, a hard spring) should also give their slopes to the stiff
integrators, or those take tiny steps: ADD_DQDU(i, d) adds d = dQ[i]/du[i], ADD_DQDBETA(j, d) adds
d = dQ[IDX_BETA + j]/dbeta_j (j = 0..7); both do nothing in evaluations that need no Jacobian.

`contact` (optional) is C code run for every wheel-ground contact region with `pen` (double, the
geometric penetration [m], which it may replace by the ground's share of it), `dpen` (double *,
multiply in d(new pen)/d(old pen)), kg, sigma and the parameters in scope: a compliance in series
with the ground contact (a tyre) without a state of its own, the massless series spring solved
where the contact is (see `tyre_compliance`).

Example: `steer_hub_compliance()` below, tested in test_sim_model_extensions.py.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
ACTUATORS = ("steer_motors", "drive_motors")
SPRING_H = Path(__file__).resolve().parent / "native" / "s_spring.h"

PRELUDE = """
#include <math.h>
#define IDX_PHI 6
#define IDX_BETA 7
#define IDX_STEER 15
#define IDX_WHEEL 19
#define ADD_DQDU(i, d) do { if (D) D[(i) * 23 + (i)] += (d); } while (0)
#define ADD_DQDBETA(j, d) do { if (Kb) Kb[j] += (d); } while (0)
"""
_SCOPE = ("double t, const double *q, const double *u, const double *ep, const double *m0, "
          "const double *k_spring, const double *sharpness, double kg, double cg, double sigma, "
          "double *Q, double *D, double *Kb")
_UNUSED = ("    (void)t; (void)q; (void)u; (void)ep; (void)m0; (void)k_spring; (void)sharpness; (void)kg; "
           "(void)cg; (void)sigma; (void)Q; (void)D; (void)Kb;\n")


@dataclass(frozen=True)
class Extension:
    """A compiled generalised-force term with run-time parameters (see the module docstring)."""

    name: str
    body: str
    parameters: dict[str, float] = field(default_factory=dict)  # name -> default value
    replaces: tuple[str, ...] = ()
    doc: str = ""
    contact: str = ""  # C run per contact region (see the module docstring), or nothing

    def __post_init__(self) -> None:
        if not _IDENT.match(self.name):
            raise ValueError(f"extension name {self.name!r} must be a C identifier")
        for p in self.parameters:
            if not _IDENT.match(p):
                raise ValueError(f"extension {self.name}: parameter {p!r} must be a C identifier")
        for r in self.replaces:
            if r not in ACTUATORS:
                raise ValueError(f"extension {self.name}: replaces {r!r}, expected one of {ACTUATORS}")


def c_source(extensions: tuple[Extension, ...]) -> str:
    """The C dispatchers: `am_extensions` runs every registered extension's body in order, and
    `am_contact_penetration` every contact hook in order (the identity without one)."""
    names = [e.name for e in extensions]
    if len(set(names)) != len(names):
        raise ValueError(f"extension names must be unique, got {names}")
    parts = [PRELUDE, SPRING_H.read_text()]
    offset = 0
    calls, hooks = [], []
    for ext in extensions:
        decls = "".join(f"    const double {p} = ep[{i}];\n" for i, p in enumerate(ext.parameters))
        parts.append(f"static void ext_{ext.name}({_SCOPE})\n{{\n{decls}{_UNUSED}{ext.body}\n}}\n")
        calls.append(f"    ext_{ext.name}(t, q, u, ep + {offset}, m0, k_spring, sharpness, kg, cg, "
                     f"sigma, Q, D, Kb);")
        if ext.contact:
            parts.append(f"static double contact_{ext.name}(const double *ep, double pen, double kg, "
                         f"double sigma,"
                         f" double *dpen)\n{{\n{decls}    (void)ep; (void)kg; (void)sigma; (void)dpen;\n"
                         f"{ext.contact}\n    return pen;\n}}\n")
            hooks.append(f"    pen = contact_{ext.name}(ep + {offset}, pen, kg, sigma, dpen);")
        offset += len(ext.parameters)
    parts.append(f"void am_extensions({_SCOPE})\n{{\n{_UNUSED}" + "\n".join(calls) + "\n}\n")
    parts.append("double am_contact_penetration(const double *ep, double pen, double kg, double sigma, "
                 "double *dpen)\n{\n    (void)ep; (void)kg; (void)sigma; (void)dpen;\n"
                 + "\n".join(hooks) + "\n    return pen;\n}\n")
    return "\n".join(parts)


def parameter_vector(extensions: tuple[Extension, ...],
                     values: dict[str, float] | None = None) -> list[float]:
    """Flat run-time parameter values; `values` uses keys "<extension>.<parameter>"."""
    values = dict(values or {})
    out = []
    for ext in extensions:
        for p, default in ext.parameters.items():
            out.append(float(values.pop(f"{ext.name}.{p}", default)))
    if values:
        raise KeyError(f"unknown extension parameter {sorted(values)[0]!r}")
    return out


def steer_hub_compliance(stiffness: float = 2.0, damping: float = 0.02) -> Extension:
    """The steering hub as a torsional spring-damper about the commanded angle (0), in place of the
    steer motors' stiff position loop: the paper (Section 4) saw the wheels turn about their steer
    axes on impact, which a compliant hub explains."""
    return Extension(
        name="steer_hub_compliance",
        parameters={"stiffness": stiffness, "damping": damping},
        replaces=("steer_motors",),
        body=("    for (int k = 0; k < 4; k++)\n"
              "        Q[IDX_STEER + k] += -stiffness * q[IDX_STEER + k] - damping * u[IDX_STEER + k];"),
        doc="steering-hub torsional compliance [N m/rad, N m s/rad]",
    )


def wheel_rate_servo(rate: float, gain: float = 1.0) -> Extension:
    """An ideal wheel-speed loop (torque = gain * (rate - wheel rate)) in place of the drive motors:
    the paper's obstacle runs hold 1 and 2 m/s, beyond the XM430's no-load speed, "by actively
    controlling each wheel rotation speed"."""
    return Extension(
        name="wheel_rate_servo",
        parameters={"rate": rate, "gain": gain},
        replaces=("drive_motors",),
        body=("    for (int k = 0; k < 4; k++)\n"
              "        Q[IDX_WHEEL + k] += gain * (rate - u[IDX_WHEEL + k]);"),
        doc="ideal wheel-rate servo [rad/s, N m s/rad]",
    )


def drive_train_play(gap: float = 0.1, stiffness: float = 1.0, damping: float = 0.01,
                     torque_limit: float = 1.0) -> Extension:
    """The drive train as play and a torsional spring to the held motor shaft, in place of the drive
    motors' stiff velocity loop: within +-gap [rad] the wheel turns freely, beyond it the gear train
    winds up (stiffness, damping), never past the motor's torque_limit. The paper (Section 4) names
    wheel-axle play; with it the feet can roll instead of being braced by friction in a drop."""
    return Extension(
        name="drive_train_play",
        parameters={"gap": gap, "stiffness": stiffness, "damping": damping, "torque_limit": torque_limit},
        replaces=("drive_motors",),
        body=("    for (int k = 0; k < 4; k++) {\n"
              "        const int i = IDX_WHEEL + k;\n"
              "        double wind = q[i] > gap ? q[i] - gap : (q[i] < -gap ? q[i] + gap : 0.0);\n"
              "        double tau = -stiffness * wind - damping * u[i];\n"
              "        if (tau > torque_limit) tau = torque_limit;\n"
              "        else if (tau < -torque_limit) tau = -torque_limit;\n"
              "        else ADD_DQDU(i, -damping);\n"
              "        Q[i] += tau;\n"
              "    }"),
        doc="drive-train play and wind-up [rad, N m/rad, N m s/rad, N m]",
    )


def module_joint_friction(torque: float = 0.1, smoothing: float = 0.05) -> Extension:
    """Dry friction in the eight module hinges: torque [N m] opposing the joint rate, smoothed over
    `smoothing` [rad/s] (tanh). Viscous c_q alone lets a leg ring for several periods; a hinge with
    dry friction stops in a few."""
    return Extension(
        name="module_joint_friction",
        parameters={"torque": torque, "smoothing": smoothing},
        body=("    for (int j = 0; j < 8; j++) {\n"
              "        const int i = IDX_BETA + j;\n"
              "        double th = tanh(u[i] / smoothing);\n"
              "        Q[i] -= torque * th;\n"
              "        ADD_DQDU(i, -torque * (1.0 - th * th) / smoothing);\n"
              "    }"),
        doc="module-hinge dry friction [N m, rad/s]",
    )


def s_structure_backlash(gap: float = 0.0) -> Extension:
    """Backlash in the S-structures: each module joint turns freely through +-gap [rad] before its
    preloaded spring (eq. 1) engages, the built-in law shifted outwards by the gap. Written as the
    difference to the built-in law at the model's own spring numbers (in scope), so a re-tuned
    preload or sharpness is the one the backlash shifts."""
    return Extension(
        name="s_structure_backlash",
        parameters={"gap": gap},
        body=("    for (int j = 0; j < 8; j++) {\n"
              "        const double b = q[IDX_BETA + j];\n"
              "        const double e = b > gap ? b - gap : (b < -gap ? b + gap : 0.0);\n"
              "        double sb, se;\n"
              "        const double tb = am_s_spring(m0[j], k_spring[j], sharpness[j], b, &sb);\n"
              "        const double te = am_s_spring(m0[j], k_spring[j], sharpness[j], e, &se);\n"
              "        Q[IDX_BETA + j] += te - tb;\n"
              "        ADD_DQDBETA(j, (e != 0.0 ? se : 0.0) - sb);\n"
              "    }"),
        doc="S-structure backlash [rad] (on the model's springs)",
    )


def preload_rate_softening(rate: float = 1.0) -> Extension:
    """The S-structures' preload reaching the joint only as fast as its elastic cable stretches
    (paper Section 3.5: elastic steel cables, a cable loop, backlash make the preload engage
    smoothly). A series-elastic cable would need a state of its own; this is its quasi-static
    stand-in: of the preload torque (eq. 1's atan term, at the model's own m0 and f) a share
    w^2 / (1 + w^2) is missing while the joint turns at w = beta' / rate, so a leg folding fast at
    impact meets little of its preload, and a leg at rest all of it (the rest height is unchanged)."""
    return Extension(
        name="preload_rate_softening",
        parameters={"rate": rate},
        body=("    for (int j = 0; j < 8; j++) {\n"
              "        const int i = IDX_BETA + j;\n"
              "        double sp;\n"
              "        const double b = q[i], w = u[i] / rate;\n"
              "        /* the preload part of eq. 1: the whole law less its linear part */\n"
              "        const double pre = am_s_spring(m0[j], k_spring[j], sharpness[j], b, &sp) + "
              "k_spring[j] * b;\n"
              "        const double missing = w * w / (1.0 + w * w);\n"
              "        Q[i] -= pre * missing;\n"
              "        ADD_DQDBETA(j, -(sp + k_spring[j]) * missing);\n"
              "        ADD_DQDU(i, -pre * 2.0 * w / ((1.0 + w * w) * (1.0 + w * w)) / rate);\n"
              "    }"),
        doc="S-structure preload engaging at a finite rate [rad/s] (on the model's springs)",
    )


def leg_module_compliance(stiffness: float = 50.0) -> Extension:
    """The leg modules bending in series with their S-structure spring: joint angle beta = the
    spring's own deflection s plus the link's bending |tau(s)| / stiffness [N m/rad]. Massless (the
    link's mass is already the module's), so solved where it acts: Newton on s at every
    evaluation, then the spring's torque at s replaces the model's at beta. Softer at impact,
    and the rest height drops a little: the links bend under the standing load."""
    return Extension(
        name="leg_module_compliance",
        parameters={"stiffness": stiffness},
        body=("    for (int j = 0; j < 8; j++) {\n"
              "        const double b = q[IDX_BETA + j];\n"
              "        double sb, ss;\n"
              "        const double tb = am_s_spring(m0[j], k_spring[j], sharpness[j], b, &sb);\n"
              "        /* g(s) = s - tau(s)/kc - b rises monotonically, g(0) = -b, g(b) has b's sign: the\n"
              "         * root lies between 0 and b; Newton kept inside that bracket (atan makes a bare "
              "Newton\n"
              "         * cycle) */\n"
              "        double lo = b < 0.0 ? b : 0.0, hi = b < 0.0 ? 0.0 : b;\n"
              "        double s = b / (1.0 - sb / stiffness);\n"
              "        for (int it = 0; it < 60 && hi > lo; it++) {\n"
              "            const double ts = am_s_spring(m0[j], k_spring[j], sharpness[j], s, &ss);\n"
              "            const double g = s - ts / stiffness - b;\n"
              "            if (g > 0.0) hi = s; else lo = s;\n"
              "            double ns = s - g / (1.0 - ss / stiffness);\n"
              "            if (!(ns > lo && ns < hi)) ns = 0.5 * (lo + hi);\n"
              "            if (fabs(ns - s) < 1e-14) { s = ns; break; }\n"
              "            s = ns;\n"
              "        }\n"
              "        const double ts = am_s_spring(m0[j], k_spring[j], sharpness[j], s, &ss);\n"
              "        Q[IDX_BETA + j] += ts - tb;\n"
              "        /* d ts / d b = ss * ds/db, ds/db = 1 / (1 - ss / kc) */\n"
              "        ADD_DQDBETA(j, ss / (1.0 - ss / stiffness) - sb);\n"
              "    }"),
        doc="leg-module bending compliance in series with the S-structure springs [N m/rad]",
    )


def tyre_compliance(stiffness: float = 2.0e4) -> Extension:
    """A radially compliant wheel (tyre, spokes) in series with the ground contact: a massless
    linear spring [N/m] between rim and ground, solved per contact: of the geometric penetration p
    the ground takes p_g with kg p_g^sigma = stiffness (p - p_g), so the normal force is the series
    spring's. Why without a state: the tyre's own mass is part of the wheel's already, and a
    massless series spring is exactly a static solve; a state would add a fast mode of the
    tyre's mass on its spring that the stiff integrator would have to resolve, for nothing a
    filmed drop could see. The spring acts on the contact's penetration measure (the arc
    centroid's by default, about a third of the arc's depth), so the wheel centre sinks about
    three times force / stiffness."""
    return Extension(
        name="tyre_compliance",
        parameters={"stiffness": stiffness},
        body="",
        contact=("    if (pen <= 0.0) return pen;\n"
                 "    /* h(x) = x + kg x^sigma / kt - pen = 0 on (0, pen]; h increasing, concave start: "
                 "Newton\n"
                 "     * from the linear estimate, kept inside the bracket */\n"
                 "    double x = pen * stiffness / (stiffness + kg * pow(pen, sigma - 1.0)), lo = 0.0, "
                 "hi = pen;\n"
                 "    for (int it = 0; it < 40; it++) {\n"
                 "        const double xs = pow(x, sigma - 1.0);\n"
                 "        const double h = x + kg * xs * x / stiffness - pen, dh = 1.0 + kg * sigma * "
                 "xs / stiffness;\n"
                 "        if (h > 0.0) hi = x; else lo = x;\n"
                 "        double nx = x - h / dh;\n"
                 "        if (!(nx > lo && nx < hi)) nx = 0.5 * (lo + hi);\n"
                 "        if (fabs(nx - x) < 1e-15 + 1e-12 * pen) { x = nx; break; }\n"
                 "        x = nx;\n"
                 "    }\n"
                 "    *dpen *= 1.0 / (1.0 + kg * sigma * pow(x, sigma - 1.0) / stiffness);\n"
                 "    pen = x;"),
        doc="tyre radial compliance in series with the ground [N/m]",
    )


def drive_torque_limit(torque_limit: float = 1.0, gain: float = 5.0) -> Extension:
    """The drive motors holding their wheels still with a lower torque than the description's
    stall torque (a current limit, a weak gearbox clutch): a stiff speed hold (gain [N m s/rad])
    saturating at torque_limit [N m], so a wheel loaded beyond it turns on impact."""
    return Extension(
        name="drive_torque_limit",
        parameters={"torque_limit": torque_limit, "gain": gain},
        replaces=("drive_motors",),
        body=("    for (int k = 0; k < 4; k++) {\n"
              "        const int i = IDX_WHEEL + k;\n"
              "        double tau = -gain * u[i];\n"
              "        if (tau > torque_limit) tau = torque_limit;\n"
              "        else if (tau < -torque_limit) tau = -torque_limit;\n"
              "        else ADD_DQDU(i, -gain);\n"
              "        Q[i] += tau;\n"
              "    }"),
        doc="drive-motor torque limit [N m] with a stiff speed hold [N m s/rad]",
    )


def centre_of_mass_offset(dx: float = 0.0, dy: float = 0.0, mass: float = 0.0,
                          gravity: float = 0.0) -> Extension:
    """Gravity's moment about G of `mass` [kg] sitting at (dx, dy) [m] in the chassis frame
    (forward, left): a payload off the centre. Its weight at G and its inertia are the chassis
    mass and inertia overrides (see archimede_fidelity's payload candidate); the moment is what a
    centred mass change cannot give. The coupling of its offset with the chassis accelerations
    (m r x a) is left out: an explicit force term cannot see accelerations, and for 0.2 kg at 3 cm
    it is under 1 % of the chassis inertia. `gravity` is the description's g (ground.gravity),
    passed by whoever builds it."""
    return Extension(
        name="centre_of_mass_offset",
        parameters={"dx": dx, "dy": dy, "mass": mass, "gravity": gravity},
        body=("    /* body-frame gravity of the mass: R^T (0, 0, -m g), R = Rz(yaw) Ry(pitch) Rx(roll) */\n"
              "    const double sp = sin(q[4]), cp = cos(q[4]), sr = sin(q[5]), cr = cos(q[5]);\n"
              "    const double w = mass * gravity;\n"
              "    const double g0 = w * sp, g1 = -w * cp * sr, g2 = -w * cp * cr;\n"
              "    /* moment r x g in body axes, r = (dx, dy, 0); u[3..5] are the body rates */\n"
              "    Q[3] += dy * g2;\n"
              "    Q[4] += -dx * g2;\n"
              "    Q[5] += dx * g1 - dy * g0;"),
        doc="gravity moment of an off-centre payload [m, m, kg, m/s^2]",
    )


def rolling_resistance(coefficient: float = 0.0, load: float = 0.0, radius: float = 0.0,
                       smoothing: float = 0.05) -> Extension:
    """Rolling resistance at each wheel: the ground's push back on a rolling wheel (coefficient
    c_rr times the wheel's load [N]) moved onto its axle as a torque opposing its rotation
    (times the radius [m]), smoothed through zero over `smoothing` [rad/s]. The load is the
    wheel's static share of the rover's weight, passed by whoever builds it (the description's
    masses and g): an explicit force term cannot see the contact forces. A wheel whose motor holds
    its speed meets it as more current; a coasting one slows."""
    return Extension(
        name="rolling_resistance",
        parameters={"coefficient": coefficient, "load": load, "radius": radius, "smoothing": smoothing},
        body=("    for (int k = 0; k < 4; k++) {\n"
              "        const int i = IDX_WHEEL + k;\n"
              "        const double th = tanh(u[i] / smoothing), tau = coefficient * load * radius;\n"
              "        Q[i] -= tau * th;\n"
              "        ADD_DQDU(i, -tau * (1.0 - th * th) / smoothing);\n"
              "    }"),
        doc="rolling resistance [1, N, m, rad/s]",
    )


# Every named physics a saved model may name (a fidelity report's fitted model), by name: the
# factory with its defaults; a report gives the values.
LIBRARY = {f.__name__: f for f in (
    steer_hub_compliance, wheel_rate_servo, drive_train_play, module_joint_friction, s_structure_backlash,
    preload_rate_softening, leg_module_compliance, tyre_compliance, drive_torque_limit,
    centre_of_mass_offset, rolling_resistance)}


@dataclass(frozen=True)
class Variant:
    """A model variant as a run takes it: extensions with their values, and description overrides.
    What a fit adds to the model, saved in plain data (`as_dict`) so any run can rebuild it."""

    extensions: tuple[Extension, ...] = ()
    extension_values: dict[str, float] = field(default_factory=dict)
    overrides: dict[str, float] = field(default_factory=dict)

    def plus(self, other: Variant) -> Variant:
        """Both variants' extensions, values and overrides in one (other's win on a clash)."""
        names = {e.name for e in self.extensions}
        return Variant(self.extensions + tuple(e for e in other.extensions if e.name not in names),
                       {**self.extension_values, **other.extension_values},
                       {**self.overrides, **other.overrides})

    def as_dict(self) -> dict:
        unknown = [e.name for e in self.extensions if e.name not in LIBRARY]
        if unknown:
            raise ValueError(f"extension {unknown[0]!r} is not in extensions.LIBRARY: it cannot be "
                             f"saved by name")
        return {"extensions": {e.name: {p: float(self.extension_values.get(f"{e.name}.{p}", d))
                                        for p, d in e.parameters.items()} for e in self.extensions},
                "overrides": {k: float(v) for k, v in self.overrides.items()}}

    @classmethod
    def from_dict(cls, data) -> Variant:
        """The variant `as_dict` wrote; anything else fails naming what is wrong."""
        if not isinstance(data, dict) or set(data) - {"extensions", "overrides"}:
            raise ValueError("a model variant is {'extensions': {name: {parameter: value}}, "
                             "'overrides': {...}}")
        exts, values = [], {}
        for name, params in (data.get("extensions") or {}).items():
            if name not in LIBRARY:
                raise ValueError(f"unknown extension {name!r}; known: {', '.join(LIBRARY)}")
            ext = LIBRARY[name]()
            if not isinstance(params, dict) or set(params) - set(ext.parameters):
                raise ValueError(f"{name}: parameters must be among {sorted(ext.parameters)}, got {params!r}")
            for p, v in params.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v or abs(v) == float("inf"):
                    raise ValueError(f"{name}.{p}: must be a finite number, got {v!r}")
                values[f"{name}.{p}"] = float(v)
            exts.append(ext)
        overrides = data.get("overrides") or {}
        if not isinstance(overrides, dict):
            raise ValueError(f"overrides must be a mapping of description keys, got {overrides!r}")
        for k, v in overrides.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"override {k}: must be a number, got {v!r}")
        return cls(tuple(exts), values, {str(k): float(v) for k, v in overrides.items()})
