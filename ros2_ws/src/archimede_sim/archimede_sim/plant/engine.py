"""The simulated rover as a fake bus's motor engine: the eight motor shafts are the model's joints.

`FakeBus` is the motors' protocol side; what moves the shafts is an engine (see
`archimede_driver.motor_engine`). `SimEngine` is the one whose shafts are the 23-DOF model's steer
and wheel joints: the XM430 firmware loops run compiled (`am_motor_duty`, equal to the driver's
`MotorBank`), each control period's PWM duty is held while the integrator advances the model and
the DC motor's back-EMF acts continuously, and a whole chunk of periods runs in one C call
(`am_run`) that releases the GIL. So the bus's responder, another process, never waits for it, and
the physics costs no interpreter time per period.

Its clock is simulated time. Stepped by an `EngineRunner` it runs in real time when it can and falls
behind (counted, never skipping) when it cannot; a stack on /clock then simply runs slower.

Conventions, as the driver applies them (`archimede_driver.wheel_driver`): the driver reads a joint
as direction * (shaft + homing) and writes homing = direction * offset, so joint = direction * shaft
+ offset, i.e. shaft = direction * (joint - offset). The firmware works on the shaft; `am_run` maps
it (the duty changes sign with the direction, the torque cap does not). No rclpy here.
"""

from __future__ import annotations

import ctypes
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from archimede_description import WHEELS
from archimede_description.names import steer_joint
from archimede_driver.motor_engine import INPUTS, OUTPUT_DTYPE, Thermal
from archimede_driver.motor_model import MotorBank, motor_limits
from archimede_sim.model.derive import COORDINATES
from archimede_sim.model.integrators import COMPILED_LOOP, DEFAULT_INTEGRATOR, Stepper
from archimede_sim.model.runtime import BANK_FIELDS, NDOF, Model, compiled_motors
from archimede_sim.studies.friction import makkar_gammas
from archimede_sim.studies.scenarios import CONTROL_PERIOD, rest_state, simulate
from archimede_sim.studies.terrain import Terrain

STEER_Q = COORDINATES.index(steer_joint(WHEELS[0]))  # steer fl..rr, then wheel fl..rr, as the motors
MOTOR_Q = slice(STEER_Q, STEER_Q + 8)
MOTOR_U = slice(NDOF + STEER_Q, NDOF + STEER_Q + 8)
JOINT_NAMES = tuple(COORDINATES[6:])  # every joint of the model: bogie, S-structures, steer, wheels
# s of simulated time the rover may run ahead of the driver's last packet (sim serve --lockstep): three
# of its 100 Hz cycles, so a driver on time is never held, one held back by a busy machine is waited for.
LOCKSTEP_S = 0.03
SETTLE_S = 0.3  # s on the ground, motors holding, before the bus takes over
HEAT_EVERY_S = 0.05  # s of simulated time between updates of the motors' temperatures
_dp = ctypes.POINTER(ctypes.c_double)


@dataclass(frozen=True)
class GroundTruth:
    """The chassis as the simulator has it, SI, in the sim's world frame (REP 103 axes, z up).

    position is G, the chassis centre of mass; quaternion (x, y, z, w) from the Z-Y-X yaw,
    pitch, roll; linear and angular velocity in body axes; acceleration is the world-frame mean
    acceleration of G over the last step."""

    time: float  # simulated time [s]: the stamp of everything published from it
    position: tuple[float, float, float]
    yaw: float
    pitch: float
    roll: float
    quaternion: tuple[float, float, float, float]
    linear_velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    joint_position: tuple[float, ...]  # JOINT_NAMES [rad]
    joint_velocity: tuple[float, ...]  # [rad/s]


