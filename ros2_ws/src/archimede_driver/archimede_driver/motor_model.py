"""An X-series motor (XM430-W350, XM540-W270) as a torque source: its firmware's loops, its DC motor,
and a small plant.

Shared by the fake bus (which integrates `MotorPlant`) and the simulator (which integrates the
rover's joints itself and only asks `MotorBank.torque` what the motors push with). Everything is
SI at the output shaft; the firmware's register units appear only where its documented gains are
converted (ROBOTIS e-manual: K_P P = P(TBL)/128, K_P I = I(TBL)/65536, K_P D = D(TBL)/16,
K_V P = P(TBL)/128, K_V I = I(TBL)/65536; errors in ticks or 0.229 rpm units, output in PWM units
where 885 is full duty).

Each motor has its own model's envelope (`MotorLimits`; steer and drive motors may differ). The
motor is a DC motor behind a gearbox (353.5:1 in the XM430-W350) driven by PWM from the supply: at duty d the
output torque is stall_torque * (d - w / no_load_speed), which is the torque-speed line scaled by
the voltage, so |tau| <= stall_torque * (1 - |w| / no_load_speed) whenever it motors. Current is
proportional to torque (stall current at stall torque) and is clipped at the current limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from archimede_driver.units import (
    AMP_PER_CURRENT_UNIT,
    DUTY_PER_PWM_UNIT,
    RAD_PER_TICK,
    RAD_S_PER_VELOCITY_UNIT,
)

# The firmware's gains fold its sampling period into the I gain; 1 ms is assumed (not published).
CONTROL_PERIOD = 1e-3

# Control-table default gains (RAM 76..90), table units.
DEFAULT_VELOCITY_I_GAIN = 1920
DEFAULT_VELOCITY_P_GAIN = 100
DEFAULT_POSITION_D_GAIN = 0
DEFAULT_POSITION_I_GAIN = 0
DEFAULT_POSITION_P_GAIN = 800
DEFAULT_FEEDFORWARD_1ST_GAIN = 0
DEFAULT_FEEDFORWARD_2ND_GAIN = 0


def _clip(x: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """x limited to [-bound, bound]; cheaper than np.clip on the small arrays used here."""
    return np.minimum(np.maximum(x, -bound), bound)


class OperatingMode(IntEnum):
    CURRENT = 0
    VELOCITY = 1
    POSITION = 3
    EXTENDED_POSITION = 4
    CURRENT_BASED_POSITION = 5
    PWM = 16


_MODE_CURRENT, _MODE_VELOCITY, _MODE_PWM = 0, 1, 16  # plain ints: enum lookups cost in the hot loop
_MODE_POSITION, _MODE_EXTENDED_POSITION, _MODE_CURRENT_BASED_POSITION = 3, 4, 5


@dataclass(frozen=True)
class MotorLimits:
    """The motor's electromechanical envelope at the supply voltage, SI at the output shaft."""

    no_load_speed: float  # rad/s at supply voltage
    stall_torque: float  # N m
    stall_current: float  # A at stall torque
    supply_voltage: float  # V
    model: str  # the model's name: its control table is control_table.table(model)

    def __post_init__(self) -> None:
        for name in ("no_load_speed", "stall_torque", "stall_current", "supply_voltage"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"MotorLimits.{name} must be a positive finite number, got {value!r}")

    @classmethod
    def from_rover(cls, rover, role: str) -> MotorLimits:
        """The envelope of the `role` ("steer" or "drive") motors of the description."""
        m = rover.motors.model(role)
        return cls(
            no_load_speed=float(m.no_load_speed),
            stall_torque=float(m.stall_torque),
            stall_current=float(m.stall_current),
            supply_voltage=float(rover.motors.supply_voltage),
            model=rover.motors.model_name(role),
        )

    @property
    def torque_per_amp(self) -> float:
        return self.stall_torque / self.stall_current



def motor_limits(rover, ids=None) -> tuple[MotorLimits, ...]:
    """Each motor's envelope, for `ids` (default: the description's, steer motors then drive motors):
    its role's model. An ID the description does not give a role raises ValueError."""
    motors = rover.motors
    roles = {w.steer_id: "steer" for w in motors.wheels.values()}
    roles.update({w.drive_id: "drive" for w in motors.wheels.values()})
    ids = motors.ids() if ids is None else tuple(ids)
    unknown = [i for i in ids if i not in roles]
    if unknown:
        raise ValueError(f"motor ids {unknown} have no role in the rover description "
                         f"(it has {sorted(roles)})")
    by_role = {role: MotorLimits.from_rover(rover, role) for role in ("steer", "drive")}
    return tuple(by_role[roles[i]] for i in ids)


