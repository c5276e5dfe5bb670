"""The compiled model: builds (or finds in the cache) the shared library and binds it to a rover.

Why the split: the library depends only on the model's STRUCTURE (generated source + runtime C +
extension sources), so it is compiled once per structure and cached under $ARCHIMEDE_CACHE
(default ~/.cache/archimede) keyed on the sources' hash. `Model` then carries the NUMBERS: the rover
description (and any overrides) packed into plain arrays the C code reads at every call, so a new
parameter set costs microseconds.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from archimede_sim.model import derive, layout
from archimede_sim.model.extensions import Extension, c_source, parameter_vector
from archimede_sim.model.integrators import TABLE as INTEGRATOR_TABLE

NDOF = derive.N_DOF
NX = 2 * NDOF
PACKAGE_DIR = Path(__file__).resolve().parent
NATIVE_DIR = PACKAGE_DIR / "native"  # the runtime: runtime.c, the one unit its parts are compiled as
RUNTIME_C = NATIVE_DIR / "runtime.c"
CFLAGS = ("-O3", "-shared", "-fPIC", "-std=c99", "-D_DEFAULT_SOURCE", "-fno-math-errno")
# Penetration p of eq. (7) per contact arc: "centroid" (the paper's Fig. 7 and the authors' code:
# at the arc's contact centroid, p = R - |centroid - centre|) or "depth" (the arc's deepest point).
PENETRATION_MEASURES = ("centroid", "depth")
RIM_SAMPLES = 360  # 1 degree: the contact arc of a resting wheel spans about 30 samples
TERRAIN_BLOCK = 8  # cells per side of the blocks whose maxima bound the contact search

STATE_NAMES = [f"{c}" for c in derive.COORDINATES] + [f"{s}" for s in derive.SPEEDS]

_d = ctypes.c_double
_dp = ctypes.POINTER(ctypes.c_double)


# The structs crossing the seam, bound by name from their one description (archimede_sim.model.layout;
# load_library checks every field against the compiled library's offsets).
_Sim = layout.ctypes_struct(layout.AM_SIM)
_Motors = layout.ctypes_struct(layout.AM_MOTORS)
_Solver = layout.ctypes_struct(layout.AM_SOLVER)


# MotorBank attribute -> am_motors field, for the registers and the firmware state.
BANK_FIELDS = {
    "mode": "mode", "torque_enabled": "enabled", "goal_position": "goal_position",
    "goal_velocity": "goal_velocity", "profile_velocity": "profile_velocity",
    "profile_acceleration": "profile_acceleration", "velocity_limit": "velocity_limit",
    "current_limit": "current_limit", "goal_current": "goal_current", "goal_duty": "goal_duty",
    "position_p_gain": "pos_p", "position_i_gain": "pos_i", "position_d_gain": "pos_d",
    "velocity_p_gain": "vel_p", "velocity_i_gain": "vel_i", "feedforward_1st_gain": "ff1",
    "feedforward_2nd_gain": "ff2", "position_trajectory": "position_trajectory",
    "velocity_trajectory": "velocity_trajectory", "_accel_trajectory": "accel_trajectory",
    "_integral": "integral", "_was_active": "was_active", "_last_mode": "last_mode",
}


def compiled_motors(bank, direction=None, offset=None) -> _Motors:
    """The compiled firmware in the state of `bank` (an 8-motor MotorBank): registers, controller
    state and all. direction and offset (8 each) map shafts to joints; default 1 and 0."""
    from archimede_driver import motor_model as mm
    from archimede_driver import units

    if bank.n != 8:
        raise ValueError(f"the compiled firmware drives 8 motors, the bank has {bank.n}")
    m = _Motors()
    for attribute, name in BANK_FIELDS.items():
        getattr(m, name)[:] = [v.item() for v in np.asarray(getattr(bank, attribute))]
    m.direction[:] = [1.0] * 8 if direction is None else [float(v) for v in direction]
    m.offset[:] = [0.0] * 8 if offset is None else [float(v) for v in offset]
    m.stall_torque[:] = bank.stall_torque.tolist()  # each motor's model
    m.stall_current[:] = bank.stall_current.tolist()
    m.no_load_speed[:] = bank.no_load_speed.tolist()
    m.rad_per_tick[:] = [units.RAD_PER_TICK] * 8
    m.rad_s_per_unit[:] = [units.RAD_S_PER_VELOCITY_UNIT] * 8
    m.duty_per_pwm[:] = [units.DUTY_PER_PWM_UNIT] * 8
    m.control_period = mm.CONTROL_PERIOD
    return m


def cache_dir() -> Path:
    root = os.environ.get("ARCHIMEDE_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "archimede"


def _sources(extensions: tuple[Extension, ...]) -> dict[str, str]:
    """Each translation unit's name and text; the runtime's text is its parts and headers joined
    (what its object is keyed on), compiled from NATIVE_DIR with the generated header beside it."""
    for generated in (derive.GENERATED_C, layout.HEADER):
        if not generated.is_file():
            raise FileNotFoundError(f"generated model source missing: {generated} "
                                    "(run python -m archimede_sim.model.derive and "
                                    "python -m archimede_sim.model.layout)")
    runtime = "\0".join(f"{path.name}\0{path.read_text()}" for path in
                        sorted([*NATIVE_DIR.glob("*.[ch]"), layout.HEADER]) if path != RUNTIME_C)
    return {"model.c": derive.GENERATED_C.read_text(), "runtime.c": RUNTIME_C.read_text() + "\0" + runtime,
            "extensions.c": c_source(extensions)}


def _digest(*parts: str) -> str:
    digest = hashlib.sha256()
    for part in parts:
        digest.update(part.encode() + b"\0")
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()[:20]


def _run_gcc(args: list[str]) -> None:
    result = subprocess.run(["gcc", *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"compiling the model failed:\n{result.stderr[-4000:]}")


def _object(name: str, text: str) -> Path:
    """One source compiled to a cached object file. The generated model (seconds of gcc) is compiled
    once, so a new extension costs only its own small file and a link: trying candidate physics by
    the dozen stays cheap. The runtime is compiled from its own files (it includes its parts)."""
    target = cache_dir() / "sim" / "obj" / f"{Path(name).stem}_{_digest(name, text)}.o"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        if name == RUNTIME_C.name:
            src, includes = RUNTIME_C, ["-I", str(NATIVE_DIR), "-I", str(layout.HEADER.parent)]
        else:
            src, includes = Path(tmp) / name, []
            src.write_text(text)
        out = Path(tmp) / target.name
        _run_gcc([*CFLAGS, *includes, "-c", "-o", str(out), str(src)])
        os.replace(out, target)  # atomic: concurrent builders (sweep workers) never see half a file
    return target


def build_library(extensions: tuple[Extension, ...] = ()) -> Path:
    """Link the model for this structure unless the cache already holds it; returns the .so path."""
    sources = _sources(extensions)
    key = _digest(*(f"{name}\0{sources[name]}" for name in sorted(sources)))
    target = cache_dir() / "sim" / f"archimede_model_{key}.so"
    if target.is_file():
        return target
    objects = [str(_object(name, text)) for name, text in sorted(sources.items())]
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        out = Path(tmp) / target.name
        _run_gcc([*CFLAGS, "-o", str(out), *objects, "-lm"])
        os.replace(out, target)
    return target


_LIBS: dict[Path, ctypes.CDLL] = {}


def load_library(extensions: tuple[Extension, ...] = ()) -> ctypes.CDLL:
    path = build_library(extensions)
    lib = _LIBS.get(path)
    if lib is None:
        lib = ctypes.CDLL(str(path))
        for struct, binding in ((layout.AM_SIM, _Sim), (layout.AM_MOTORS, _Motors),
                                (layout.AM_SOLVER, _Solver)):
            layout.check(lib, struct, binding)
        ptr = ctypes.POINTER(_Sim)
        lib.am_rhs.argtypes = [ptr, _d, _dp, _dp]
        lib.am_rhs.restype = ctypes.c_int
        lib.am_jacobian.argtypes = [ptr, _d, _dp, _dp]
        lib.am_jacobian.restype = ctypes.c_int
        lib.am_mass_and_force.argtypes = [ptr, _d, _dp, _dp, _dp]
        lib.am_mass_and_force.restype = None
        sptr = ctypes.POINTER(_Solver)
        for spec in INTEGRATOR_TABLE.values():
            if spec.compiled:
                entry = getattr(lib, spec.entry)
                entry.argtypes = [ptr, _dp, _d, _d, sptr]
                entry.restype = ctypes.c_int
        lib.am_points_many.argtypes = [_dp, _dp, ctypes.c_int, _dp]
        lib.am_points_many.restype = None
        for name in ("am_wheel_kinematics", "am_points", "am_mass_centres"):
            fn = getattr(lib, name)
            fn.argtypes = [_dp, _dp, _dp]
            fn.restype = None
        mptr = ctypes.POINTER(_Motors)
        lib.am_motor_duty.argtypes = [mptr, _dp, _dp, _d]
        lib.am_motor_duty.restype = None
        lib.am_run.argtypes = [ptr, mptr, _dp, _d, ctypes.c_int, _d, ctypes.c_void_p, sptr, _dp, _dp]
        lib.am_run.restype = ctypes.c_int
        _LIBS[path] = lib
    return lib


def model_parameters(rover) -> np.ndarray:
    """The generated code's parameter vector p, in derive.PARAMETERS order, from the rover."""
    def inertia(prefix, it):
        return {f"{prefix}_i{a}": getattr(it, a) for a in ("xx", "yy", "zz", "xy", "xz", "yz")}

    b, m1, m2, w = rover.bogie, rover.modules.module_1, rover.modules.module_2, rover.wheel
    values = {
        "chassis_mass": rover.chassis.mass, **inertia("chassis", rover.chassis.inertia),
        "bogie_mass": b.mass, **inertia("bogie", b.inertia),
        "bogie_hinge_offset": b.offset_x, "bogie_cm_distance": b.cm_distance,
        "bogie_hinge_length": b.hinge_length, "bogie_hinge_height": b.hinge_height,
        "bogie_inclination": b.inclination,
        "module1_length": m1.length, "module1_mass": m1.mass,
        "module1_cx": m1.com[0], "module1_cy": m1.com[1], "module1_cz": m1.com[2],
        **inertia("module1", m1.inertia),
        "module2_mass": m2.mass,
        "module2_cx": m2.com[0], "module2_cy": m2.com[1], "module2_cz": m2.com[2],
        **inertia("module2", m2.inertia),
        "wheel_mass": w.mass, **inertia("wheel", w.inertia),
        "wheel_offset_x": w.offset[0], "wheel_offset_y": w.offset[1], "wheel_offset_z": w.offset[2],
        "gravity": rover.ground.gravity,
    }
    return np.array([float(values[name]) for name in derive.PARAMETERS])


