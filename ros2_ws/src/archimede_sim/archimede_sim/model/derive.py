"""Kane's-method derivation of the 23-DOF simplified model and its C code generation.

Why this shape: the model's STRUCTURE (bodies, joints, frames) is derived once, symbolically, with
every rover number left as a symbol `p[i]`; the numbers are passed at call time. So a sweep that
changes damping, preloads or even geometry never re-derives or recompiles. The derivation stops at
M(q) u' = F(q, u) (never a symbolic 23x23 solve) and at the wheel kinematics (centre, steer frame,
partial velocities); springs, contact, friction, motors and the solve are hand-written C
(`native/`, compiled as one unit from `native/runtime.c`) that calls the generated functions.

Frames (see docs/sim-model.md): world N is REP 103 (x forward, y left, z up). The chassis frame B
follows yaw (z), pitch (y), roll (x). The measured rover data (the authors' simulator) are given in
"leg axes" A: x to the right, y forward, z up (A is B turned -90 deg about z); every leg frame is
built in those axes so the description's offsets and inertias are used as measured.

Run `python -m archimede_sim.model.derive` to regenerate `_generated/archimede_model.c`.
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import sympy as sm
from sympy.physics import mechanics as me
from sympy.printing.c import C99CodePrinter

WHEELS = ("fl", "fr", "rl", "rr")
# (lateral sign: +1 right side in leg axes, longitudinal sign: +1 front) per wheel.
WHEEL_SIGNS = {"fl": (-1, 1), "fr": (1, 1), "rl": (-1, -1), "rr": (1, -1)}

# Runtime parameter vector of the generated code, in order. model.py fills it from the rover.
PARAMETERS = (
    "chassis_mass", "chassis_ixx", "chassis_iyy", "chassis_izz", "chassis_ixy", "chassis_ixz", "chassis_iyz",
    "bogie_mass", "bogie_ixx", "bogie_iyy", "bogie_izz", "bogie_ixy", "bogie_ixz", "bogie_iyz",
    "bogie_hinge_offset", "bogie_cm_distance", "bogie_hinge_length", "bogie_hinge_height",
    "bogie_inclination",
    "module1_length", "module1_mass", "module1_cx", "module1_cy", "module1_cz",
    "module1_ixx", "module1_iyy", "module1_izz", "module1_ixy", "module1_ixz", "module1_iyz",
    "module2_mass", "module2_cx", "module2_cy", "module2_cz",
    "module2_ixx", "module2_iyy", "module2_izz", "module2_ixy", "module2_ixz", "module2_iyz",
    "wheel_mass", "wheel_ixx", "wheel_iyy", "wheel_izz", "wheel_ixy", "wheel_ixz", "wheel_iyz",
    "wheel_offset_x", "wheel_offset_y", "wheel_offset_z",
    "gravity",
)

COORDINATES = (
    ["x", "y", "z", "yaw", "pitch", "roll", "phi"]
    + [f"beta_{w}_{i}" for w in WHEELS for i in (1, 2)]
    + [f"steer_{w}" for w in WHEELS]
    + [f"wheel_{w}" for w in WHEELS]
)
N_DOF = len(COORDINATES)  # 23
# Generalised speeds: world velocity of G, chassis angular velocity in B, then joint rates.
SPEEDS = (["vx", "vy", "vz", "wx", "wy", "wz"] + [f"d_{c}" for c in COORDINATES[6:]])
BODY_POINTS = ("G", "B_l", "B_r")

GENERATED_DIR = Path(__file__).resolve().parent / "_generated"
GENERATED_C = GENERATED_DIR / "archimede_model.c"


def _inertia(frame, p, prefix, mirror_x=False, mirror_y=False):
    """Inertia dyadic from the parameter symbols; a mirrored body flips the matching products."""
    ixx, iyy, izz, ixy, ixz, iyz = (p[f"{prefix}_i{a}"] for a in ("xx", "yy", "zz", "xy", "xz", "yz"))
    sx = -1 if mirror_x else 1
    sy = -1 if mirror_y else 1
    return me.inertia(frame, ixx, iyy, izz, ixy * sx * sy, iyz * sy, ixz * sx)


class _Model:
    """The symbolic model: frames, points, bodies, loads, and the outputs the C code needs."""

    def __init__(self):
        self.p = {name: sm.Symbol(f"p[{i}]", real=True) for i, name in enumerate(PARAMETERS)}
        self.q = sm.Matrix(me.dynamicsymbols(" ".join(f"q{i}" for i in range(N_DOF))))
        self.u = sm.Matrix(me.dynamicsymbols(" ".join(f"u{i}" for i in range(N_DOF))))
        self.bodies = []
        self.loads = []
        self.wheel_outputs = {}  # per wheel: (centre point, steer frame T, wheel frame W)
        self.points = {}
        self._build()

    def _body(self, name, point, frame, mass, inertia):
        body = me.RigidBody(name, point, frame, mass, (inertia, point))
        self.bodies.append(body)
        self.loads.append((point, -mass * self.p["gravity"] * self.N.z))

    def _build(self):
        p, q, u = self.p, self.q, self.u
        N = self.N = me.ReferenceFrame("N")
        O = self.origin = me.Point("O")
        O.set_vel(N, 0)
        yaw_f = N.orientnew("Yw", "Axis", (q[3], N.z))
        pitch_f = yaw_f.orientnew("Pt", "Axis", (q[4], yaw_f.y))
        B = pitch_f.orientnew("B", "Axis", (q[5], pitch_f.x))
        B.set_ang_vel(N, u[3] * B.x + u[4] * B.y + u[5] * B.z)
        self.B = B
        A = B.orientnew("A", "Axis", (-sm.pi / 2, B.z))  # leg axes: x right, y forward
        A.set_ang_vel(B, 0)
        G = O.locatenew("G", q[0] * N.x + q[1] * N.y + q[2] * N.z)
        G.set_vel(N, u[0] * N.x + u[1] * N.y + u[2] * N.z)
        self.points["G"] = G
        self._body("chassis", G, A, p["chassis_mass"], _inertia(A, p, "chassis"))

        phi, dphi = q[6], u[6]
        delta = p["bogie_inclination"]
        for side, sx in (("l", -1), ("r", 1)):
            S = A.orientnew(f"S{side}", "Axis", (sx * phi, A.x))
            S.set_ang_vel(A, sx * dphi * A.x)
            hinge = G.locatenew(f"B_{side}", sx * p["bogie_hinge_offset"] * A.x)
            hinge.v2pt_theory(G, N, B)
            self.points[f"B_{side}"] = hinge
            cm = hinge.locatenew(f"Sc{side}", p["bogie_cm_distance"] * S.z)
            cm.v2pt_theory(hinge, N, S)
            self._body(f"bogie_{side}", cm, S, p["bogie_mass"], _inertia(S, p, "bogie", mirror_x=sx < 0))
            for w in WHEELS:
                wx, wy = WHEEL_SIGNS[w]
                if wx != sx:
                    continue
                self._leg(w, wx, wy, S, hinge, delta)

    def _leg(self, w, sx, sy, S, hinge, delta):
        p, q, u, N = self.p, self.q, self.u, self.N
        k = WHEELS.index(w)
        b1, b2 = q[7 + 2 * k], q[8 + 2 * k]
        db1, db2 = u[7 + 2 * k], u[8 + 2 * k]
        steer, dsteer = q[15 + k], u[15 + k]
        spin, dspin = q[19 + k], u[19 + k]
        h1 = hinge.locatenew(f"H1{w}", sy * p["bogie_hinge_length"] * S.y - p["bogie_hinge_height"] * S.z)
        h1.v2pt_theory(hinge, N, S)
        M1 = S.orientnew(f"M1{w}", "Axis", (-sy * delta + b1, S.x))
        M1.set_ang_vel(S, db1 * S.x)
        c1 = h1.locatenew(f"C1{w}", sx * p["module1_cx"] * M1.x + sy * p["module1_cy"] * M1.y
                          + p["module1_cz"] * M1.z)
        c1.v2pt_theory(h1, N, M1)
        self._body(f"module1_{w}", c1, M1, p["module1_mass"],
                   _inertia(M1, p, "module1", mirror_x=sx < 0, mirror_y=sy < 0))
        h2 = h1.locatenew(f"H2{w}", sy * p["module1_length"] * M1.y)
        h2.v2pt_theory(h1, N, M1)
        M2 = M1.orientnew(f"M2{w}", "Axis", (b2, M1.x))
        M2.set_ang_vel(M1, db2 * M1.x)
        c2 = h2.locatenew(f"C2{w}", sx * p["module2_cx"] * M2.x + sy * p["module2_cy"] * M2.y
                          + p["module2_cz"] * M2.z)
        c2.v2pt_theory(h2, N, M2)
        self._body(f"module2_{w}", c2, M2, p["module2_mass"],
                   _inertia(M2, p, "module2", mirror_x=sx < 0, mirror_y=sy < 0))
        hub = M2.orientnew(f"V{w}", "Axis", (sy * delta, M2.x))  # steer axis vertical at rest
        hub.set_ang_vel(M2, 0)
        T = hub.orientnew(f"T{w}", "Axis", (steer, hub.z))
        T.set_ang_vel(hub, dsteer * hub.z)
        # Spin about the axle, positive rolling forward: about -T.x (T.x points to the right).
        W = T.orientnew(f"W{w}", "Axis", (-spin, T.x))
        W.set_ang_vel(T, -dspin * T.x)
        centre = h2.locatenew(f"Wc{w}", sx * p["wheel_offset_x"] * M2.x + sy * p["wheel_offset_y"] * M2.y
                              + p["wheel_offset_z"] * M2.z)
        centre.v2pt_theory(h2, N, M2)
        self._body(f"wheel_{w}", centre, W, p["wheel_mass"], _inertia(W, p, "wheel"))
        self.wheel_outputs[w] = (centre, T, W)

    def kinematic_equations(self):
        """q' = f(q, u): Euler-angle rates from the body-fixed angular velocity; joints q' = u."""
        q, u = self.q, self.u
        pitch, roll = q[4], q[5]
        wx, wy, wz = u[3], u[4], u[5]
        s = wy * sm.sin(roll) + wz * sm.cos(roll)
        rates = [u[0], u[1], u[2], s / sm.cos(pitch), wy * sm.cos(roll) - wz * sm.sin(roll),
                 wx + s * sm.tan(pitch)] + [u[i] for i in range(6, N_DOF)]
        return sm.Matrix(rates)


def derive():
    """Returns dict name -> (list of sympy expressions in q[i], u[i], p[i]) for code generation."""
    model = _Model()
    qd = model.kinematic_equations()
    kd = [model.q[i].diff(me.dynamicsymbols._t) - qd[i] for i in range(N_DOF)]
    kane = me.KanesMethod(model.N, q_ind=list(model.q), u_ind=list(model.u), kd_eqs=kd)
    kane.kanes_equations(model.bodies, model.loads)
    mass = kane.mass_matrix
    forcing = kane.forcing
    N = model.N
    wheel_exprs = []
    for w in WHEELS:
        centre, T, W = model.wheel_outputs[w]
        pos = _position(centre, model)
        rot = T.dcm(N).T  # columns: T.x, T.y, T.z in N
        vel = centre.vel(N).to_matrix(N)
        ang = W.ang_vel_in(N).to_matrix(N)
        jv = vel.jacobian(model.u)
        jw = ang.jacobian(model.u)
        wheel_exprs += list(pos) + list(rot) + list(jv) + list(jw)
    points = []
    for name in BODY_POINTS:
        points += list(_position(model.points[name], model))
    cms = []
    for body in model.bodies:
        cms += list(_position(body.masscenter, model))
    return model, {
        "mass_forcing": [mass[i, j] for i in range(N_DOF) for j in range(i + 1)] + list(forcing),
        "qdot": list(qd),
        "wheel_kinematics": wheel_exprs,
        "points": points,
        "mass_centres": cms,
    }


def _position(point, model):
    return point.pos_from(model.origin).to_matrix(model.N)


def _plain(exprs, model):
    """Replace dynamicsymbols by plain C array symbols q[i], u[i]."""
    t = me.dynamicsymbols._t
    rep = {}
    for i in range(N_DOF):
        rep[model.q[i].diff(t)] = sm.Symbol(f"qd[{i}]")
        rep[model.q[i]] = sm.Symbol(f"q[{i}]", real=True)
        rep[model.u[i]] = sm.Symbol(f"u[{i}]", real=True)
    return [sm.sympify(e).xreplace(rep) for e in exprs]


# The generated C functions: each one's signature and the expression lists (of derive()) it computes,
# written to its output arrays in turn. Why M, F and the wheel kinematics in one function: every
# evaluation needs all three at the same q, and one CSE over them shares the frames' rotations and the
# wheels' partial velocities (7 % fewer operations, 17 fewer sin/cos pairs, 3-4 % of an evaluation);
# the kinematics alone stay for Python's read-outs (Model.wheel_kinematics).
FUNCTIONS = {
    "mass_forcing_kinematics": ("const double *q, const double *u, const double *p, double *mf, double *wk",
                                (("mf", "mass_forcing"), ("wk", "wheel_kinematics"))),
    "qdot": ("const double *q, const double *u, double *out", (("out", "qdot"),)),
    "wheel_kinematics": ("const double *q, const double *p, double *out", (("out", "wheel_kinematics"),)),
    "points": ("const double *q, const double *p, double *out", (("out", "points"),)),
    "mass_centres": ("const double *q, const double *p, double *out", (("out", "mass_centres"),)),
}
SIGNATURES = {name: signature for name, (signature, _) in FUNCTIONS.items()}


def _c_function(name, outputs):
    """outputs: (array, expressions) in order, one CSE over all of them."""
    exprs = [e for _, part in outputs for e in part]
    targets = [f"{array}[{i}]" for array, part in outputs for i in range(len(part))]
    subs, reduced = sm.cse(exprs, symbols=sm.numbered_symbols("x"), order="none")
    printer = C99CodePrinter()
    lines = [f"void am_{name}({SIGNATURES[name]})", "{"]
    for sym, val in subs:
        lines.append(f"    const double {sym} = {printer.doprint(val)};")
    for target, e in zip(targets, reduced, strict=True):
        lines.append(f"    {target} = {printer.doprint(e)};")
    lines.append("}")
    return "\n".join(lines), sum(sm.count_ops(v) for _, v in subs) + sum(sm.count_ops(e) for e in reduced)


def generate(path: Path = GENERATED_C) -> dict:
    """Derive and write the C source; returns timing and size figures."""
    t0 = time.perf_counter()
    model, funcs = derive()
    t1 = time.perf_counter()
    parts = []
    ops = {}
    plain = {name: _plain(exprs, model) for name, exprs in funcs.items()}
    for name, (_, outputs) in FUNCTIONS.items():
        code, n_ops = _c_function(name, [(array, plain[part]) for array, part in outputs])
        if "qd[" in code:
            raise RuntimeError(f"{name} still depends on coordinate derivatives")
        parts.append(code)
        ops[name] = int(n_ops)
    t2 = time.perf_counter()
    header = (
        "/* GENERATED by archimede_sim.model.derive (python -m archimede_sim.model.derive). DO NOT EDIT.\n"
        f" * 23-DOF Archimede Kane model. Coordinates: {', '.join(COORDINATES)}.\n"
        f" * Parameters p[0..{len(PARAMETERS) - 1}]: {', '.join(PARAMETERS)}.\n"
        " * mass_forcing_kinematics: mf, the lower triangle of M row by row (276 values), then F (23);\n"
        " *   wk, the wheel kinematics below (one CSE over both).\n"
        " * wheel_kinematics per wheel (fl, fr, rl, rr): centre (3), steer frame rows of [Tx Ty Tz]\n"
        " *   as a 3x3 row-major matrix whose columns are the axes in N (9), Jv (3x23), Jw (3x23).\n"
        " * points: G, B_l, B_r positions in N. mass_centres: every body's centre of mass in N.\n"
        " */\n#include <math.h>\n\n"
    )
    source = header + "\n\n".join(parts) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(source)
    return {"derive_s": t1 - t0, "codegen_s": t2 - t1, "ops": ops,
            "sha256": hashlib.sha256(source.encode()).hexdigest()}


if __name__ == "__main__":
    import json

    print(json.dumps(generate(), indent=2))
