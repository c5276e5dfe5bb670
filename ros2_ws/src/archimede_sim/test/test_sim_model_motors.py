"""The compiled motor law used inside the C control loop equals the driver's MotorBank."""

import ctypes

import numpy as np

from archimede_description import load_rover
from archimede_sim.model import NDOF, compiled_motors, load_library
from archimede_sim.scenarios import _motor_bank, drop_model

_dp = ctypes.POINTER(ctypes.c_double)


def _ptr(a):
    return np.ascontiguousarray(a).ctypes.data_as(_dp)


def test_compiled_firmware_loops_match_motor_bank_including_saturation():
    rover = load_rover()
    reference = _motor_bank(rover, drive_rate=3.0)
    motors = compiled_motors(_motor_bank(rover, drive_rate=3.0))
    assert motors is not None
    lib = load_library()
    rng = np.random.default_rng(11)
    pos = np.zeros(8)
    saturated = False
    for _ in range(300):
        pos = pos + rng.normal(0.0, 0.02, 8)
        vel = rng.normal(0.0, 3.0, 8)
        reference.torque(pos, vel, 1e-3)
        duty, cap = np.zeros(8), np.zeros(8)
        lib.am_motor_duty(ctypes.byref(motors), _ptr(pos), _ptr(vel), 1e-3, _ptr(duty), _ptr(cap))
        assert np.allclose(duty, reference.duty, rtol=1e-12, atol=1e-12)
        assert np.allclose(cap, reference.torque_cap, rtol=1e-12, atol=1e-12)
        saturated |= bool(np.any(np.abs(reference.duty) >= 1.0))
    assert saturated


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


def test_unsupported_motor_settings_fall_back_to_motor_bank():
    bank = _motor_bank(load_rover(), drive_rate=0.0)
    bank.profile_velocity[0] = 1.0
    assert compiled_motors(bank) is None
