"""The extension interface: a compiled generalised-force snippet with run-time parameters."""

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_sim.extensions import Extension, parameter_vector, steer_hub_compliance
from archimede_sim.model import NDOF, NX, Model
from archimede_sim.scenarios import run_drop
from archimede_sim.terrain import Terrain


def test_steer_hub_compliance_adds_its_torque_and_nothing_else():
    rover = load_rover()
    flat = Terrain.flat(-10.0, half_size=1.0)
    plain = Model(rover, flat)
    hub = Model(rover, flat, extensions=(steer_hub_compliance(),),
                extension_values={"steer_hub_compliance.stiffness": 3.0,
                                  "steer_hub_compliance.damping": 0.1})
    x = np.random.default_rng(5).normal(0.0, 0.2, NX)
    _, f0 = plain.mass_and_force(x)
    _, f1 = hub.mass_and_force(x)
    expected = np.zeros(NDOF)
    expected[15:19] = -3.0 * x[15:19] - 0.1 * x[NDOF + 15:NDOF + 19]
    assert np.allclose(f1 - f0, expected, atol=1e-12)


def test_parameters_change_without_rebuilding_and_names_are_checked():
    ext = steer_hub_compliance()
    assert parameter_vector((ext,), {"steer_hub_compliance.damping": 0.5}) == [2.0, 0.5]
    with pytest.raises(KeyError, match="steer_hub_compliance.bogus"):
        parameter_vector((ext,), {"steer_hub_compliance.bogus": 1.0})
    with pytest.raises(ValueError, match="C identifier"):
        Extension(name="bad name", body="")
    with pytest.raises(ValueError, match="replaces"):
        Extension(name="x", body="", replaces=("wheels",))


def test_compliant_hub_lets_the_wheels_turn_on_impact():
    """With the hub compliance replacing the stiff steer loop, the impact turns the wheels about their
    steer axes (the effect the paper observed); with the motors holding they barely move."""
    stiff = run_drop(integrator="implicit_euler", duration=0.3)
    soft = run_drop(integrator="implicit_euler", duration=0.3, extensions=(steer_hub_compliance(0.5, 0.005),))
    steer = slice(15, 19)
    assert np.abs(soft.states[:, steer]).max() > 10 * np.abs(stiff.states[:, steer]).max()