def quaternion_zyx(yaw: float, pitch: float, roll: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def rotation_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Body-to-world rotation matrix of the Z-Y-X angles."""
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def motor_map(rover, ids: Iterable[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each bus motor (in the bus's id order): its index in the sim's motor order (steer fl..rr,
    drive fl..rr), its direction, and its joint offset [rad]. An id the rover does not have is an
    error naming it."""
    by_id = {}
    for k, w in enumerate(WHEELS):
        m = rover.motors.wheels[w]
        by_id[m.steer_id] = (k, m.steer_direction, m.steer_offset)
        by_id[m.drive_id] = (4 + k, m.drive_direction, 0.0)
    ids = list(ids)
    unknown = [i for i in ids if i not in by_id]
    if unknown:
        raise ValueError(f"motor ids {unknown} are not in the rover description (it has {sorted(by_id)})")
    rows = [by_id[i] for i in ids]
    return (np.array([r[0] for r in rows], dtype=np.int64), np.array([float(r[1]) for r in rows]),
            np.array([float(r[2]) for r in rows]))


# The engine's inputs are the goal registers MotorBank holds under the same names (motor_engine.INPUTS):
# each goes to its am_motors field.
_FIRMWARE_INPUTS = {name: BANK_FIELDS[name] for name in INPUTS}


class SimEngine:
    """The fake bus's motor engine backed by the 23-DOF model on a terrain (see the module doc).

    `time` is simulated time; `x` the model's state; `ground_truth` a snapshot safe to read from
    another thread (replaced whole after every run). Motors the bus does not have stay off.
    `extensions` (with `extension_values`) add physics to the model, as a fitted model names it
    (archimede_sim.model.extensions.Variant); `start_yaw` turns the rover about z before it settles.
    """

    def __init__(self, ids: Iterable[int], *, rover=None, terrain: Terrain | None = None,
                 start_xy: tuple[float, float] = (0.0, 0.0), integrator: str = DEFAULT_INTEGRATOR,
                 settle: float = SETTLE_S, extensions=(), extension_values: dict[str, float] | None = None,
                 start_yaw: float = 0.0):
        if rover is None:
            from archimede_description import load_rover

            rover = load_rover()
        if integrator not in COMPILED_LOOP:
            raise ValueError(f"integrator: the closed loop needs a compiled one, one of "
                             f"{list(COMPILED_LOOP)}; got {integrator!r}")
        self.rover = rover
        self.ids = list(ids)
        self.n = len(self.ids)
        self.sim_index, self.direction, self.offset = motor_map(rover, self.ids)
        terrain = terrain if terrain is not None else Terrain.flat()
        x0, y0 = (float(v) for v in start_xy)
        if not (math.isfinite(x0) and math.isfinite(y0) and math.isfinite(start_yaw)):
            raise ValueError(f"start position and yaw must be finite, got {start_xy!r}, {start_yaw!r}")
        self.model = Model(rover, terrain, gammas=tuple(float(g) for g in makkar_gammas(rover.friction)),
                           extensions=tuple(extensions), extension_values=extension_values)
        x = rest_state(self.model, x0)
        x[1], x[3] = y0, float(start_yaw)
        x[2] += self._clearance(x)
        if settle > 0.0:
            x = simulate(self.model, x, settle, integrator=integrator).states[-1].copy()
        self.x = np.ascontiguousarray(x)
        self.physics_step = CONTROL_PERIOD
        self.integrator = integrator
        stepper = Stepper(self.model, integrator)
        substeps = stepper.substeps(CONTROL_PERIOD) if stepper.step else 1
        self._h, self._stats = stepper.h, stepper.stats
        self._solver = self.model.solver(stepper.rtol, stepper.atol, self._h, self._stats, substeps,
                                         CONTROL_PERIOD / substeps)
        self._call = (self.x.ctypes.data_as(_dp), self.model.entry(integrator), ctypes.byref(self._solver))
        limits = motor_limits(rover)  # the model's eight motors, steer fl..rr then drive fl..rr
        direction, offset = np.ones(8), np.zeros(8)
        direction[self.sim_index], offset[self.sim_index] = self.direction, self.offset
        self.firmware = compiled_motors(MotorBank(limits, 8), direction, offset)
        # numpy views onto the firmware's arrays: registers in and present values out in one go.
        self._fw = {name: np.ctypeslib.as_array(getattr(self.firmware, name))
                    for name, kind in type(self.firmware)._fields_ if getattr(kind, "_length_", 0) == 8}
        self._fw["enabled"][:] = 0  # a motor the bus does not have, or not yet switched on
        self._firmware_p = ctypes.byref(self.firmware)
        self.thermal = Thermal(motor_limits(rover, self.ids), self.n)
        self._unheated = 0.0
        self.time = 0.0
        self.wall_stepping_s = 0.0  # wall time spent in run(), for the real-time capacity
        self._accel = np.zeros(3)
        self._snapshot = (self.time, self.x.copy(), self._accel.copy())

    def _clearance(self, x: np.ndarray) -> float:
        """How far to lower (or raise) the rover so its wheel touching the terrain highest just
        touches it: on a slope no wheel starts inside the ground, the others drop while settling."""
        centres = self.model.wheel_kinematics(x)[:, 0:3]
        bottoms = centres[:, 2] - self.rover.geometry.wheel_radius
        ground = np.asarray(self.model.terrain.height(centres[:, 0], centres[:, 1]), dtype=float)
        return float(np.max(ground - bottoms)) + 1e-4

    # -- the engine seam ----------------------------------------------------------------------------
    def load(self, inputs: np.ndarray) -> None:
        for name, field in _FIRMWARE_INPUTS.items():
            self._fw[field][self.sim_index] = inputs[name]  # mode and enabled: cast to the C ints

    def reboot(self, index: int) -> None:
        k = self.sim_index[index]
        self._fw["integral"][k] = 0.0
        self._fw["was_active"][k] = 0

    def clear_turns(self, index: int) -> None:
        """A multi-turn CLEAR: the shaft reads within one turn again (the joint does not move)."""
        k, f = self.sim_index[index], self._fw
        shaft = f["direction"][k] * (self.x[STEER_Q + k] - f["offset"][k])
        turns = shaft - math.remainder(shaft, 2.0 * math.pi)
        f["offset"][k] += f["direction"][k] * turns
        f["position_trajectory"][k] -= turns

    def run(self, until: float) -> None:
        n = math.floor((until - self.time) / CONTROL_PERIOD + 1e-9)
        if n <= 0:
            return
        u0 = self.x[NDOF:NDOF + 3].copy()
        start = time.perf_counter()
        x_p, entry, solver = self._call
        done = self.model.lib.am_run(self.model._ptr, self._firmware_p, x_p, self.time, n, CONTROL_PERIOD,
                                     entry, solver, None, None)
        self.wall_stepping_s += time.perf_counter() - start
        if done != n:
            failed = self.time + (done + 1) * CONTROL_PERIOD
            raise FloatingPointError(f"the simulated rover's integration failed at t={failed:.4f} s")
        dt = n * CONTROL_PERIOD
        self.time += dt
        self._accel = (self.x[NDOF:NDOF + 3] - u0) / dt
        self._unheated += dt
        if self._unheated >= HEAT_EVERY_S:  # temperatures change over minutes
            self.thermal.heat(self._motor_values("current"), self._unheated)
            self._unheated = 0.0
        self._snapshot = (self.time, self.x.copy(), self._accel.copy())

    def _motor_values(self, field: str) -> np.ndarray:
        return self._fw[field][self.sim_index]

    def outputs(self) -> np.ndarray:
        out = np.empty(self.n, OUTPUT_DTYPE)
        f, k = self._fw, self.sim_index
        out["position"] = f["direction"][k] * (self.x[MOTOR_Q][k] - f["offset"][k])
        out["velocity"] = f["direction"][k] * self.x[MOTOR_U][k]
        for name in ("current", "duty", "position_trajectory", "velocity_trajectory"):
            out[name] = f[name][k]
        out["temperature"] = self.thermal.temperature
        return out

    @property
    def torque_on(self) -> int:
        """How many motors have torque on."""
        return int(np.count_nonzero(self._fw["enabled"]))

    # -- what a ground-truth publisher reads -------------------------------------------------------------
    @property
    def ground_truth(self) -> GroundTruth:
        """The latest state, safe to read from another thread: built from a snapshot the stepping
        thread replaces whole after each run."""
        return self._ground_truth(self._snapshot)

    @staticmethod
    def _ground_truth(snapshot) -> GroundTruth:
        t, x, accel = snapshot
        yaw, pitch, roll = (float(v) for v in x[3:6])
        body_v = rotation_zyx(yaw, pitch, roll).T @ x[NDOF:NDOF + 3]
        return GroundTruth(
            time=t, position=tuple(float(v) for v in x[0:3]), yaw=yaw, pitch=pitch, roll=roll,
            quaternion=quaternion_zyx(yaw, pitch, roll), linear_velocity=tuple(float(v) for v in body_v),
            angular_velocity=tuple(float(v) for v in x[NDOF + 3:NDOF + 6]),
            acceleration=tuple(float(v) for v in accel),
            joint_position=tuple(float(v) for v in x[6:NDOF]),
            joint_velocity=tuple(float(v) for v in x[NDOF + 6:]))


@dataclass(frozen=True)
class FramePose:
    """A pose and twist of base_link in odom (REP 105), SI; velocities in base_link axes."""

    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]  # x, y, z, w
    linear_velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]


