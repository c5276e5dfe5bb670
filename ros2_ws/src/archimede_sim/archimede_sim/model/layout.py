"""The structs Python and the C runtime share, described once: the header and the ctypes binding.

Why: the runtime's state (`am_sim`), the compiled motor firmware (`am_motors`) and an integrator's
settings (`am_solver`) cross the ctypes seam at every call. Written twice, in C and again in ctypes,
they agree only as long as nobody reorders a line (two doubles swapped keep every size and silently
exchange their values). So both come from the tables below: `header()` renders
`_generated/am_model.h` (the derivation's sizes, the generated functions' prototypes, the structs
and, per struct, an X-macro list of its fields), `ctypes_struct()` builds the binding by name, and
`check()` compares the compiled library's own offsetof/sizeof of every field with the binding's,
field by field, whenever a library is loaded.

Run `python -m archimede_sim.model.layout` to regenerate the header (test_sim_model_layout.py holds the
committed file equal to a fresh rendering).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

from archimede_sim.model import derive

HEADER = derive.GENERATED_DIR / "am_model.h"
N_WHEELS = len(derive.WHEELS)
N_MOTORS = 2 * N_WHEELS  # steer fl..rr, then drive fl..rr
N_SPRINGS = 2 * N_WHEELS  # module joints fl1, fl2, fr1, ..., rr2
# The sizes the generated code fixes (derive's output layout); the runtime's arrays are sized by them.
SIZES = {
    "NDOF": derive.N_DOF,
    "NX": 2 * derive.N_DOF,
    "NTRI": derive.N_DOF * (derive.N_DOF + 1) // 2,  # packed lower triangle of M
    "NWK": 3 + 9 + 2 * 3 * derive.N_DOF,  # per wheel: centre, steer frame, Jv, Jw
    "NWHEEL": N_WHEELS,
    "NMOTOR": N_MOTORS,
    "NSPRING": N_SPRINGS,
}

_SCALARS = {"double": ctypes.c_double, "int": ctypes.c_int, "long": ctypes.c_long,
            "const double *": ctypes.POINTER(ctypes.c_double), "double *": ctypes.POINTER(ctypes.c_double),
            "long *": ctypes.POINTER(ctypes.c_long)}


@dataclass(frozen=True)
class Field:
    name: str
    ctype: str  # a key of _SCALARS
    count: str = ""  # array length: empty for a scalar, else an expression over SIZES
    doc: str = ""

    @property
    def length(self) -> int:
        """The array length: `count` read as terms of SIZES names and integers joined by + or *."""
        if not self.count:
            return 0
        total = 0
        for term in self.count.split("+"):
            product = 1
            for factor in term.split("*"):
                factor = factor.strip()
                product *= SIZES[factor] if factor in SIZES else int(factor)
            total += product
        return total

    def c_declaration(self) -> str:
        star = self.ctype.endswith("*")
        name = f"{self.name}[{self.count}]" if self.count else self.name
        text = f"{self.ctype}{name};" if star else f"{self.ctype} {name};"
        return f"    {text:<40} /* {self.doc} */" if self.doc else f"    {text}"

    def ctypes_type(self):
        base = _SCALARS[self.ctype]
        return base * self.length if self.count else base


@dataclass(frozen=True)
class Struct:
    name: str
    doc: str
    fields: tuple[Field, ...]


F = Field
M = "NMOTOR"
AM_SIM = Struct("am_sim", "The model's numbers and work arrays, one per Model (archimede_sim.model.runtime).",
                (
    F("p", "const double *", doc="generated-model parameters (derive.PARAMETERS order)"),
    F("ep", "const double *", doc="extension parameters"),
    F("m0", "double", "NSPRING", "S-structure preloads [N m], module-joint order"),
    F("k_spring", "double", "NSPRING", "linear stiffness [N m/rad]"),
    F("sharpness", "double", "NSPRING", "preload sharpness f [1/rad]"),
    F("c_joint", "double", "NSPRING", "module joint damping [N m s/rad]"),
    F("kg", "double", doc="ground stiffness"),
    F("cg", "double", doc="ground damping"),
    F("sigma", "double", doc="contact exponent"),
    F("damping_depth", "double", doc="c_g ramps in smoothly over this penetration [m]"),
    F("gam", "double", "6", "Makkar g1..g6"),
    F("radius", "double", doc="wheel radius [m]"),
    F("n_rim", "int", doc="rim samples over the full circle"),
    F("centroid_penetration", "int", doc="1: p = R - |centroid - centre| of the arc (Fig. 7)"),
    F("n_contacts", "int", doc="out: contact regions in the last evaluation"),
    F("heights", "const double *", doc="terrain grid, row j = y0 + j dy"),
    F("nx", "int"), F("ny", "int"),
    F("x0", "double"), F("y0", "double"), F("dx", "double"), F("dy", "double"),
    F("block_max", "const double *", doc="max height over blocks of block x block cells"),
    F("block_min", "const double *", doc="and min"),
    F("block", "int"), F("nbx", "int"), F("nby", "int"),
    # The firmware holds its PWM duty over a control period; the DC motor's back-EMF acts
    # continuously, so clip(stall (duty - w / w0), cap) is evaluated at every call (cap 0: torque off).
    F("duty", "double", M, "held PWM duty [-1, 1], steer fl..rr then drive fl..rr"),
    F("tau_cap", "double", M, "torque cap [N m]; 0: torque off"),
    F("stall_torque", "double", M, "each motor's stall torque [N m]"),
    F("no_load_speed", "double", M, "each motor's no-load speed [rad/s]"),
    F("n_rhs", "long", doc="out: right-hand side evaluations"),
    F("mf", "double", "NTRI + NDOF", "work: M (packed) then F"),
    F("L", "double", "NDOF * NDOF", "work: the arrow Cholesky factor"),
    F("wk", "double", "NWHEEL * NWK", "work: wheel kinematics"),
    F("Q", "double", "NDOF", "work: applied generalised forces"),
    F("D", "double", "NDOF * NDOF", "dQ/du of damping-like terms (filled when want_jac)"),
    F("Kb", "double", "NSPRING", "dQ/dbeta of the S-structure springs (filled when want_jac)"),
    F("want_jac", "int"),
))
AM_MOTORS = Struct("am_motors", "The motors' firmware (native/motors.c): goal registers (SI at the shaft, "
                   "gains in table units), each motor's model figures, the firmware's state and the last "
                   "tick's outputs; steer fl..rr then drive fl..rr.", (
    F("mode", "int", M), F("enabled", "int", M),
    F("goal_position", "double", M), F("goal_velocity", "double", M), F("profile_velocity", "double", M),
    F("profile_acceleration", "double", M), F("velocity_limit", "double", M),
    F("current_limit", "double", M), F("goal_current", "double", M), F("goal_duty", "double", M),
    F("pos_p", "double", M), F("pos_i", "double", M), F("pos_d", "double", M),
    F("vel_p", "double", M), F("vel_i", "double", M), F("ff1", "double", M), F("ff2", "double", M),
    F("direction", "double", M, "joint = direction * shaft + offset"), F("offset", "double", M),
    F("stall_torque", "double", M, "each motor's model: [N m]"),
    F("stall_current", "double", M, "[A]"),
    F("no_load_speed", "double", M, "[rad/s]"),
    F("rad_per_tick", "double", M, "its control table's units"),
    F("rad_s_per_unit", "double", M),
    F("duty_per_pwm", "double", M),
    F("control_period", "double", doc="the firmware's loop period [s]"),
    F("position_trajectory", "double", M), F("velocity_trajectory", "double", M),
    F("accel_trajectory", "double", M), F("integral", "double", M),
    F("was_active", "int", M), F("last_mode", "int", M),
    F("duty", "double", M, "out: PWM duty"), F("torque_cap", "double", M, "out: [N m]"),
    F("current", "double", M, "out: [A]"),
))
AM_SOLVER = Struct("am_solver",
                   "How an integrator advances a period (archimede_sim.model.integrators.TABLE): "
                   "fixed steps, or error control with the step carried between periods.", (
    F("sub", "int", doc="fixed-step methods: steps per period"),
    F("step", "double", doc="fixed-step methods: their step [s]"),
    F("rtol", "double"), F("atol", "double"),
    F("h", "double *", doc="adaptive methods: [step, previous error], carried"),
    F("stats", "long *", doc="adaptive methods: accepted, rejected, ROS2 periods"),
))
STRUCTS = (AM_SIM, AM_MOTORS, AM_SOLVER)


def header() -> str:
    """The text of _generated/am_model.h."""
    lines = ["/* GENERATED by python -m archimede_sim.model.layout. DO NOT EDIT.",
             " * The sizes of the generated model (archimede_sim.model.derive), its functions, and the",
             " * structs the runtime shares with Python, each with an X-macro list of its fields",
             " * (native/layout.c reports their offsets so the ctypes binding is checked field by field). */",
             "#ifndef AM_MODEL_H", "#define AM_MODEL_H", ""]
    lines += [f"#define {name} {value}" for name, value in SIZES.items()]
    lines.append("")
    lines += [f"void am_{name}({signature});" for name, signature in derive.SIGNATURES.items()]
    for struct in STRUCTS:
        lines += ["", f"/* {struct.doc} */", "typedef struct {"]
        lines += [f.c_declaration() for f in struct.fields]
        lines += [f"}} {struct.name};", "", f"#define {struct.name.upper()}_FIELDS(X) \\"]
        lines += [f"    X({struct.name}, {f.name}) \\" for f in struct.fields]
        lines.append("")
    lines += ["#endif", ""]
    return "\n".join(lines)


def ctypes_struct(struct: Struct) -> type[ctypes.Structure]:
    """The ctypes binding of `struct`, fields by name in the described order."""
    return type(f"_{struct.name}", (ctypes.Structure,), {
        "_fields_": [(f.name, f.ctypes_type()) for f in struct.fields], "__doc__": struct.doc})


def check(lib: ctypes.CDLL, struct: Struct, binding: type[ctypes.Structure]) -> None:
    """Raise RuntimeError unless every field of the compiled `struct` has the binding's name, offset
    and size, in the same order, and both have the same size."""
    lib.am_field_layout.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.POINTER(ctypes.c_long),
                                    ctypes.POINTER(ctypes.c_long)]
    lib.am_field_layout.restype = ctypes.c_char_p
    offset, size = ctypes.c_long(), ctypes.c_long()
    compiled = []
    while (name := lib.am_field_layout(struct.name.encode(), len(compiled), offset, size)) is not None:
        compiled.append((name.decode(), offset.value, size.value))
    bound = [(name, getattr(binding, name).offset, getattr(binding, name).size)
             for name, _ in binding._fields_]
    for c, b in zip(compiled, bound, strict=False):
        if c != b:
            raise RuntimeError(f"{struct.name}: the compiled field {c[0]!r} (offset {c[1]}, {c[2]} bytes) "
                               f"and the binding's {b[0]!r} (offset {b[1]}, {b[2]} bytes) disagree; "
                               "regenerate the header (python -m archimede_sim.model.layout)")
    lib.am_struct_size.argtypes = [ctypes.c_char_p]
    lib.am_struct_size.restype = ctypes.c_long
    if len(compiled) != len(bound) or lib.am_struct_size(struct.name.encode()) != ctypes.sizeof(binding):
        raise RuntimeError(f"{struct.name}: the compiled struct has {len(compiled)} fields in "
                           f"{lib.am_struct_size(struct.name.encode())} bytes, the binding {len(bound)} in "
                           f"{ctypes.sizeof(binding)}; regenerate the header "
                           "(python -m archimede_sim.model.layout)")


def write(path: Path = HEADER) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header())
    return path


if __name__ == "__main__":
    print(write())
