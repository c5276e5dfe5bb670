"""Model extensions: extra generalised forces written as small C snippets, compiled into the RHS.

Why C snippets rather than Python callbacks: later work fits extension parameters by the hundred
(backlash, hub compliance, soft soil...), so an extension must cost nanoseconds per call, not the
microseconds of a Python round trip. An extension is registered with named parameters; their values
are passed at run time (like every rover number), so changing them never recompiles. Only a new
extension SOURCE makes a new build (the compiled library is cached on the source hash).

Writing one: `body` is C code run at every right-hand-side evaluation with these in scope:
  t (double, s), q[23], u[23] (const double *: the state, see derive.COORDINATES / SPEEDS),
  Q[23] (double *: ADD your generalised forces to it), and each parameter as a const double named
  as registered. Index helpers: IDX_BETA (7: beta fl1, fl2, fr1, ..., rr2), IDX_STEER (15: fl, fr,
  rl, rr), IDX_WHEEL (19), IDX_PHI (6). A joint torque tau on joint coordinate i is simply
  Q[i] += tau (the coordinates are relative joint angles). An extension may also replace an actuator
  (`replaces` = ("steer_motors",) or ("drive_motors",)): the runner then leaves those motors off.
Stiff terms (a steep friction curve, a hard spring) should also give their slopes to the stiff
integrators, or those take tiny steps: ADD_DQDU(i, d) adds d = dQ[i]/du[i], ADD_DQDBETA(j, d) adds
d = dQ[IDX_BETA + j]/dbeta_j (j = 0..7); both do nothing in evaluations that need no Jacobian.

Example: `steer_hub_compliance()` below, tested in test_sim_model_extensions.py.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
ACTUATORS = ("steer_motors", "drive_motors")

PRELUDE = """
#include <math.h>
#define IDX_PHI 6
#define IDX_BETA 7
#define IDX_STEER 15
#define IDX_WHEEL 19
#define ADD_DQDU(i, d) do { if (D) D[(i) * 23 + (i)] += (d); } while (0)
#define ADD_DQDBETA(j, d) do { if (Kb) Kb[j] += (d); } while (0)
"""


@dataclass(frozen=True)
class Extension:
    """A compiled generalised-force term with run-time parameters (see the module docstring)."""

    name: str
    body: str
    parameters: dict[str, float] = field(default_factory=dict)  # name -> default value
    replaces: tuple[str, ...] = ()
    doc: str = ""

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
    """The C dispatcher `am_extensions` that runs every registered extension in order."""
    names = [e.name for e in extensions]
    if len(set(names)) != len(names):
        raise ValueError(f"extension names must be unique, got {names}")
    parts = [PRELUDE]
    offset = 0
    calls = []
    for ext in extensions:
        decls = "".join(f"    const double {p} = ep[{i}];\n" for i, p in enumerate(ext.parameters))
        parts.append(
            f"static void ext_{ext.name}(double t, const double *q, const double *u, const double *ep,"
            f" double *Q, double *D, double *Kb)\n{{\n{decls}"
            f"    (void)t; (void)q; (void)u; (void)ep; (void)D; (void)Kb;\n{ext.body}\n}}\n")
        calls.append(f"    ext_{ext.name}(t, q, u, ep + {offset}, Q, D, Kb);")
        offset += len(ext.parameters)
    parts.append("void am_extensions(double t, const double *q, const double *u, const double *ep,"
                 " double *Q, double *D, double *Kb)\n{\n"
                 "    (void)t; (void)q; (void)u; (void)ep; (void)Q; (void)D; (void)Kb;\n"
                 + "\n".join(calls) + "\n}\n")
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


def _with_preloads(name: str, preloads, parameters: dict[str, float]) -> tuple[dict[str, float], str]:
    """An S-structure extension's parameters with the eight preloads m0_0..m0_7 added (run-time
    values, so the description stays their one source), and the C line gathering them as m0[8]."""
    preloads = [float(m) for m in preloads]
    if len(preloads) != 8:
        raise ValueError(f"{name}: needs 8 preloads, got {len(preloads)}")
    names = ", ".join(f"m0_{j}" for j in range(8))
    return ({**parameters, **{f"m0_{j}": m for j, m in enumerate(preloads)}},
            f"    const double m0[8] = {{{names}}};\n")


def s_structure_backlash(preloads, stiffness: float, sharpness: float, gap: float = 0.0) -> Extension:
    """Backlash in the S-structures: each module joint turns freely through +-gap [rad] before its
    preloaded spring (eq. 1) engages, the built-in law shifted outwards by the gap. Written as the
    difference to the built-in law, so the description's springs stay the one source; `preloads`
    are the eight m0 [N m] in joint order (fl1, fl2, ..., rr2), `stiffness` and `sharpness` eq. 1's."""
    parameters, gather = _with_preloads("s_structure_backlash", preloads,
                                        {"gap": gap, "stiffness": stiffness, "sharpness": sharpness})
    return Extension(
        name="s_structure_backlash",
        parameters=parameters,
        body=(gather
              + "    for (int j = 0; j < 8; j++) {\n"
              "        const double b = q[IDX_BETA + j], a = 2.0 * m0[j] / M_PI;\n"
              "        const double e = b > gap ? b - gap : (b < -gap ? b + gap : 0.0);\n"
              "        const double fb = sharpness * b, fe = sharpness * e;\n"
              "        Q[IDX_BETA + j] += (a * atan(fb) + stiffness * b) - (a * atan(fe) + stiffness * e);\n"
              "        double slope = (a * sharpness / (1.0 + fb * fb) + stiffness);\n"
              "        if (e != 0.0) slope -= a * sharpness / (1.0 + fe * fe) + stiffness;\n"
              "        ADD_DQDBETA(j, slope);\n"
              "    }"),
        doc="S-structure backlash [rad] (preloads, stiffness and sharpness from the description)",
    )


def preload_rate_softening(preloads, sharpness: float, rate: float = 1.0) -> Extension:
    """The S-structures' preload reaching the joint only as fast as its elastic cable stretches
    (paper Section 3.5: elastic steel cables, a cable loop, backlash make the preload engage
    smoothly). A series-elastic cable would need a state of its own; this is its quasi-static
    stand-in: of the preload torque (eq. 1's atan term) a share w^2 / (1 + w^2) is missing while
    the joint turns at w = beta' / rate, so a leg folding fast at impact meets little of its
    preload, and a leg at rest all of it (the rest height is unchanged). `preloads` are the eight
    m0 [N m] in joint order, `sharpness` eq. 1's f, `rate` [rad/s]."""
    parameters, gather = _with_preloads("preload_rate_softening", preloads,
                                        {"rate": rate, "sharpness": sharpness})
    return Extension(
        name="preload_rate_softening",
        parameters=parameters,
        body=(gather
              + "    for (int j = 0; j < 8; j++) {\n"
              "        const int i = IDX_BETA + j;\n"
              "        const double a = 2.0 * m0[j] / M_PI, fb = sharpness * q[i], w = u[i] / rate;\n"
              "        const double pre = a * atan(fb), missing = w * w / (1.0 + w * w);\n"
              "        Q[i] += pre * missing;\n"
              "        ADD_DQDBETA(j, a * sharpness / (1.0 + fb * fb) * missing);\n"
              "        ADD_DQDU(i, pre * 2.0 * w / ((1.0 + w * w) * (1.0 + w * w)) / rate);\n"
              "    }"),
        doc="S-structure preload engaging at a finite rate [rad/s] (preloads and f from the description)",
    )