def joint_preloads(rover) -> list[float]:
    """The eight S-structure preloads m0 [N m] in module-joint order (fl1, fl2, fr1, ..., rr2):
    joint j of wheel w is the description's preload[w].tau_1 (module 1) or tau_2 (module 2)."""
    from archimede_description import WHEELS

    pre = rover.s_structure.preload
    return [getattr(pre[w], tau).m0 for w in WHEELS for tau in ("tau_1", "tau_2")]


class Model:
    """One rover's numbers bound to the compiled structure. Not thread-safe (one per worker)."""

    def __init__(self, rover, terrain, *, gammas=(0.0,) * 6, extensions: tuple[Extension, ...] = (),
                 extension_values: dict[str, float] | None = None,
                 joint_damping: np.ndarray | None = None, rim_samples: int = RIM_SAMPLES,
                 penetration: str = "centroid"):
        self.rover = rover
        self.extensions = tuple(extensions)
        self.lib = load_library(self.extensions)
        self.p = model_parameters(rover)
        self.ep = np.array(parameter_vector(self.extensions, extension_values) or [0.0])
        self.extension_names = [f"{e.name}.{p}" for e in self.extensions for p in e.parameters]
        self.heights = np.ascontiguousarray(terrain.heights, dtype=np.float64)
        self.terrain = terrain
        s = self.sim = _Sim()
        s.p = self.p.ctypes.data_as(_dp)
        s.ep = self.ep.ctypes.data_as(_dp)
        ss = rover.s_structure
        m0 = joint_preloads(rover)
        damping = np.full(8, ss.damping) if joint_damping is None else np.asarray(joint_damping, float)
        if damping.shape != (8,):
            raise ValueError(f"joint_damping must have 8 values (fl1..rr2), got shape {damping.shape}")
        for j in range(8):
            s.m0[j] = m0[j]
            s.k_spring[j] = ss.stiffness
            s.sharpness[j] = ss.sharpness
            s.c_joint[j] = damping[j]
        g = rover.ground
        s.kg, s.cg, s.sigma, s.damping_depth = g.stiffness, g.damping, g.exponent, g.damping_depth
        if len(gammas) != 6:
            raise ValueError(f"friction needs 6 Makkar gammas, got {len(gammas)}")
        for i, v in enumerate(gammas):
            s.gam[i] = float(v)
        s.radius = rover.geometry.wheel_radius
        from archimede_driver.motor_model import motor_limits

        motors = motor_limits(rover)  # each motor's model, steer fl..rr then drive fl..rr
        s.stall_torque[:] = [v.stall_torque for v in motors]
        s.no_load_speed[:] = [v.no_load_speed for v in motors]
        s.n_rim = int(rim_samples)
        if penetration not in PENETRATION_MEASURES:
            raise ValueError(f"penetration: must be one of {PENETRATION_MEASURES}, got {penetration!r}")
        s.centroid_penetration = int(penetration == "centroid")
        s.heights = self.heights.ctypes.data_as(_dp)
        s.ny, s.nx = self.heights.shape
        s.x0, s.y0 = terrain.origin
        s.dx, s.dy = terrain.spacing
        # Block maxima let the contact search skip rim points that cannot reach the local terrain;
        # where maxima and minima agree the ground under the wheel is one plane (no grid lookups).
        # Block b covers cells [b*B, (b+1)*B] (its far edge shared with the next block).
        B = TERRAIN_BLOCK
        ny, nx = self.heights.shape
        nby, nbx = max(1, -(-(ny - 1) // B)), max(1, -(-(nx - 1) // B))
        hi, lo = np.empty((nby, nbx)), np.empty((nby, nbx))
        for j in range(nby):
            for i in range(nbx):
                cells = self.heights[j * B:(j + 1) * B + 1, i * B:(i + 1) * B + 1]
                hi[j, i], lo[j, i] = cells.max(), cells.min()
        self.block_max, self.block_min = np.ascontiguousarray(hi), np.ascontiguousarray(lo)
        s.block_max = self.block_max.ctypes.data_as(_dp)
        s.block_min = self.block_min.ctypes.data_as(_dp)
        s.block, s.nbx, s.nby = B, nbx, nby
        self._ptr = ctypes.byref(s)
        self._xdot = np.zeros(NX)
        self._x = np.zeros(NX)
        self._xdot_p = self._xdot.ctypes.data_as(_dp)
        self._x_p = self._x.ctypes.data_as(_dp)

    # -- evaluation -------------------------------------------------------------------------
    def set_motor_drive(self, duty: np.ndarray, torque_cap: np.ndarray) -> None:
        """Hold the 8 motors' PWM duty [-1, 1] and torque caps [N m] (steer fl..rr, drive fl..rr; a
        cap of 0 is torque off) until the next call. The shaft torque follows the DC motor's
        torque-speed line at every evaluation, as MotorBank.torque does at its sampling instant."""
        duty, torque_cap = np.asarray(duty, dtype=float), np.asarray(torque_cap, dtype=float)
        if duty.shape != (8,) or torque_cap.shape != (8,):
            raise ValueError(f"duty and torque_cap need 8 values, got {duty.shape} and {torque_cap.shape}")
        for k in range(8):
            self.sim.duty[k] = float(duty[k])
            self.sim.tau_cap[k] = float(torque_cap[k])

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """x' for scipy. Returns an internal buffer: copy it if you keep it."""
        self._x[:] = x
        if not self.lib.am_rhs(self._ptr, t, self._x_p, self._xdot_p):
            raise FloatingPointError("mass matrix not positive definite")
        return self._xdot

    def jacobian(self, t: float, x: np.ndarray) -> np.ndarray:
        J = np.zeros((NX, NX))
        x = np.ascontiguousarray(x, dtype=float)
        if not self.lib.am_jacobian(self._ptr, t, x.ctypes.data_as(_dp), J.ctypes.data_as(_dp)):
            raise FloatingPointError("mass matrix not positive definite")
        return J

    def mass_and_force(self, x: np.ndarray, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """M(q) and the total generalised force (F plus springs, motors, contact, extensions)."""
        M = np.zeros((NDOF, NDOF))
        f = np.zeros(NDOF)
        x = np.ascontiguousarray(x, dtype=float)
        self.lib.am_mass_and_force(self._ptr, t, x.ctypes.data_as(_dp), M.ctypes.data_as(_dp),
                                   f.ctypes.data_as(_dp))
        return M, f

    def force_slopes(self, x: np.ndarray, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """The analytic slopes the stiff integrators put in their iteration matrix: D = dQ/du
        (23 x 23; damping, friction, contact, motors, extensions) and dQ[beta_j]/dbeta_j (8;
        the S-structure springs and extensions), at state x."""
        self.sim.want_jac = 1
        try:
            self.mass_and_force(x, t)
            return (np.ctypeslib.as_array(self.sim.D).reshape(NDOF, NDOF).copy(),
                    np.ctypeslib.as_array(self.sim.Kb).copy())
        finally:
            self.sim.want_jac = 0

    def points(self, X: np.ndarray) -> np.ndarray:
        """(n, 3, 3): G, B_l, B_r positions for each state row of X."""
        X = np.ascontiguousarray(np.atleast_2d(X), dtype=float)
        out = np.zeros((X.shape[0], 9))
        self.lib.am_points_many(self.p.ctypes.data_as(_dp), X.ctypes.data_as(_dp), X.shape[0],
                                out.ctypes.data_as(_dp))
        return out.reshape(-1, 3, 3)

    def wheel_kinematics(self, q: np.ndarray) -> np.ndarray:
        """(4, 150): per wheel centre (3), steer frame (9, row-major, columns = axes), Jv, Jw."""
        q = np.ascontiguousarray(q[:NDOF], dtype=float)
        out = np.zeros(600)
        self.lib.am_wheel_kinematics(q.ctypes.data_as(_dp), self.p.ctypes.data_as(_dp),
                                     out.ctypes.data_as(_dp))
        return out.reshape(4, 150)

    def mass_centres(self, q: np.ndarray) -> np.ndarray:
        q = np.ascontiguousarray(q[:NDOF], dtype=float)
        out = np.zeros(3 * 15)
        self.lib.am_mass_centres(q.ctypes.data_as(_dp), self.p.ctypes.data_as(_dp), out.ctypes.data_as(_dp))
        return out.reshape(15, 3)

    @property
    def n_rhs(self) -> int:
        return int(self.sim.n_rhs)

    # -- integrators over one control period ------------------------------------------------
    def solver(self, rtol: float, atol: float, h: np.ndarray, stats: np.ndarray, sub: int = 1,
               step: float = 0.0) -> _Solver:
        """An integrator's settings for advance and run: tolerances, the carried step h ([step,
        previous error]) and stats (3 int64: accepted, rejected, ROS2 periods), which must outlive
        it; sub fixed steps of `step` for the fixed-step methods."""
        if h.dtype != np.float64 or h.shape != (2,) or stats.dtype != np.int64 or stats.shape != (3,):
            raise ValueError("h must be 2 float64 and stats 3 int64")
        return _Solver(sub=int(sub), step=float(step), rtol=float(rtol), atol=float(atol),
                       h=h.ctypes.data_as(_dp), stats=stats.ctypes.data_as(ctypes.POINTER(ctypes.c_long)))

    def entry(self, method: str) -> ctypes.c_void_p:
        """The compiled period entry of integrator `method` (integrators.TABLE), for am_run."""
        spec = INTEGRATOR_TABLE.get(method)
        if spec is None or not spec.compiled:
            compiled = [name for name, i in INTEGRATOR_TABLE.items() if i.compiled]
            raise ValueError(f"integrator: the compiled loop needs one of {compiled}, got {method!r}")
        return ctypes.cast(getattr(self.lib, spec.entry), ctypes.c_void_p)

    def advance(self, method: str, x: np.ndarray, t0: float, t1: float, solver: _Solver) -> None:
        """Advance x in place from t0 to t1 with the compiled integrator `method`, torques held."""
        self.entry(method)  # names a wrong method
        fn = getattr(self.lib, INTEGRATOR_TABLE[method].entry)
        if not fn(self._ptr, x.ctypes.data_as(_dp), t0, t1, ctypes.byref(solver)):
            raise FloatingPointError(f"{method} failed between t={t0} and {t1}")

    def run(self, motors: _Motors, x: np.ndarray, t0: float, n: int, period: float, method: str,
            substeps: int, rtol: float, atol: float, h: np.ndarray, stats: np.ndarray):
        """n control periods entirely in C; returns (states (n, NX), contacts (n,)). x is advanced."""
        out = np.zeros((n, NX))
        contacts = np.zeros(n)
        solver = self.solver(rtol, atol, h, stats, substeps, period / substeps)
        done = self.lib.am_run(self._ptr, ctypes.byref(motors), x.ctypes.data_as(_dp), t0, n, period,
                               self.entry(method), ctypes.byref(solver), out.ctypes.data_as(_dp),
                               contacts.ctypes.data_as(_dp))
        if done != n:
            raise FloatingPointError(f"{method} failed at t={t0 + (done + 1) * period:.4f} s")
        return out, contacts