class OdomFrame:
    """Maps the sim's world frame to odom and its chassis (G) to base_link.

    base_link is the chassis frame moved from G to the centre of the four wheel contact points as
    they are at the start (a fixed offset in chassis axes), as REP 103 and the README place it.
    odom is where base_link starts, turned by its starting yaw only (gravity stays along -z), so
    ground truth and the kinematics' odometry both start at the origin facing +x.
    """

    def __init__(self, engine: SimEngine):
        gt = engine.ground_truth
        wheels = engine.model.wheel_kinematics(engine.x)
        contact = wheels[:, 0:3].mean(axis=0) - np.array([0.0, 0.0, engine.rover.geometry.wheel_radius])
        r0 = rotation_zyx(gt.yaw, gt.pitch, gt.roll)
        self.offset = r0.T @ (contact - np.array(gt.position))  # G -> base_link origin, chassis axes
        self.origin = r0 @ self.offset + np.array(gt.position)
        self.yaw0 = gt.yaw
        self.gravity = float(engine.rover.ground.gravity)

    def base_link(self, gt: GroundTruth) -> FramePose:
        """base_link in odom from a ground-truth sample."""
        r = rotation_zyx(gt.yaw, gt.pitch, gt.roll)
        world = np.array(gt.position) + r @ self.offset - self.origin
        c, s = math.cos(self.yaw0), math.sin(self.yaw0)
        in_odom = (c * world[0] + s * world[1], -s * world[0] + c * world[1], world[2])
        w = np.array(gt.angular_velocity)
        v = np.array(gt.linear_velocity) + np.cross(w, self.offset)
        return FramePose(tuple(float(a) for a in in_odom),
                         quaternion_zyx(gt.yaw - self.yaw0, gt.pitch, gt.roll),
                         tuple(float(a) for a in v), tuple(float(a) for a in w))

    def specific_force(self, gt: GroundTruth) -> tuple[float, float, float]:
        """What an accelerometer at G reads in chassis axes: acceleration minus gravity (at rest,
        +g along the chassis z)."""
        r = rotation_zyx(gt.yaw, gt.pitch, gt.roll)
        f = r.T @ (np.array(gt.acceleration) + np.array([0.0, 0.0, self.gravity]))
        return tuple(float(a) for a in f)


def sim_bus(ids: Iterable[int] = range(1, 9), baudrate: int | None = None, **engine_options):
    """A FakeBus whose motors move the simulated rover, stepped by `advance(now)` (tests, studies);
    `sim serve` puts the same engine behind a responder process instead. Its engine is `bus.engine`."""
    from archimede_driver.fakebus import FakeBus

    engine = SimEngine(ids, **engine_options)
    return FakeBus(engine.ids, baudrate or engine.rover.motors.baudrate,
                   limits=motor_limits(engine.rover, engine.ids), engine=engine)
