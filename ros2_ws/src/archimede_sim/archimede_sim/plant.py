"""The simulated rover as the fake bus's plant: the eight motor shafts are the model's joints.

`FakeBus` runs the XM430 firmware loops (`MotorBank`) and asks a plant to move the shafts
(`position`, `velocity`, `step(dt, torque)`). `SimPlant` answers with the 23-DOF model instead of
the free-shaft `MotorPlant`, so the driver's serial bytes steer and drive the simulated rover.

Why the plant reads the bank rather than the torque it is handed: the simulator holds each
motor's PWM duty over a control period and lets the DC motor's back-EMF act continuously
(`Model.set_motor_drive`); holding the sampled torque instead pumps a limit cycle into the
stiff wheel and leg joints. So `attach(bank)` must be called with the bus's `MotorBank`
(`sim_bus` does it) and the torque argument only cross-checks that the bank is the one in use.

Conventions, as the driver applies them (`archimede_driver.wheel_driver`): the driver reads a
joint as direction * (shaft + homing) and writes homing = direction * offset, so
joint = direction * shaft + offset, i.e. shaft = direction * (joint - offset). A motor's duty
therefore changes sign with its direction; its torque cap does not. No rclpy here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from archimede_description import WHEELS
from archimede_description.names import steer_joint
from archimede_sim.derive import COORDINATES
from archimede_sim.friction import makkar_gammas
from archimede_sim.integrators import DEFAULT_INTEGRATOR, Stepper
from archimede_sim.model import NDOF, Model
from archimede_sim.scenarios import CONTROL_PERIOD, rest_state, simulate
from archimede_sim.terrain import Terrain

STEER_Q = COORDINATES.index(steer_joint(WHEELS[0]))  # steer fl..rr, then wheel fl..rr, as the motors
MOTOR_Q = slice(STEER_Q, STEER_Q + 8)
MOTOR_U = slice(NDOF + STEER_Q, NDOF + STEER_Q + 8)
SETTLE_S = 0.3  # s on the ground, motors holding, before the bus takes over
MAX_BURST_S = 0.1  # s of wall time the plant may spend beyond real time before it skips steps
# A step's wall time counts at most this many times its dt: a longer one is the OS or another thread
# holding the CPU, which catching up at the sim's speed repairs, not a model slower than real time.
MAX_COUNTED_STALL = 10.0
TORQUE_CHECK_TOL = 1e-6  # N m: the handed torque against the bank's duty law


@dataclass(frozen=True)
class GroundTruth:
    """The chassis as the simulator has it, SI, in the sim's world frame (REP 103 axes, z up).

    position is G, the chassis centre of mass; quaternion (x, y, z, w) from the Z-Y-X yaw,
    pitch, roll; linear and angular velocity in body axes; acceleration is the world-frame mean
    acceleration of G over the last step."""

    time: float
    wall_time: float  # s, time.time() when the bus brought the state up to date: its ROS stamp
    position: tuple[float, float, float]
    yaw: float
    pitch: float
    roll: float
    quaternion: tuple[float, float, float, float]
    linear_velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    joint_position: tuple[float, ...]  # steer fl..rr, wheel fl..rr [rad]
    joint_velocity: tuple[float, ...]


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


class SimPlant:
    """The FakeBus plant seam backed by the 23-DOF model on a terrain.

    position / velocity: the shafts in the bus's motor order [rad, rad/s], refreshed by each step
    (the bus may write them, as it does for a reboot or a multi-turn clear, but the simulated
    joints decide). Diagnostics: `sim_time`, `skipped_s` (bus time the plant did not simulate
    because it ran behind real time), `torque_mismatches`, `wall_stepping_s`, `cpu_stepping_s`.
    """

    def __init__(self, ids: Iterable[int], *, rover=None, terrain: Terrain | None = None,
                 start_xy: tuple[float, float] = (0.0, 0.0), integrator: str = DEFAULT_INTEGRATOR,
                 settle: float = SETTLE_S, clock=time.perf_counter):
        if rover is None:
            from archimede_description import load_rover

            rover = load_rover()
        self.rover = rover
        self.ids = list(ids)
        self.sim_index, self.direction, self.offset = motor_map(rover, self.ids)
        terrain = terrain if terrain is not None else Terrain.flat()
        x0, y0 = (float(v) for v in start_xy)
        if not (math.isfinite(x0) and math.isfinite(y0)):
            raise ValueError(f"start position must be finite, got {start_xy!r}")
        self.model = Model(rover, terrain, gammas=tuple(float(g) for g in makkar_gammas(rover.friction)))
        x = rest_state(self.model, x0)
        x[1] = y0
        x[2] += self._clearance(x)
        if settle > 0.0:
            x = simulate(self.model, x, settle, integrator=integrator).states[-1].copy()
        self.x = x
        self.stepper = Stepper(self.model, integrator)
        self.sim_time = 0.0
        self.skipped_s = 0.0
        self.torque_mismatches = 0
        self.wall_stepping_s = 0.0
        self.cpu_stepping_s = 0.0  # this thread's CPU time in those steps (excludes waits for the GIL)
        self._clock = clock
        self._debt = 0.0  # wall s spent stepping minus sim s stepped, floored at -MAX_BURST_S
        self._bank = None
        self._last_u = x[NDOF:NDOF + 3].copy()
        self._accel = np.zeros(3)
        self.position = np.zeros(len(self.ids))
        self.velocity = np.zeros(len(self.ids))
        self._sync_shafts()
        self._snapshot = (self.sim_time, self.x.copy(), self._accel.copy(), time.time())

    def _clearance(self, x: np.ndarray) -> float:
        """How far to lower (or raise) the rover so its wheel touching the terrain highest just
        touches it: on a slope no wheel starts inside the ground, the others drop while settling."""
        centres = self.model.wheel_kinematics(x)[:, 0:3]
        bottoms = centres[:, 2] - self.rover.geometry.wheel_radius
        ground = np.asarray(self.model.terrain.height(centres[:, 0], centres[:, 1]), dtype=float)
        return float(np.max(ground - bottoms)) + 1e-4

    def attach(self, bank) -> None:
        """Take duty and torque cap from this MotorBank (the bus's) at every step."""
        if bank.n != len(self.ids):
            raise ValueError(f"the bank has {bank.n} motors, the plant {len(self.ids)}")
        self._bank = bank

    @property
    def ground_truth(self) -> GroundTruth:
        """The latest state, safe to read from another thread: built on reading from a snapshot the
        stepping thread replaces whole after each step (steps outnumber readers ten to one)."""
        return self._ground_truth(self._snapshot)

    def sim_drive(self) -> tuple[np.ndarray, np.ndarray]:
        """The bank's duty and torque cap in the sim's motor order and joint directions; motors the
        bus does not have are off."""
        duty, cap = np.zeros(8), np.zeros(8)
        duty[self.sim_index] = self.direction * self._bank.duty
        cap[self.sim_index] = self._bank.torque_cap
        return duty, cap

    def step(self, dt: float, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance the rover by exactly dt under the bank's held duty; returns shaft (position,
        velocity) copies. If stepping has cost more wall time than it simulated (beyond a short
        burst), the step is skipped and counted in `skipped_s` rather than holding up the bus."""
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        if self._bank is None:
            raise RuntimeError("SimPlant.step before attach(bank): the plant needs the bus's MotorBank")
        torque = np.asarray(torque, dtype=float)
        if torque.shape != self.position.shape:
            raise ValueError(f"torque must have shape {self.position.shape}, got {torque.shape}")
        if self._debt > MAX_BURST_S:
            self.skipped_s += dt
            self._debt -= dt
            return self.position.copy(), self.velocity.copy()
        self._cross_check(torque)
        duty, cap = self.sim_drive()
        self.model.set_motor_drive(duty, cap)
        n = max(1, math.ceil(dt / CONTROL_PERIOD - 1e-9))
        h = dt / n
        start, cpu_start = self._clock(), time.thread_time()
        t = self.sim_time
        for k in range(n):
            t1 = self.sim_time + (k + 1) * h
            self.stepper.advance(self.x, t, t1)
            t = t1
        if not np.all(np.isfinite(self.x)):
            raise FloatingPointError(f"the simulated rover's state became non-finite at t={t:.4f} s")
        wall = self._clock() - start
        self.wall_stepping_s += wall
        self.cpu_stepping_s += time.thread_time() - cpu_start
        self._debt = max(self._debt + min(wall, MAX_COUNTED_STALL * dt) - dt, -MAX_BURST_S)
        self.sim_time = t
        u = self.x[NDOF:NDOF + 3]
        self._accel = (u - self._last_u) / dt
        self._last_u = u.copy()
        self._sync_shafts()
        self._snapshot = (t, self.x.copy(), self._accel.copy(), time.time())
        return self.position.copy(), self.velocity.copy()

    def _cross_check(self, torque: np.ndarray) -> None:
        """The torque the bus computed must be the bank's duty law at our shaft speed."""
        expected = self._bank.limits.shaft_torque(self._bank.duty, self.velocity, self._bank.torque_cap)
        if np.any(np.abs(expected - torque) > TORQUE_CHECK_TOL):
            self.torque_mismatches += 1

    def _sync_shafts(self) -> None:
        joints = self.x[MOTOR_Q][self.sim_index]
        rates = self.x[MOTOR_U][self.sim_index]
        self.position[:] = self.direction * (joints - self.offset)
        self.velocity[:] = self.direction * rates

    @staticmethod
    def _ground_truth(snapshot) -> GroundTruth:
        t, x, accel, wall = snapshot
        yaw, pitch, roll = (float(v) for v in x[3:6])
        body_v = rotation_zyx(yaw, pitch, roll).T @ x[NDOF:NDOF + 3]
        return GroundTruth(
            time=t, wall_time=wall, position=tuple(float(v) for v in x[0:3]), yaw=yaw, pitch=pitch, roll=roll,
            quaternion=quaternion_zyx(yaw, pitch, roll), linear_velocity=tuple(float(v) for v in body_v),
            angular_velocity=tuple(float(v) for v in x[NDOF + 3:NDOF + 6]),
            acceleration=tuple(float(v) for v in accel),
            joint_position=tuple(float(v) for v in x[MOTOR_Q]),
            joint_velocity=tuple(float(v) for v in x[MOTOR_U]))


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

    def __init__(self, plant: SimPlant):
        gt = plant.ground_truth
        wheels = plant.model.wheel_kinematics(plant.x)
        contact = wheels[:, 0:3].mean(axis=0) - np.array([0.0, 0.0, plant.rover.geometry.wheel_radius])
        r0 = rotation_zyx(gt.yaw, gt.pitch, gt.roll)
        self.offset = r0.T @ (contact - np.array(gt.position))  # G -> base_link origin, chassis axes
        self.origin = r0 @ self.offset + np.array(gt.position)
        self.yaw0 = gt.yaw
        self.gravity = float(plant.rover.ground.gravity)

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


def sim_bus(ids: Iterable[int] = range(1, 9), baudrate: int | None = None, start_time: float | None = None,
            **plant_options):
    """A FakeBus whose motors move the simulated rover: the plant built, the bus built on it with
    its firmware loops updated every control period (as the offline runs do), the bus's MotorBank
    attached. Returns the bus (its plant is `bus.plant`)."""
    from archimede_driver.fakebus import FakeBus
    from archimede_driver.motor_model import MotorLimits

    plant = SimPlant(ids, **plant_options)
    bus = FakeBus(plant.ids, baudrate or plant.rover.motors.baudrate,
                  limits=MotorLimits.from_rover(plant.rover), plant=plant, start_time=start_time,
                  physics_step=CONTROL_PERIOD)
    plant.attach(bus.bank)
    return bus
