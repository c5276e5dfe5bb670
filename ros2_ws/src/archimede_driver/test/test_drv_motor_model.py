"""The XM430 model: its loops reach their goals within the motor's torque-speed envelope."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from archimede_description import load_rover
from archimede_driver.motor_model import MotorBank, MotorLimits, MotorPlant, OperatingMode, motor_limits

LIMITS = MotorLimits.from_rover(load_rover(), "steer")


def run(bank, plant, seconds, dt=1e-3):
    taus = []
    for _ in range(int(round(seconds / dt))):
        tau = bank.torque(plant.position, plant.velocity, dt)
        plant.step(dt, tau)
        taus.append(tau)
    return np.array(taus)


def test_limits_come_from_the_rover_description():
    rover = load_rover()
    steer = rover.motors.model("steer")
    assert LIMITS.no_load_speed == steer.no_load_speed
    assert LIMITS.stall_torque == steer.stall_torque
    assert LIMITS.stall_current == steer.stall_current
    assert LIMITS.supply_voltage == rover.motors.supply_voltage
    assert LIMITS.model == rover.motors.model_name("steer")
    with pytest.raises(ValueError, match="stall_torque"):
        MotorLimits(no_load_speed=1.0, stall_torque=-1.0, stall_current=1.0, supply_voltage=1.0,
                    model="XM430-W350")
    with pytest.raises(ValueError, match=r"motor ids \[42\] have no role"):
        motor_limits(rover, [1, 42])


def _xm540_drives():
    """The rover with XM540-W270 drive motors (its steer motors stay XM430-W350)."""
    from archimede_description import with_overrides

    return with_overrides(load_rover(), {"motors.drive.model": "XM540-W270"})


def test_each_motor_pushes_within_its_own_models_envelope():
    """Steer (XM430) and drive (XM540) motors in one bank: at full duty and stall, each gives its own
    model's stall torque, capped by its own table's factory current limit; at speed, each its own
    torque-speed line."""
    rover = _xm540_drives()
    limits = motor_limits(rover)
    assert [v.model for v in limits] == ["XM430-W350"] * 4 + ["XM540-W270"] * 4
    bank = MotorBank(limits, 8)
    bank.torque_enabled[:] = True
    bank.mode[:] = int(OperatingMode.PWM)
    bank.goal_duty[:] = 1.0
    tau = bank.torque(np.zeros(8), np.zeros(8), 1e-3)
    xm430, xm540 = rover.motors.models["XM430-W350"], rover.motors.models["XM540-W270"]
    cap430 = 1193 * 2.69e-3 * xm430.stall_torque / xm430.stall_current  # factory current limits
    cap540 = 2047 * 2.69e-3 * xm540.stall_torque / xm540.stall_current
    expected = [min(xm430.stall_torque, cap430)] * 4 + [min(xm540.stall_torque, cap540)] * 4
    np.testing.assert_allclose(tau, expected)
    w = np.full(8, 2.0)
    tau = bank.torque(np.zeros(8), w, 1e-3)
    np.testing.assert_allclose(tau[:4], xm430.stall_torque * (1 - 2.0 / xm430.no_load_speed))
    np.testing.assert_allclose(tau[4:], xm540.stall_torque * (1 - 2.0 / xm540.no_load_speed))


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