def per_motor(limits: MotorLimits | tuple[MotorLimits, ...], n: int) -> tuple[MotorLimits, ...]:
    """`limits` for each of n motors: one envelope for all, or one each."""
    if isinstance(limits, MotorLimits):
        return (limits,) * n
    limits = tuple(limits)
    if len(limits) != n or not all(isinstance(v, MotorLimits) for v in limits):
        raise ValueError(f"need one MotorLimits or {n} of them, got {len(limits)}")
    return limits


class MotorBank:
    """N X-series controllers, vectorised: goal registers in, output-shaft torque out; each motor
    with its own model's envelope (one MotorLimits for all, or one each).

    Attributes are numpy arrays of shape (N,) that callers write directly (the fake bus writes
    them from the control table). Gains are in control-table units, as the firmware holds them;
    everything else is SI. A zero profile velocity or acceleration means unlimited, as in the
    firmware. After each `torque` call, `current` [A], `duty` [-1, 1], `position_trajectory` [rad]
    and `velocity_trajectory` [rad/s] hold what the firmware would report, and `torque_cap` [N m]
    the current limit as a torque (0 when off): a simulator holding `duty` over the period applies
    clip(stall_torque * (duty - w / no_load_speed), torque_cap) at each instant's speed w.
    """

    def __init__(self, limits: MotorLimits | tuple[MotorLimits, ...], n: int):
        if n < 1:
            raise ValueError(f"MotorBank needs at least one motor, got n={n}")
        self.limits = per_motor(limits, n)
        self.n = n
        # Each motor's model: its DC motor's line (arrays, so mixed models cost nothing in the loop).
        self.stall_torque = np.array([v.stall_torque for v in self.limits])
        self.stall_current = np.array([v.stall_current for v in self.limits])
        self.no_load_speed = np.array([v.no_load_speed for v in self.limits])
        self.torque_per_amp = self.stall_torque / self.stall_current
        from archimede_driver.control_table import table

        factory_current_limit = np.array([table(v.model).reg("current_limit").default for v in self.limits])
        self.mode = np.full(n, int(OperatingMode.POSITION), dtype=np.int64)
        self.torque_enabled = np.zeros(n, dtype=bool)
        self.goal_position = np.zeros(n)
        self.goal_velocity = np.zeros(n)
        self.goal_current = self.stall_current.copy()  # A; caps torque in current modes
        self.goal_duty = np.ones(n)  # Goal PWM as a fraction of full duty; caps every mode
        self.current_limit = factory_current_limit * AMP_PER_CURRENT_UNIT  # A (each table's default)
        self.velocity_limit = self.no_load_speed.copy()  # rad/s
        self.profile_velocity = np.zeros(n)
        self.profile_acceleration = np.zeros(n)
        self.position_p_gain = np.full(n, float(DEFAULT_POSITION_P_GAIN))
        self.position_i_gain = np.full(n, float(DEFAULT_POSITION_I_GAIN))
        self.position_d_gain = np.full(n, float(DEFAULT_POSITION_D_GAIN))
        self.velocity_p_gain = np.full(n, float(DEFAULT_VELOCITY_P_GAIN))
        self.velocity_i_gain = np.full(n, float(DEFAULT_VELOCITY_I_GAIN))
        self.feedforward_1st_gain = np.full(n, float(DEFAULT_FEEDFORWARD_1ST_GAIN))
        self.feedforward_2nd_gain = np.full(n, float(DEFAULT_FEEDFORWARD_2ND_GAIN))
        # Controller state.
        self.position_trajectory = np.zeros(n)
        self.velocity_trajectory = np.zeros(n)
        self._accel_trajectory = np.zeros(n)
        self._integral = np.zeros(n)  # integral of the error in PWM units (gain applied)
        self._was_active = np.zeros(n, dtype=bool)
        self._last_mode = self.mode.copy()
        self.current = np.zeros(n)
        self.duty = np.zeros(n)
        self.torque_cap = np.zeros(n)

    def reset_controller(self, index) -> None:
        """Forget integrators and profile state (torque off or mode change, as the firmware does)."""
        self._integral[index] = 0.0
        self._was_active[index] = False

    def torque(self, position: np.ndarray, velocity: np.ndarray, dt: float) -> np.ndarray:
        """Output-shaft torque [N m] each motor applies over the next dt, given measured output
        position [rad] and velocity [rad/s]; advances controller state (integrators, profile) by dt.
        Zero when torque is disabled. Limited by the DC motor's torque-speed line
        (|tau| <= stall_torque * (1 - |w|/no_load_speed) when motoring) and by the current limit."""
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        position = np.asarray(position, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        if position.shape != (self.n,) or velocity.shape != (self.n,):
            raise ValueError(f"position and velocity must have shape ({self.n},)")
        active = self.torque_enabled.astype(bool)
        changed = self.mode != self._last_mode
        self._last_mode = self.mode.copy()
        fresh = active & (~self._was_active | changed)
        # A controller starting up takes the shaft's present state as its trajectory's origin.
        self.position_trajectory[fresh] = position[fresh]
        self.velocity_trajectory[fresh] = velocity[fresh]
        self._integral[fresh] = 0.0
        self._was_active = active.copy()

        mode = self.mode
        is_pos = (mode == _MODE_POSITION) | (mode == _MODE_EXTENDED_POSITION)
        is_pos |= mode == _MODE_CURRENT_BASED_POSITION
        is_vel = mode == _MODE_VELOCITY
        self._advance_profile(is_pos, is_vel, dt)

        duty = np.zeros(self.n)
        # Position PID on ticks, plus feedforward of the profile's velocity and acceleration.
        e_ticks = (self.position_trajectory - position) / RAD_PER_TICK
        de_ticks = (self.velocity_trajectory - velocity) / RAD_PER_TICK * CONTROL_PERIOD
        self._integral = np.where(
            is_pos & active,
            self._integral + self.position_i_gain / 65536.0 * e_ticks * (dt / CONTROL_PERIOD),
            self._integral,
        )
        v_traj_units = self.velocity_trajectory / RAD_S_PER_VELOCITY_UNIT
        pos_pwm = (
            self.position_p_gain / 128.0 * e_ticks
            + self._integral
            + self.position_d_gain / 16.0 * de_ticks
            + self.feedforward_1st_gain / 4.0 * v_traj_units * CONTROL_PERIOD
            + self.feedforward_2nd_gain
            / 4.0
            * self._accel_trajectory
            / RAD_S_PER_VELOCITY_UNIT
            * CONTROL_PERIOD**2
        )
        # Velocity PI on 0.229 rpm units.
        e_vel = (self.velocity_trajectory - velocity) / RAD_S_PER_VELOCITY_UNIT
        self._integral = np.where(
            is_vel & active,
            self._integral + self.velocity_i_gain / 65536.0 * e_vel * (dt / CONTROL_PERIOD),
            self._integral,
        )
        vel_pwm = self.velocity_p_gain / 128.0 * e_vel + self._integral
        duty = np.where(is_pos, pos_pwm * DUTY_PER_PWM_UNIT, duty)
        duty = np.where(is_vel, vel_pwm * DUTY_PER_PWM_UNIT, duty)
        # Current mode: the duty that would make the goal current at the present speed.
        current_duty = self.goal_current / self.stall_current + velocity / self.no_load_speed
        duty = np.where(mode == _MODE_CURRENT, current_duty, duty)
        duty = np.where(mode == _MODE_PWM, self.goal_duty, duty)

        cap = np.minimum(np.abs(self.goal_duty), 1.0)
        saturated = np.abs(duty) > cap
        duty = _clip(duty, cap)
        # Anti-windup: an integrator stops growing while its output saturates.
        self._integral = np.where(
            saturated,
            _clip(self._integral, cap / DUTY_PER_PWM_UNIT),
            self._integral,
        )
        current_modes = (mode == _MODE_CURRENT) | (mode == _MODE_CURRENT_BASED_POSITION)
        amp_cap = np.where(
            current_modes, np.minimum(self.current_limit, np.abs(self.goal_current)), self.current_limit
        )
        tau_cap = amp_cap * self.torque_per_amp
        tau = self.shaft_torque(duty, velocity, tau_cap)
        tau = np.where(active, tau, 0.0)
        self.duty = np.where(active, duty, 0.0)
        self.torque_cap = np.where(active, tau_cap, 0.0)
        self.current = tau / self.torque_per_amp
        return tau

    def shaft_torque(self, duty, velocity, cap):
        """Each motor's DC torque-speed line at PWM `duty` and shaft `velocity` [rad/s], limited to
        +-`cap` [N m]: what the firmware's duty gives at any instant (the simulator evaluates it
        continuously, MotorBank once per step)."""
        return _clip(self.stall_torque * (duty - velocity / self.no_load_speed), cap)

    def _advance_profile(self, is_pos: np.ndarray, is_vel: np.ndarray, dt: float) -> None:
        """The firmware's velocity-based profile: trapezoid to the goal, or a ramp to the goal speed."""
        v_max = np.where(self.profile_velocity > 0.0, self.profile_velocity, np.inf)
        v_max = np.minimum(v_max, self.velocity_limit)
        a_max = np.where(self.profile_acceleration > 0.0, self.profile_acceleration, np.inf)
        v_prev = self.velocity_trajectory.copy()

        # Position modes: approach the goal at v_max, braking at a_max so as to stop on it.
        unlimited = self.profile_velocity <= 0.0
        err = self.goal_position - self.position_trajectory
        # Fastest speed from which steps of a_max * dt still stop on the goal (discrete braking).
        a_dt = np.where(np.isfinite(a_max), a_max, 0.0) * dt
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.sqrt(0.25 + 2.0 * np.abs(err) / (a_dt * dt)) - 0.5
            braking = np.where(np.isfinite(a_max) & (a_dt > 0.0), k * a_dt, np.inf)
        v_want = np.sign(err) * np.minimum(np.minimum(v_max, braking), np.abs(err) / dt)
        v_new = v_prev + _clip(v_want - v_prev, a_max * dt)
        p_new = self.position_trajectory + v_new * dt
        # Never overshoot the goal through integration error.
        overshoot = np.sign(self.goal_position - p_new) == -np.sign(err)
        p_new = np.where(overshoot | (err == 0.0), self.goal_position, p_new)
        v_new = np.where(overshoot | (err == 0.0), 0.0, v_new)
        p_new = np.where(unlimited, self.goal_position, p_new)
        v_new = np.where(unlimited, 0.0, v_new)

        # Velocity mode: ramp towards the goal velocity at a_max.
        goal_v = _clip(self.goal_velocity, self.velocity_limit)
        v_vel = v_prev + _clip(goal_v - v_prev, a_max * dt)

        self.position_trajectory = np.where(is_pos, p_new, self.position_trajectory)
        self.velocity_trajectory = np.where(is_pos, v_new, np.where(is_vel, v_vel, 0.0))
        self._accel_trajectory = (self.velocity_trajectory - v_prev) / dt


@dataclass
class PlantParameters:
    """Output-shaft figures of an unloaded XM430-W350 (estimates: ROBOTIS publishes none).

    Reflected inertia is the rotor's (about 1e-7 kg m^2) times the 353.5^2 gear ratio squared,
    giving a mechanical time constant of about 15 ms against the torque-speed line's slope.
    """

    inertia: float = 0.012  # kg m^2 at the output shaft
    viscous: float = 0.02  # N m s/rad
    coulomb: float = 0.05  # N m


class MotorPlant:
    """What the fake bus integrates when no simulator moves the shafts.

    The seam: any object with `position`, `velocity` (arrays (N,), rad and rad/s) and
    `step(dt, torque) -> (position, velocity)` can replace it; the simulator's adapter takes the
    torques and returns its joint states instead.
    """

    MAX_SUBSTEP = 2e-3

    def __init__(self, n: int, parameters: PlantParameters | None = None, position=None):
        self.parameters = parameters or PlantParameters()
        self.position = np.zeros(n) if position is None else np.array(position, dtype=float)
        self.velocity = np.zeros(n)
        self.load_torque = np.zeros(n)  # N m an external load applies (tests, benches)

    def step(self, dt: float, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance by dt under constant motor torque [N m]; returns (position, velocity) copies."""
        if not dt > 0.0:
            raise ValueError(f"dt must be positive, got {dt!r}")
        p = self.parameters
        torque = np.asarray(torque, dtype=float)
        n_sub = max(1, int(np.ceil(dt / self.MAX_SUBSTEP)))
        h = dt / n_sub
        for _ in range(n_sub):
            drive = torque + self.load_torque - p.viscous * self.velocity
            moving = np.abs(self.velocity) > 1e-9
            friction = np.where(
                moving, -np.sign(self.velocity) * p.coulomb, -np.clip(drive, -p.coulomb, p.coulomb)
            )
            v_new = self.velocity + (drive + friction) / p.inertia * h
            # Coulomb friction stops the shaft rather than reversing it.
            stopped = moving & (np.sign(v_new) != np.sign(self.velocity))
            stopped &= np.abs(drive) <= p.coulomb
            v_new = np.where(stopped, 0.0, v_new)
            self.position = self.position + 0.5 * (self.velocity + v_new) * h
            self.velocity = v_new
        return self.position.copy(), self.velocity.copy()
