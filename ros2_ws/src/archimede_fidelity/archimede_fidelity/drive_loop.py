"""The stack's drive path on simulated time, in one process: what the re-simulation and the blind
drive cases run.

Two ways to put commands into the simulated rover (`MODES`):
  bus     the live loop's path: each twist goes into the kinematics core (DriveController) as the
          kinematics node takes /cmd_vel (set-points at its rate and at once on a command), its
          wheel commands into the driver core (WheelDriver, its cycle at its rate), whose Dynamixel
          packets a FakeBus executes on its control tables (archimede_driver.inprocess: the
          protocol's bytes, no pty), the bus's goal registers into the simulated motors; the joint
          readings come back the same way and the kinematics core's odometry integrates them;
  motors  the recorded wheel commands straight into the motors' goal registers, at the moments
          the kinematics sent them: no kinematics, no driver cycle (their delays and timeouts
          left out); the registers the driver would have set otherwise (modes, limits, gains,
          profiles) are the driver's own, taken from the bus after the real driver configured it.
          The set-points are rounded as the registers hold them (position ticks, velocity units:
          four wheels on slightly different rounded rates fight each other, and their integrators
          show it in the currents), and the readings are the motors' present values rounded and
          converted as the driver reads them.
Ground truth and the IMU are what the simulator node publishes (plant.OdomFrame), sampled at its
rate. Clock: the loop's is the engine's (`engine.time`); the stack's is that plus `offset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from archimede_description import JOINT_NAMES, WHEELS
from archimede_fidelity.drive_log import Series
from archimede_sim.studies.scenarios import CONTROL_PERIOD

MODES = ("bus", "motors")
CHUNK_S = 2e-3  # s of simulated time between engine runs (as sim serve's runner steps it)
DRIVER_HZ, KINEMATICS_HZ, SAMPLE_HZ = 100.0, 50.0, 50.0  # the stack's defaults (stack.py, sim serve --rate)


class _Collector:
    def __init__(self) -> None:
        self.t: list[float] = []
        self.rows: list[dict[str, float]] = []

    def add(self, t: float, row: dict[str, float]) -> None:
        self.t.append(t)
        self.rows.append(row)

    def series(self) -> Series | None:
        if not self.rows:
            return None
        names = list(self.rows[0])
        return Series(
            np.asarray(self.t, float), {n: np.array([r[n] for r in self.rows], float) for n in names}
        )


@dataclass(frozen=True)
class Command:
    """One command at its stack time: a twist (kind "twist", mode -1 for /cmd_vel, else a driving
    mode as /drive_command carries it) or wheel set-points (kind "wheels", steer and rate per wheel)."""

    t: float
    kind: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class Pose2:
    """A planar pose with height: where the recording's odom frame has the rover at the start."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    yaw: float = 0.0


