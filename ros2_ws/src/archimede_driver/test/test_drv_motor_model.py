"""The XM430 model: its loops reach their goals within the motor's torque-speed envelope."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archimede_description import load_rover
from archimede_driver.motor_model import MotorBank, MotorLimits, MotorPlant, OperatingMode

LIMITS = MotorLimits.from_rover(load_rover())


def run(bank, plant, seconds, dt=1e-3):
    taus = []
    for _ in range(int(round(seconds / dt))):
        tau = bank.torque(plant.position, plant.velocity, dt)
        plant.step(dt, tau)
        taus.append(tau)
    return np.array(taus)


def test_limits_come_from_the_rover_description():
    rover = load_rover()
    assert LIMITS.no_load_speed == rover.motors.no_load_speed
    assert LIMITS.stall_torque == rover.motors.stall_torque
    assert LIMITS.stall_current == rover.motors.stall_current
    assert LIMITS.supply_voltage == rover.motors.supply_voltage
    with pytest.raises(ValueError, match="stall_torque"):
        MotorLimits(no_load_speed=1.0, stall_torque=-1.0, stall_current=1.0, supply_voltage=1.0)


def test_no_torque_while_disabled():
    bank = MotorBank(LIMITS, 3)
    bank.goal_position[:] = 1.0
    tau = bank.torque(np.zeros(3), np.zeros(3), 1e-3)
    assert np.all(tau == 0.0)


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(
        [OperatingMode.POSITION, OperatingMode.VELOCITY, OperatingMode.PWM, OperatingMode.CURRENT]
    ),
    st.floats(-3.0, 3.0),
    st.floats(-6.0, 6.0),
    st.floats(-10.0, 10.0),
)
def test_torque_stays_inside_the_torque_speed_line(mode, goal, speed, position):
    bank = MotorBank(LIMITS, 1)
    bank.torque_enabled[:] = True
    bank.mode[:] = int(mode)
    bank.goal_position[:] = goal
    bank.goal_velocity[:] = goal
    bank.goal_duty[:] = np.clip(goal, -1, 1)
    bank.goal_current[:] = goal
    for _ in range(3):
        tau = bank.torque(np.array([position]), np.array([speed]), 1e-3)[0]
    if tau * speed > 0:  # motoring
        assert abs(tau) <= LIMITS.stall_torque * max(0.0, 1 - abs(speed) / LIMITS.no_load_speed) + 1e-9
    assert abs(bank.current[0]) <= bank.current_limit[0] + 1e-9


def test_velocity_loop_reaches_its_goal_and_no_further_than_the_no_load_speed():
    bank, plant = MotorBank(LIMITS, 2), MotorPlant(2)
    bank.torque_enabled[:] = True
    bank.mode[:] = int(OperatingMode.VELOCITY)
    bank.goal_velocity[:] = [2.0, 50.0]
    run(bank, plant, 2.0)
    assert plant.velocity[0] == pytest.approx(2.0, abs=0.05)
    assert plant.velocity[1] < LIMITS.no_load_speed


def test_position_loop_settles_and_profile_bounds_the_speed():
    bank, plant = MotorBank(LIMITS, 2), MotorPlant(2)
    bank.torque_enabled[:] = True
    bank.goal_position[:] = [1.0, 1.0]
    bank.profile_velocity[:] = [0.0, 1.0]
    bank.profile_acceleration[:] = [0.0, 2.0]
    speeds = []
    for _ in range(3000):
        tau = bank.torque(plant.position, plant.velocity, 1e-3)
        plant.step(1e-3, tau)
        speeds.append(bank.velocity_trajectory.copy())
    speeds = np.array(speeds)
    assert plant.position == pytest.approx([1.0, 1.0], abs=0.01)
    assert speeds[:, 1].max() <= 1.0 + 1e-9
    assert np.abs(np.diff(speeds[:, 1])).max() <= 2.0 * 1e-3 * 1.01


def test_velocity_loop_lags_a_step():
    bank, plant = MotorBank(LIMITS, 1), MotorPlant(1)
    bank.torque_enabled[:] = True
    bank.mode[:] = int(OperatingMode.VELOCITY)
    bank.goal_velocity[:] = 3.0
    run(bank, plant, 0.02)
    assert 0.0 < plant.velocity[0] < 3.0


def test_current_limit_caps_torque():
    bank = MotorBank(LIMITS, 1)
    bank.torque_enabled[:] = True
    bank.mode[:] = int(OperatingMode.PWM)
    bank.current_limit[:] = 1.0
    tau = bank.torque(np.zeros(1), np.zeros(1), 1e-3)
    assert tau[0] == pytest.approx(1.0 * LIMITS.torque_per_amp)


def test_plant_friction_stops_an_unpowered_shaft():
    plant = MotorPlant(1)
    plant.velocity[:] = 1.0
    for _ in range(2000):
        plant.step(1e-3, np.zeros(1))
    assert plant.velocity[0] == 0.0
    with pytest.raises(ValueError):
        plant.step(0.0, np.zeros(1))
