"""The compiled motor law used inside the C control loop equals the driver's MotorBank."""

import ctypes

import numpy as np

from archimede_description import load_rover
from archimede_sim.model.runtime import BANK_FIELDS, NDOF, compiled_motors, load_library
from archimede_sim.studies.scenarios import _motor_bank, drop_model

_dp = ctypes.POINTER(ctypes.c_double)


def _ptr(a):
    return np.ascontiguousarray(a).ctypes.data_as(_dp)


MODES = (0, 1, 3, 4, 5, 16)  # every XM430 operating mode the firmware knows


def _random_registers(bank, rng):
    """Goal registers anywhere in their ranges: every mode, profiles on and off, odd gains, PWM and
    current caps below full, motors switched on and off."""
    n = bank.n
    bank.mode[:] = rng.choice(MODES, n)
    bank.torque_enabled[:] = rng.random(n) < 0.8
    bank.goal_position[:] = rng.normal(0.0, 1.0, n)
    bank.goal_velocity[:] = rng.normal(0.0, 3.0, n)
    bank.profile_velocity[:] = np.where(rng.random(n) < 0.5, rng.uniform(0.1, 4.0, n), 0.0)
    bank.profile_acceleration[:] = np.where(rng.random(n) < 0.5, rng.uniform(1.0, 200.0, n), 0.0)
    bank.velocity_limit[:] = rng.uniform(0.5, 5.0, n)
    bank.current_limit[:] = rng.uniform(0.2, 3.2, n)
    bank.goal_current[:] = rng.normal(0.0, 1.0, n)
    bank.goal_duty[:] = np.where(rng.random(n) < 0.6, 1.0, rng.uniform(-1.0, 1.0, n))
    for name, top in (("position_p_gain", 3000), ("position_i_gain", 2000), ("position_d_gain", 3000),
                      ("velocity_p_gain", 3000), ("velocity_i_gain", 6000),
                      ("feedforward_1st_gain", 3000), ("feedforward_2nd_gain", 3000)):
        getattr(bank, name)[:] = np.where(rng.random(n) < 0.7, rng.integers(0, top, n), 0)


def _tick(lib, motors, pos, vel):
    lib.am_motor_duty(ctypes.byref(motors), _ptr(pos), _ptr(vel), 1e-3)
    return (np.array(motors.duty), np.array(motors.torque_cap), np.array(motors.current),
            np.array(motors.position_trajectory), np.array(motors.velocity_trajectory))


def test_compiled_firmware_equals_motor_bank_in_every_mode_and_register_setting():
    rover = load_rover()
    lib = load_library()
    rng = np.random.default_rng(11)
    seen = set()
    for _ in range(40):
        bank = _motor_bank(rover, drive_rate=0.0)
        _random_registers(bank, rng)
        motors = compiled_motors(bank)
        pos, vel = rng.normal(0.0, 0.5, 8), np.zeros(8)
        for step in range(150):
            if step == 75:  # registers change mid-run: fresh starts, mode changes, torque toggles
                _random_registers(bank, rng)
                for attribute, name in BANK_FIELDS.items():
                    if not attribute.startswith("_") and "trajectory" not in attribute:
                        getattr(motors, name)[:] = [v.item() for v in np.asarray(getattr(bank, attribute))]
            pos = pos + rng.normal(0.0, 0.01, 8)
            vel = rng.normal(0.0, 3.0, 8)
            tau = bank.torque(pos, vel, 1e-3)
            duty, cap, current, p_traj, v_traj = _tick(lib, motors, pos, vel)
            assert np.allclose(duty, bank.duty, rtol=1e-12, atol=1e-12)
            assert np.allclose(cap, bank.torque_cap, rtol=1e-12, atol=1e-12)
            assert np.allclose(current, bank.current, rtol=1e-12, atol=1e-12)
            assert np.allclose(p_traj, bank.position_trajectory, rtol=1e-12, atol=1e-12)
            assert np.allclose(v_traj, bank.velocity_trajectory, rtol=1e-12, atol=1e-12)
            assert np.allclose(bank.torque_per_amp * current, tau)
            seen |= {(int(m), bool(on), bool(abs(d) >= 1.0)) for m, on, d in
                     zip(bank.mode, bank.torque_enabled, bank.duty, strict=True)}
    assert {m for m, on, _ in seen if on} == set(MODES)
    assert any(sat for _, on, sat in seen if on)  # saturation and anti-windup exercised


