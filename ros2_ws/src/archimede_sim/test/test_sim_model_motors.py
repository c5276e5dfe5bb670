"""The compiled motor law used inside the C control loop equals the driver's MotorBank."""

import ctypes

import numpy as np

from archimede_description import load_rover
from archimede_sim.model import compiled_motors, load_library
from archimede_sim.scenarios import _motor_bank


def test_compiled_motor_law_matches_motor_bank_including_saturation():
    rover = load_rover()
    reference = _motor_bank(rover, drive_rate=3.0)
    motors = compiled_motors(_motor_bank(rover, drive_rate=3.0))
    assert motors is not None
    lib = load_library()
    rng = np.random.default_rng(11)
    pos = np.zeros(8)
    vel = np.zeros(8)
    saturated = False
    for _ in range(300):
        pos = pos + rng.normal(0.0, 0.02, 8)
        vel = rng.normal(0.0, 3.0, 8)
        expected = reference.torque(pos, vel, 1e-3)
        got = np.zeros(8)
        dp = ctypes.POINTER(ctypes.c_double)
        lib.am_motor_torque(ctypes.byref(motors), np.ascontiguousarray(pos).ctypes.data_as(dp),
                            np.ascontiguousarray(vel).ctypes.data_as(dp), 1e-3, got.ctypes.data_as(dp))
        assert np.allclose(got, expected, rtol=1e-12, atol=1e-12)
        saturated |= bool(np.any(np.abs(reference.duty) >= 1.0))
    assert saturated


def test_unsupported_motor_settings_fall_back_to_motor_bank():
    bank = _motor_bank(load_rover(), drive_rate=0.0)
    bank.profile_velocity[0] = 1.0
    assert compiled_motors(bank) is None
