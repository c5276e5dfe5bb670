"""The paper's test cases as runners: the drop test (Table 2) and the obstacle run (case 2).

Each run steps the compiled model one control period at a time: the driver's motor model
(`archimede_driver.motor_model.MotorBank`, the same as the fake motors) turns the measured joint
states into a PWM duty once per period, which the integrator holds over that period while the
motor's torque-speed line (back-EMF) acts continuously, as in the real DC motor.
Steer motors hold 0 in position mode; drive motors run in velocity mode (0 for drops, the wheel rate
of the commanded speed for the obstacle run).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from archimede_sim.model.integrators import COMPILED_LOOP, DEFAULT_INTEGRATOR, Stepper, tolerances
from archimede_sim.model.runtime import NDOF, NX, STATE_NAMES, Model, compiled_motors

CONTROL_PERIOD = 1e-3  # s: the XM430 firmware loop order; torques are held over it

# Table 2: G height [m], pitch chi and roll psi [rad] in the paper's (authors') convention, where chi
# turns about the rover's right-pointing axis (nose up for chi > 0). In REP 103 (pitch about the
# left axis, nose down positive) that is pitch = -chi; roll is about the forward axis in both.
DROP_ATTITUDES = {
    "horizontal": (0.281, 0.039, 0.0042),  # not-rover-data: Table 2 initial conditions
    "skewed": (0.299, 0.116, -0.0809),
}
# The authors' drop script (their public simulator, drop_test_simple_model_interactive.py): ground
# friction off, module damping 0.01 (tau_1) and 0.005 (tau_2) N m s/rad, initial bogie angle.
AUTHORS_JOINT_DAMPING = (0.01, 0.005)
AUTHORS_BOGIE_ANGLE = 0.0189
# Default (rtol, atol) of the authors' configuration where they differ from the integrator's. With
# friction off there is no stick-slip whose catching point the landing depends on (what bounds the
# nominal drop's tolerance), while the lightly damped legs ring at up to 2 kHz against their preload
# stops for half a second, and resolving that ringing is where the steps go: ROS34PW2 at the
# nominal's (1e-3, 3e-4) lands within 0.06 mm of the reference, at these within 0.22 mm on both
# pins over bench/bench_sim.py's tolerance neighbourhood, horizontal and skewed, in 0.65 x the steps
# (docs/sim-model.md; an atol of 2e-3 is 0.9 mm off on the skewed drop). The order-4 "rosenbrock4"
# is far more accurate per step on that ringing: at (0.1, 5e-3) within 0.35 mm on the same check, in
# half ROS34PW2's model evaluations (an atol of 1.5e-2 is 0.6-1.3 mm off on the skewed drop).
AUTHORS_TOLERANCES = {"ros34pw2": (5e-3, 1e-3), "rosenbrock4": (0.1, 5e-3)}
# So the authors' configuration runs rosenbrock4 unless told otherwise: both of its drops at 11-12 x
# real time on a quiet 2-core machine, where ROS34PW2 at its own tolerances runs them at 6 x.
AUTHORS_INTEGRATOR = "rosenbrock4"
OBSTACLE_SPEEDS = (0.34, 1.0, 2.0)   # m/s, the paper's case 2
OBSTACLE_START_X = 0.0  # m: G starts here; the shipped obstacle's foot is at x = 0.8 m
# m driven in the default duration: the rear right wheel leaves the obstacle's trailing foot
# (x = 1.65 m) at x_G = 2.05 m, so the run also shows the rover settling on level ground after it
OBSTACLE_RUN_LENGTH = 2.5


@dataclass
class SimResult:
    t: np.ndarray                    # (n,) s
    states: np.ndarray               # (n, 46) q then u
    state_names: list[str]           # 46 names, SI
    channels: dict[str, np.ndarray]  # Bl_z, Br_z, G_z [m], pitch, roll [rad], contacts
    wall_s: float
    sim_s: float
    integrator: str
    rtol: float
    atol: float
    info: dict = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("inf")


def _rover(rover, overrides):
    if rover is None:
        from archimede_description import load_rover

        rover = load_rover()
    if overrides:
        from archimede_description import with_overrides

        rover = with_overrides(rover, dict(overrides))
    return rover


def _gammas(rover, friction: bool):
    if not friction:
        return (0.0,) * 6
    from archimede_sim.studies.friction import makkar_gammas

    return tuple(float(g) for g in makkar_gammas(rover.friction))


def _motor_bank(rover, drive_rate: float, steer_on: bool = True, drive_on: bool = True):
    from archimede_driver.motor_model import MotorBank, OperatingMode, motor_limits

    bank = MotorBank(motor_limits(rover), 8)
    bank.mode[:4] = int(OperatingMode.POSITION)
    bank.mode[4:] = int(OperatingMode.VELOCITY)
    bank.torque_enabled[:4] = steer_on
    bank.torque_enabled[4:] = drive_on
    bank.goal_position[:] = 0.0
    bank.goal_velocity[4:] = drive_rate
    return bank


def simulate(model: Model, x0: np.ndarray, duration: float, *, integrator: str = DEFAULT_INTEGRATOR,
             rtol: float | None = None, atol: float | None = None, drive_rate: float = 0.0,
             motors: bool = True, step: float | None = None) -> SimResult:
    """Run `model` from x0 for `duration` s, motors in the loop, output every control period."""
    if not duration > 0:
        raise ValueError(f"duration must be positive, got {duration}")
    replaced = {r for e in model.extensions for r in e.replaces}
    bank = _motor_bank(model.rover, drive_rate, steer_on=motors and "steer_motors" not in replaced,
                       drive_on=motors and "drive_motors" not in replaced)
    stepper = Stepper(model, integrator, rtol, atol, step)
    rtol, atol = stepper.rtol, stepper.atol
    n = int(round(duration / CONTROL_PERIOD))
    x = np.array(x0, dtype=np.float64)
    if x.shape != (NX,):
        raise ValueError(f"initial state must have {NX} values, got shape {x.shape}")
    states = np.empty((n + 1, NX))
    contacts = np.zeros(n + 1)
    states[0] = x
    rhs0 = model.n_rhs
    motors = compiled_motors(bank) if integrator in COMPILED_LOOP else None
    start, start_cpu = time.perf_counter(), time.thread_time()
    if motors is not None:
        states[1:], contacts[1:] = model.run(motors, x, 0.0, n, CONTROL_PERIOD, integrator,
                                             stepper.substeps(CONTROL_PERIOD) if stepper.step else 1,
                                             rtol, atol, stepper.h, stepper.stats)
    else:
        joints = slice(15, 23)
        rates = slice(NDOF + 15, NDOF + 23)
        for k in range(n):
            bank.torque(x[joints], x[rates], CONTROL_PERIOD)
            model.set_motor_drive(bank.duty, bank.torque_cap)
            stepper.advance(x, k * CONTROL_PERIOD, (k + 1) * CONTROL_PERIOD)
            if not np.all(np.isfinite(x)):
                raise FloatingPointError(f"state became non-finite at t={(k + 1) * CONTROL_PERIOD:.4f} s")
            states[k + 1] = x
            contacts[k + 1] = model.sim.n_contacts
    wall, cpu = time.perf_counter() - start, time.thread_time() - start_cpu
    t = np.arange(n + 1) * CONTROL_PERIOD
    pts = model.points(states)
    channels = {"Bl_z": pts[:, 1, 2].copy(), "Br_z": pts[:, 2, 2].copy(), "G_z": pts[:, 0, 2].copy(),
                "pitch": states[:, 4].copy(), "roll": states[:, 5].copy(), "contacts": contacts}
    # cpu_s: this thread's processor time over the same span; on a shared machine it is what the run
    # cost, where wall_s also counts the time other processes held the processor
    info = {"cpu_s": cpu, "rhs_evaluations": model.n_rhs - rhs0, "accepted_steps": int(stepper.stats[0]),
            "rejected_steps": int(stepper.stats[1]), "compiled_loop": motors is not None}
    if integrator == "ros34pw2":
        info["ros2_periods"] = int(stepper.stats[2])
    return SimResult(t, states, list(STATE_NAMES), channels, wall, n * CONTROL_PERIOD, integrator,
                     rtol, atol, info)


def drop_state(attitude: str, bogie_angle: float = 0.0,
               initial: dict[str, float] | None = None) -> np.ndarray:
    """The state at the release: Table 2's attitude, or `initial` on top of it ({"G_z": m, "pitch":
    rad, "roll": rad}, REP 103: a recorded set-up that differs from the table within its tolerance)."""
    if attitude not in DROP_ATTITUDES:
        raise ValueError(f"attitude: must be one of {list(DROP_ATTITUDES)}, got {attitude!r}")
    z, chi, psi = DROP_ATTITUDES[attitude]
    values = {"G_z": z, "pitch": -chi, "roll": psi, **(initial or {})}
    unknown = set(values) - {"G_z", "pitch", "roll"}
    if unknown:
        raise ValueError(f"initial: unknown key {sorted(unknown)[0]!r}; known: G_z, pitch, roll")
    x = np.zeros(NX)
    x[2], x[4], x[5], x[6] = values["G_z"], values["pitch"], values["roll"], bogie_angle
    return x


def drop_model(attitude: str = "horizontal", *, authors_config: bool = False, overrides=None, rover=None,
               extensions=(), extension_values=None, initial=None) -> tuple[Model, np.ndarray]:
    """The model and initial state of a Table 2 drop (nominal or the authors' configuration)."""
    from archimede_sim.studies.terrain import Terrain

    rover = _rover(rover, overrides)
    damping = None
    if authors_config and not (overrides and "s_structure.damping" in overrides):
        damping = np.tile(AUTHORS_JOINT_DAMPING, 4)
    model = Model(rover, Terrain.flat(0.0, half_size=2.0), gammas=_gammas(rover, not authors_config),
                  joint_damping=damping, extensions=tuple(extensions), extension_values=extension_values)
    return model, drop_state(attitude, AUTHORS_BOGIE_ANGLE if authors_config else 0.0, initial)


def authors_tolerances(integrator: str) -> tuple[float, float]:
    """The (rtol, atol) the authors' configuration runs at by default with this integrator."""
    return AUTHORS_TOLERANCES.get(integrator) or tolerances(integrator, None, None)


def drop_integrator(authors_config: bool, extensions=()) -> str:
    """The integrator a drop runs by default: the authors' configuration as checked has its own."""
    return AUTHORS_INTEGRATOR if authors_config and not extensions else DEFAULT_INTEGRATOR


def run_drop(attitude: str = "horizontal", *, authors_config: bool = False,
             overrides: dict[str, float] | None = None, integrator: str | None = None,
             rtol: float | None = None, atol: float | None = None, duration: float = 1.0,
             rover=None, extensions=(), extension_values=None, step: float | None = None,
             initial: dict[str, float] | None = None) -> SimResult:
    """The paper's drop test from Table 2's initial conditions (or `initial`, see drop_state), motors
    holding. An integrator and tolerances not given take the configuration's defaults (for the
    authors' configuration as checked, AUTHORS_INTEGRATOR at `authors_tolerances`; with extensions,
    which were not part of that check, the nominal's)."""
    integrator = integrator or drop_integrator(authors_config, extensions)
    if authors_config and not extensions:
        default_rtol, default_atol = authors_tolerances(integrator)
        rtol = default_rtol if rtol is None else rtol
        atol = default_atol if atol is None else atol
    model, x0 = drop_model(attitude, authors_config=authors_config, overrides=overrides, rover=rover,
                           extensions=extensions, extension_values=extension_values, initial=initial)
    result = simulate(model, x0, duration, integrator=integrator, rtol=rtol, atol=atol, step=step)
    result.info.update(attitude=attitude, authors_config=authors_config)
    return result


def _default_obstacle():
    from archimede_sim.studies.terrain import load_terrain, terrain_path

    return load_terrain(terrain_path("trapezoid_obstacle"))


def rest_state(model: Model, x_start: float = 0.0) -> np.ndarray:
    """A state near static rest on the ground below G (legs unloaded, wheels just touching)."""
    x = np.zeros(NX)
    x[0] = x_start
    wk = model.wheel_kinematics(x)
    lowest = float(np.min(wk[:, 2])) - model.rover.geometry.wheel_radius
    ground = float(np.max(model.heights))  # conservative: never start inside the terrain
    x[2] = ground - lowest + 1e-4
    return x


def run_obstacle(speed: float = 1.0, *, overrides=None, integrator=DEFAULT_INTEGRATOR, rtol=None, atol=None,
                 duration: float | None = None, terrain=None, rover=None, extensions=(),
                 extension_values=None, step: float | None = None, settle: float = 0.3) -> SimResult:
    """The paper's case 2: drive straight at `speed` over the obstacle in front of the right wheels.

    The rover first settles on the flat ground before the obstacle for `settle` s, then starts at
    `speed` (G and wheel rates set, as the paper's runs start with their initial velocity) and the
    wheels are held at speed / R: by the drive motors in velocity mode when the XM430 can turn that
    fast, else by an ideal wheel-rate servo (`extensions.wheel_rate_servo`), as the paper's
    "actively controlling each wheel rotation speed". Result times start after settling.
    """
    from archimede_sim.model.extensions import wheel_rate_servo

    if not speed > 0:
        raise ValueError(f"speed must be positive, got {speed}")
    rover = _rover(rover, overrides)
    terrain = terrain if terrain is not None else _default_obstacle()
    if duration is None:
        duration = OBSTACLE_RUN_LENGTH / speed
    rate = speed / rover.geometry.wheel_radius
    extensions = tuple(extensions)
    servo = rate > rover.motors.model("drive").no_load_speed
    if servo:
        extensions += (wheel_rate_servo(rate),)
    model = Model(rover, terrain, gammas=_gammas(rover, True), extensions=extensions,
                  extension_values=extension_values)
    x0 = rest_state(model, OBSTACLE_START_X)
    x0[2] += float(terrain.height(OBSTACLE_START_X, 0.0)) - float(np.max(model.heights))
    if servo:  # hold the wheels still while settling: the servo's goal is the run's rate
        model.ep[list(model.extension_names).index("wheel_rate_servo.rate")] = 0.0
    settled = simulate(model, x0, settle, integrator=integrator, rtol=rtol, atol=atol, step=step)
    x1 = settled.states[-1].copy()
    x1[NDOF + 0] = speed
    x1[NDOF + 19:NDOF + 23] = rate
    if servo:
        model.ep[list(model.extension_names).index("wheel_rate_servo.rate")] = rate
    result = simulate(model, x1, duration, integrator=integrator, rtol=rtol, atol=atol, drive_rate=rate,
                      step=step)
    result.info.update(speed=speed, settle_s=settle, settle_wall_s=settled.wall_s, wheel_rate=rate,
                       wheel_servo=servo)
    return result


__all__ = ["AUTHORS_INTEGRATOR", "AUTHORS_TOLERANCES", "SimResult", "authors_tolerances", "drop_integrator",
           "drop_model", "drop_state", "rest_state", "run_drop", "run_obstacle", "simulate"]