def test_compiled_loop_maps_shafts_to_joints_by_direction_and_offset():
    """A mirrored motor (direction -1) with a steering offset holds its joint at direction * goal +
    offset, as the driver reads it (joint = direction * shaft + offset)."""
    rover = load_rover()
    model, x = drop_model(rover=rover)
    bank = _motor_bank(rover, drive_rate=0.0)
    bank.torque_enabled[:] = True
    bank.goal_position[:4] = 0.2
    direction = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    offset = np.array([0.05, -0.05, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    motors = compiled_motors(bank, direction, offset)
    x[2] = 1.0  # in the air: the steer joints move freely
    model.run(motors, x, 0.0, 400, 1e-3, "ros34pw2", 1, 1e-3, 3e-4, np.array([1e-4, 1.0]),
              np.zeros(3, dtype=np.int64))
    assert np.allclose(x[15:19], direction[:4] * 0.2 + offset[:4], atol=2e-3)


def test_held_duty_gives_motor_bank_torque_at_every_shaft_speed():
    """The RHS applies the torque-speed line at the state's own joint rates: at the sampling instant
    that is MotorBank.torque; a faster shaft gets less torque (back-EMF), past the cap it saturates."""
    rover = load_rover()
    model, x = drop_model(rover=rover)
    x[2] = 1.0  # in the air: no contact forces
    bank = _motor_bank(rover, drive_rate=2.0)
    rng = np.random.default_rng(3)
    joints = np.arange(15, 23)
    for _ in range(50):
        pos, vel = rng.normal(0.0, 0.3, 8), rng.normal(0.0, 4.0, 8)
        tau = bank.torque(pos, vel, 1e-3)
        model.set_motor_drive(np.zeros(8), np.zeros(8))
        y = x.copy()
        y[joints], y[NDOF + joints] = pos, vel
        _, f_off = model.mass_and_force(y)
        model.set_motor_drive(bank.duty, bank.torque_cap)
        _, f_on = model.mass_and_force(y)
        assert np.allclose(f_on[joints] - f_off[joints], tau, rtol=1e-10, atol=1e-12)
        assert np.allclose(np.delete(f_on - f_off, joints), 0.0)


def test_compiled_firmware_keeps_each_motors_own_model():
    """XM540-W270 drive motors beside XM430-W350 steer motors: the compiled firmware gives what the
    per-motor MotorBank gives, stall torques and current caps each its own."""
    from archimede_description import with_overrides
    from archimede_driver.motor_model import MotorBank, OperatingMode, motor_limits

    rover = with_overrides(load_rover(), {"motors.drive.model": "XM540-W270"})
    bank = MotorBank(motor_limits(rover), 8)
    bank.torque_enabled[:] = True
    bank.mode[:] = int(OperatingMode.PWM)
    motors = compiled_motors(bank)
    pos, vel = np.zeros(8), np.full(8, 1.0)
    tau = bank.torque(pos, vel, 1e-3)
    duty, cap, current, _, _ = _tick(load_library(), motors, pos, vel)
    np.testing.assert_allclose(cap, bank.torque_cap, rtol=1e-12)
    np.testing.assert_allclose(current, bank.current, rtol=1e-12)
    assert tau[4] > 2 * tau[0] and cap[4] > 2 * cap[0]  # the XM540's, not the XM430's
