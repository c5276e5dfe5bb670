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

Example: `steer_hub_compliance()` below, tested in test_sim_model_extensions.py.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
ACTUATORS = ("steer_motors", "drive_motors")

PRELUDE = """
#define IDX_PHI 6
#define IDX_BETA 7
#define IDX_STEER 15
#define IDX_WHEEL 19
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
            f" double *Q)\n{{\n{decls}    (void)t; (void)q; (void)u; (void)ep;\n{ext.body}\n}}\n")
        calls.append(f"    ext_{ext.name}(t, q, u, ep + {offset}, Q);")
        offset += len(ext.parameters)
    parts.append("void am_extensions(double t, const double *q, const double *u, const double *ep,"
                 " double *Q)\n{\n    (void)t; (void)q; (void)u; (void)ep; (void)Q;\n"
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