class DriveLoop:
    """Commands in, everything the stack would publish out (see the module docstring)."""

    def __init__(
        self,
        rover,
        engine,
        *,
        mode: str = "bus",
        offset: float = 0.0,
        kinematics_mode: int | None = None,
        odom_start: Pose2 = Pose2(),
        truth_start: Pose2 = Pose2(),
        driver_hz: float = DRIVER_HZ,
        kinematics_hz: float = KINEMATICS_HZ,
        sample_hz: float = SAMPLE_HZ,
        command_delay: float = 0.0,
    ):
        from archimede_driver.fakebus import FakeBus
        from archimede_driver.inprocess import opener
        from archimede_driver.motor_model import motor_limits
        from archimede_driver.parameters import driver_parameters
        from archimede_driver.wheel_driver import DriverConfig, WheelDriver
        from archimede_kinematics.controller import ControllerConfig, DriveController
        from archimede_kinematics.model import model_from_rover
        from archimede_kinematics.modes import Mode
        from archimede_kinematics.odometry import WheelOdometry
        from archimede_kinematics.parameters import KINEMATICS_PARAMETERS
        from archimede_sim.plant.engine import OdomFrame, motor_map

        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.rover, self.engine, self.mode, self.offset = rover, engine, mode, float(offset)
        self.limits = motor_limits(rover, engine.ids)  # each motor's model, in the engine's order
        self.bus = FakeBus(engine.ids, rover.motors.baudrate, limits=self.limits, engine=engine)
        defaults = driver_parameters(rover).defaults()
        self.driver = WheelDriver(
            rover,
            DriverConfig(
                port="in-process",
                baudrate=defaults["baudrate"],
                rate_hz=driver_hz,
                hardware_error_policy=defaults["hardware_error_policy"],
                fast_read=defaults["fast_sync_read"],
                margin=defaults["reply_margin"],
                command_timeout=defaults["command_timeout"],
            ),
            open_client=opener(self.bus, lambda: self.engine.time),
        )
        kin = KINEMATICS_PARAMETERS.defaults()
        self.model = model_from_rover(rover)
        self.controller = DriveController(
            self.model,
            Mode(kinematics_mode) if kinematics_mode is not None else Mode[kin["mode"]],
            ControllerConfig(
                cmd_timeout=kin["cmd_timeout"],
                hold_angle=kin["steer_hold_angle"],
                mode_change_speed=kin["mode_change_speed"],
                mode_change_ramp=kin["mode_change_ramp"],
                command_range=kin["command_range"],
            ),
        )
        self.odometry = WheelOdometry(self.model, kin["odom_velocity_std"])
        pose = self.odometry.pose
        pose.x, pose.y, pose.yaw = odom_start.x, odom_start.y, odom_start.yaw
        self.frame = OdomFrame(engine)
        self.truth_start = truth_start
        self.sim_index, self.direction, self.joint_offset = motor_map(rover, engine.ids)
        self.periods = {
            "driver": 1.0 / driver_hz,
            "kinematics": 1.0 / kinematics_hz,
            "sample": 1.0 / sample_hz,
        }
        self.command_delay = float(command_delay)  # the blind cases' concealed latency (kinematics -> driver)
        self._due = {k: engine.time for k in self.periods}
        self._delayed: list[tuple[float, tuple, tuple]] = []
        self._template = None
        self._bus_spoke = False  # the driver talked to the bus since the engine last ran through it
        self.refused = 0  # commands the kinematics or driver refused (as their nodes log and drop them)
        self.out = {
            k: _Collector() for k in ("joint_states", "wheel_commands", "odom", "ground_truth", "imu")
        }

    # -- clocks ------------------------------------------------------------------------------------
    @property
    def now(self) -> float:
        """The stack's clock [s]."""
        return self.engine.time + self.offset

    def _loop_time(self, stack_t: float) -> float:
        return stack_t - self.offset

    # -- the parts -----------------------------------------------------------------------------------
    def configure(self, hold: float = 0.3) -> None:
        """The driver finds and configures the motors (torque on, holding where they stand), then
        the loop idles `hold` seconds with the wheels still; in motors mode the registers it left
        become the template every recorded command is written into."""
        end = self.engine.time + hold
        while self.engine.time < end - 1e-9:
            self._cycle_driver(force=True)
            self._advance(self.engine.time + self.periods["driver"])
        if not self.driver.connected:
            raise RuntimeError(f"the driver could not configure the simulated motors: {self.driver.message}")
        if self.mode == "motors":
            self._template = self.bus.link.take_inputs(0)[1].copy()

    def _advance(self, until: float) -> None:
        """Run the engine to `until` in CHUNK_S steps, sampling ground truth and the IMU on the way."""
        while self.engine.time < until - 1e-9:
            # whole firmware periods only (the engine runs no less): an event between two periods
            # happens at the next one, as on the motors
            step_to = max(min(until, self.engine.time + CHUNK_S), self.engine.time + CONTROL_PERIOD)
            if self._bus_spoke:
                # what the driver wrote reaches the motors now (the bus's coupling); until it speaks
                # again nothing new can, and the engine runs on by itself (the bus refreshes its
                # present values when the next packet comes)
                self.bus.advance(step_to)
                self._bus_spoke = False
            else:
                self.engine.run(step_to)
            if self.engine.time + 1e-9 >= self._due["sample"]:
                period = self.periods["sample"]
                self._due["sample"] = max(self._due["sample"] + period, self.engine.time + 0.5 * period)
                self._sample_truth()

    def _cycle_driver(self, force: bool = False) -> None:
        if not force and self.engine.time + 1e-9 < self._due["driver"]:
            return
        period = self.periods["driver"]
        self._due["driver"] = max(self._due["driver"] + period, self.engine.time + 0.5 * period)
        if self.mode == "motors" and self._template is not None:
            self._read_motors()
            return
        sample = self.driver.step(self.engine.time)
        self._bus_spoke = True
        if sample is None or not any(sample.fresh):
            return
        stamp = (sample.stamp if math.isfinite(sample.stamp) else self.engine.time) + self.offset
        fresh = [k for k, ok in enumerate(sample.fresh) if ok]
        row = {}
        for k in fresh:
            row[f"{sample.names[k]}.position"] = sample.position[k]
            row[f"{sample.names[k]}.velocity"] = sample.velocity[k]
            row[f"{sample.names[k]}.effort"] = sample.effort[k]
        self._joint_reading(stamp, row)

    def _read_motors(self) -> None:
        """The motors' present values as the driver reads them: register units, then SI at the joint."""
        from archimede_driver import units

        out = self.engine.outputs()
        row = {}
        for i, k in enumerate(self.sim_index):
            name = JOINT_NAMES[k]
            d = self.direction[i]
            home = round(d * self.joint_offset[i] / units.RAD_PER_TICK)  # the homing offset the driver wrote
            ticks = round(out["position"][i] / units.RAD_PER_TICK) + home
            row[f"{name}.position"] = d * ticks * units.RAD_PER_TICK
            row[f"{name}.velocity"] = (
                d * round(out["velocity"][i] / units.RAD_S_PER_VELOCITY_UNIT) * units.RAD_S_PER_VELOCITY_UNIT
            )
            row[f"{name}.effort"] = (
                d
                * round(out["current"][i] / units.AMP_PER_CURRENT_UNIT)
                * units.AMP_PER_CURRENT_UNIT
                * self.limits[i].torque_per_amp
            )
        self._joint_reading(self.now, row)

    def _joint_reading(self, stamp: float, row: dict[str, float]) -> None:
        self.out["joint_states"].add(stamp, row)
        try:
            steer = [row[f"steer_{w}.position"] for w in WHEELS]
            rate = [row[f"wheel_{w}.velocity"] for w in WHEELS]
            travel = [row[f"wheel_{w}.position"] for w in WHEELS]
        except KeyError:
            return  # a reading without every wheel: the kinematics integrates only complete ones
        fit = self.odometry.update(steer, rate, stamp, travel)
        p = self.odometry.pose
        self.out["odom"].add(
            stamp,
            {"x": p.x, "y": p.y, "yaw": p.yaw, "vx": fit.twist.vx, "vy": fit.twist.vy, "wz": fit.twist.wz},
        )

    def _tick_kinematics(self) -> None:
        from archimede_kinematics.controller import CommandError

        out = self.controller.tick(self.engine.time)
        self.out["wheel_commands"].add(
            self.now,
            {
                **{f"steer_{w}": out.steer[k] for k, w in enumerate(WHEELS)},
                **{f"rate_{w}": out.rate[k] for k, w in enumerate(WHEELS)},
            },
        )
        if self.command_delay > 0.0:
            self._delayed.append((self.engine.time + self.command_delay, out.steer, out.rate))
            return
        try:
            self.driver.set_command(out.steer, out.rate, self.engine.time)
        except CommandError:
            self.refused += 1

    def _deliver_delayed(self) -> None:
        from archimede_driver.wheel_driver import CommandError

        while self._delayed and self._delayed[0][0] <= self.engine.time + 1e-9:
            _, steer, rate = self._delayed.pop(0)
            try:
                self.driver.set_command(steer, rate, self.engine.time)
            except CommandError:
                self.refused += 1

    def _command(self, cmd: Command) -> None:
        from archimede_kinematics.controller import CommandError
        from archimede_kinematics.model import Twist

        if cmd.kind == "wheels":
            if self.mode == "bus":
                raise ValueError("wheel commands go into the motors only in motors mode")
            self._load_wheels(cmd.values[:4], cmd.values[4:])
            return
        vx, vy, wz, mode = cmd.values
        try:
            if mode < 0:
                self.controller.command(Twist(vx, vy, wz), self.engine.time)
            else:
                self.controller.drive_command(int(mode), Twist(vx, vy, wz), self.engine.time)
        except CommandError:
            self.refused += 1
        self._tick_kinematics()  # the node reacts at once; its timer keeps the fixed rate

    def _load_wheels(self, steer, rate) -> None:
        """Recorded set-points into the goal registers as the driver writes them (ticks with the
        homing offset, velocity units) and the bus reads them (shaft = direction * (joint - offset))."""
        from archimede_driver import units

        inputs = self._template.copy()
        for i, k in enumerate(self.sim_index):
            d = self.direction[i]
            if k < 4:
                home = round(d * self.joint_offset[i] / units.RAD_PER_TICK)
                inputs["goal_position"][i] = (
                    round(d * steer[k] / units.RAD_PER_TICK) - home
                ) * units.RAD_PER_TICK
            else:
                inputs["goal_velocity"][i] = (
                    round(d * rate[k - 4] / units.RAD_S_PER_VELOCITY_UNIT) * units.RAD_S_PER_VELOCITY_UNIT
                )
        self.engine.load(inputs)

    def _sample_truth(self) -> None:
        gt = self.engine.ground_truth
        local = self.frame.base_link(gt)
        s = self.truth_start
        c, si = math.cos(s.yaw), math.sin(s.yaw)
        lx, ly, lz = local.position
        yaw_local = gt.yaw - self.frame.yaw0
        t = gt.time + self.offset
        v, w = local.linear_velocity, local.angular_velocity
        self.out["ground_truth"].add(
            t,
            {
                "x": s.x + c * lx - si * ly,
                "y": s.y + si * lx + c * ly,
                "z": s.z + lz,
                "yaw": math.remainder(s.yaw + yaw_local, 2 * math.pi),
                "pitch": gt.pitch,
                "roll": gt.roll,
                "vx": v[0],
                "vy": v[1],
                "wz": w[2],
            },
        )
        f = self.frame.specific_force(gt)
        self.out["imu"].add(
            t,
            {
                "roll": gt.roll,
                "pitch": gt.pitch,
                "wx": w[0],
                "wy": w[1],
                "wz": w[2],
                "ax": f[0],
                "ay": f[1],
                "az": f[2],
            },
        )

    # -- the run -------------------------------------------------------------------------------------------
    def run(self, commands: list[Command], until: float) -> dict[str, Series | None]:
        """Every command at its stack time, the loop's timers between them, up to stack time `until`."""
        pending = sorted(commands, key=lambda c: c.t)
        k = 0
        end = self._loop_time(until)
        while self.engine.time < end - 1e-9:
            while k < len(pending) and self._loop_time(pending[k].t) <= self.engine.time + 1e-9:
                self._command(pending[k])
                k += 1
            if self.mode == "bus":
                if self.engine.time + 1e-9 >= self._due["kinematics"]:
                    period = self.periods["kinematics"]
                    self._due["kinematics"] = max(
                        self._due["kinematics"] + period, self.engine.time + 0.5 * period
                    )
                    self._tick_kinematics()
                self._deliver_delayed()
            self._cycle_driver()
            nxt = min(
                [self._due["driver"], end]
                + ([self._loop_time(pending[k].t)] if k < len(pending) else [])
                + ([self._due["kinematics"]] if self.mode == "bus" else [])
                + ([self._delayed[0][0]] if self._delayed else [])
            )
            self._advance(max(nxt, self.engine.time + 1e-6))
        return {k: c.series() for k, c in self.out.items()}
