"""What moves a fake bus's motor shafts: the engine seam between the control tables and the physics.

A real XM430 keeps answering on the bus whatever its motor is doing: its protocol side and its
motor loop are separate. The fake bus keeps them apart the same way. `FakeBus` (the protocol
side) turns its control tables into an `inputs` record (the goal registers, SI at the shaft) and
reads an `outputs` record back (present values); an engine runs the firmware loops and the plant
between the two. Every engine has the same five members:

    time                 the motors' clock [s] (wall time for free shafts; simulated time for a simulator)
    load(inputs)         new goal registers, a structured array of INPUTS, one row per motor
    reboot(i), clear_turns(i)   what a REBOOT or a multi-turn CLEAR does to motor i's shaft
    run(until)           advance in whole firmware periods to at most `until`
    outputs()            a structured array of OUTPUTS

`FreeShaftEngine` is the unloaded motors of `archimede fakebus`; the simulator provides one whose
shafts are the simulated rover's joints. `motor_exchange` puts an engine in another process.
"""

from __future__ import annotations

import math

import numpy as np

from archimede_driver.motor_model import MotorBank, MotorLimits, MotorPlant, per_motor

INPUTS = (
    "mode", "torque_enabled", "goal_position", "goal_velocity", "profile_velocity", "profile_acceleration",
    "velocity_limit", "current_limit", "goal_current", "goal_duty",
    "velocity_i_gain", "velocity_p_gain", "position_d_gain", "position_i_gain", "position_p_gain",
    "feedforward_1st_gain", "feedforward_2nd_gain",
)
OUTPUTS = ("position", "velocity", "current", "duty", "position_trajectory", "velocity_trajectory",
           "temperature")
INPUT_DTYPE = np.dtype([(name, np.float64) for name in INPUTS])
OUTPUT_DTYPE = np.dtype([(name, np.float64) for name in OUTPUTS])
PHYSICS_STEP = 2e-3  # s between firmware updates of the free shafts
MAX_CATCH_UP_STEPS = 2000  # a bus left alone for long only simulates its last moments

# Thermal model of the motor: resistive heating against a first-order loss to ambient.
AMBIENT_TEMPERATURE = 25.0
THERMAL_RESISTANCE = 6.0  # K/W (estimate)
THERMAL_TIME_CONSTANT = 600.0  # s (estimate)


def load_bank(bank: MotorBank, inputs: np.ndarray) -> None:
    """Goal registers into a MotorBank (mode and torque enable as the firmware's integers)."""
    bank.mode[:] = inputs["mode"].astype(np.int64)
    bank.torque_enabled[:] = inputs["torque_enabled"] != 0.0
    for name in INPUTS[2:]:
        getattr(bank, name)[:] = inputs[name]


class Thermal:
    """Winding temperatures from the motors' currents (I^2 R heating, first-order loss)."""

    def __init__(self, limits: MotorLimits | tuple[MotorLimits, ...], n: int):
        limits = per_motor(limits, n)
        self.resistance = np.array([v.supply_voltage / v.stall_current for v in limits])  # winding, at stall
        self.temperature = np.full(n, AMBIENT_TEMPERATURE)

    def heat(self, current: np.ndarray, dt: float) -> None:
        target = AMBIENT_TEMPERATURE + current**2 * self.resistance * THERMAL_RESISTANCE
        self.temperature += (target - self.temperature) * min(1.0, dt / THERMAL_TIME_CONSTANT)


class FreeShaftEngine:
    """N unloaded X-series shafts: the firmware loops (`MotorBank`) on a `MotorPlant`."""

    def __init__(self, limits: MotorLimits | tuple[MotorLimits, ...], n: int, plant=None,
                 physics_step: float = PHYSICS_STEP,
                 start_time: float = 0.0):
        if not (math.isfinite(physics_step) and physics_step > 0.0):
            raise ValueError(f"physics_step must be a positive number of seconds, got {physics_step!r}")
        if not math.isfinite(start_time):
            raise ValueError(f"start_time must be finite, got {start_time!r}")
        self.limits = per_motor(limits, n)
        self.n = n
        self.physics_step = float(physics_step)
        self.bank = MotorBank(limits, n)
        self.plant = plant if plant is not None else MotorPlant(n)
        self.thermal = Thermal(limits, n)
        self.time = float(start_time)

    def load(self, inputs: np.ndarray) -> None:
        load_bank(self.bank, inputs)

    def reboot(self, index: int) -> None:
        self.bank.reset_controller(index)
        self.plant.velocity[index] = 0.0

    def clear_turns(self, index: int) -> None:
        turns = np.remainder(self.plant.position[index] + np.pi, 2 * np.pi) - np.pi
        self.plant.position[index] = float(turns)

    def run(self, until: float) -> None:
        steps = math.floor((until - self.time) / self.physics_step + 1e-9)
        if steps <= 0:
            return
        for _ in range(min(steps, MAX_CATCH_UP_STEPS)):
            tau = self.bank.torque(self.plant.position, self.plant.velocity, self.physics_step)
            self.plant.step(self.physics_step, tau)
        self.thermal.heat(self.bank.current, steps * self.physics_step)
        self.time += steps * self.physics_step

    def outputs(self) -> np.ndarray:
        out = np.empty(self.n, OUTPUT_DTYPE)
        b = self.bank
        out["position"], out["velocity"] = self.plant.position, self.plant.velocity
        out["current"], out["duty"] = b.current, b.duty
        out["position_trajectory"], out["velocity_trajectory"] = b.position_trajectory, b.velocity_trajectory
        out["temperature"] = self.thermal.temperature
        return out
