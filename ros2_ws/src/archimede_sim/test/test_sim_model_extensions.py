"""The extension interface: a compiled generalised-force snippet with run-time parameters."""

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_sim.model.extensions import Extension, parameter_vector, steer_hub_compliance
from archimede_sim.model.runtime import NDOF, NX, Model
from archimede_sim.studies.scenarios import run_drop
from archimede_sim.studies.terrain import Terrain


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


def _force_difference(extension, values, x, rover=None):
    """Q with the extension minus Q without, the extension's slopes as the model reports them, and a
    function giving the same slopes by central differences of that force difference."""
    rover = rover or load_rover()
    flat = Terrain.flat(-10.0, half_size=1.0)  # far below: no contact
    plain, ext = Model(rover, flat), Model(rover, flat, extensions=(extension,), extension_values=values)
    (_, f0), (_, f1) = plain.mass_and_force(x), ext.mass_and_force(x)
    (d0, k0), (d1, k1) = plain.force_slopes(x), ext.force_slopes(x)

    def numeric(index, h=1e-7):
        xp, xm = x.copy(), x.copy()
        xp[index] += h
        xm[index] -= h
        diff = lambda y: ext.mass_and_force(y)[1] - plain.mass_and_force(y)[1]  # noqa: E731
        return (diff(xp) - diff(xm)) / (2 * h)

    return f1 - f0, d1 - d0, k1 - k0, numeric


def test_drive_train_play_is_free_inside_the_gap_and_winds_up_beyond_it():
    from archimede_sim.model.extensions import drive_train_play

    x = np.zeros(NX)
    x[19:23] = [0.05, -0.05, 0.3, -0.4]          # two wheels inside a 0.1 rad gap, two beyond
    x[NDOF + 19:NDOF + 23] = [1.0, -2.0, 0.5, 0.0]
    values = {"drive_train_play.gap": 0.1, "drive_train_play.stiffness": 2.0,
              "drive_train_play.damping": 0.03, "drive_train_play.torque_limit": 0.5}
    dq, dd, _, numeric = _force_difference(drive_train_play(), values, x)
    wind = np.array([0.0, 0.0, 0.2, -0.3])
    expected = np.clip(-2.0 * wind - 0.03 * x[NDOF + 19:NDOF + 23], -0.5, 0.5)
    assert np.allclose(dq[19:23], expected, atol=1e-12)
    assert np.allclose(np.delete(dq, range(19, 23)), 0.0, atol=1e-12)
    for k in range(4):  # the slope the integrators see equals the force's own
        assert dd[19 + k, 19 + k] == pytest.approx(numeric(NDOF + 19 + k)[19 + k], abs=1e-6)


def test_module_joint_friction_opposes_the_hinge_rate_with_its_slope():
    from archimede_sim.model.extensions import module_joint_friction

    x = np.zeros(NX)
    x[NDOF + 7:NDOF + 15] = np.linspace(-0.2, 0.2, 8)
    values = {"module_joint_friction.torque": 0.3, "module_joint_friction.smoothing": 0.05}
    dq, dd, _, numeric = _force_difference(module_joint_friction(), values, x)
    assert np.allclose(dq[7:15], -0.3 * np.tanh(x[NDOF + 7:NDOF + 15] / 0.05), atol=1e-12)
    for j in range(8):
        assert dd[7 + j, 7 + j] == pytest.approx(numeric(NDOF + 7 + j)[7 + j], rel=1e-5)


def _retuned_rover():
    """The description with its preloads and sharpness re-tuned, as a fit adopts them: an
    extension acting on the springs must act on these, not on the file's (issue: Eq. (1) once)."""
    from archimede_description import WHEELS, with_overrides

    rover = load_rover()
    pre = rover.s_structure.preload
    over = {f"s_structure.preload.{w}.{tau}.m0": getattr(pre[w], tau).m0 * 0.7
            for w in WHEELS for tau in ("tau_1", "tau_2")}
    rover = with_overrides(rover, {**over, "s_structure.sharpness": 300.0})
    pre = rover.s_structure.preload
    m0 = np.array([getattr(pre[w], tau).m0 for w in WHEELS for tau in ("tau_1", "tau_2")])
    return rover, m0


def test_s_structure_backlash_frees_the_joint_inside_the_gap_and_shifts_the_model_spring_beyond():
    from archimede_sim.model.extensions import s_structure_backlash

    rover, m0 = _retuned_rover()
    ss = rover.s_structure
    gap = 0.01
    x = np.zeros(NX)
    x[7:15] = [0.005, -0.004, 0.03, -0.05, 0.0, 0.009, -0.02, 0.1]
    values = {"s_structure_backlash.gap": gap}
    dq, _, dk, numeric = _force_difference(s_structure_backlash(), values, x, rover)
    beta = x[7:15]
    e = np.sign(beta) * np.maximum(np.abs(beta) - gap, 0.0)
    law = lambda b: -(2 * m0 / np.pi) * np.arctan(ss.sharpness * b) - ss.stiffness * b  # noqa: E731
    assert np.allclose(dq[7:15], law(e) - law(beta), atol=1e-9)  # the law shifted out by the gap
    assert np.allclose(np.delete(dq, range(7, 15)), 0.0, atol=1e-12)
    for j in range(8):
        assert dk[j] == pytest.approx(numeric(7 + j, h=1e-9)[7 + j], rel=1e-3, abs=1e-2)


def test_preload_rate_softening_removes_the_model_preload_share_of_a_fast_joint_only():
    from archimede_sim.model.extensions import preload_rate_softening

    rover, m0 = _retuned_rover()
    ss = rover.s_structure
    x = np.zeros(NX)
    x[7:15] = [0.01, -0.02, 0.0005, 0.03, -0.001, 0.2, -0.05, 0.0]
    x[NDOF + 7:NDOF + 15] = [0.0, 0.5, -2.0, 4.0, 0.1, -0.3, 10.0, 1.0]
    dq, dd, dk, numeric = _force_difference(preload_rate_softening(), {"preload_rate_softening.rate": 2.0}, x,
                                            rover)
    w = x[NDOF + 7:NDOF + 15] / 2.0
    pre = (2 * m0 / np.pi) * np.arctan(ss.sharpness * x[7:15])
    assert np.allclose(dq[7:15], pre * w**2 / (1 + w**2), atol=1e-12)  # at rest (w = 0) nothing
    assert dq[7] == 0.0 and np.allclose(np.delete(dq, range(7, 15)), 0.0, atol=1e-12)
    for j in range(8):
        assert dk[j] == pytest.approx(numeric(7 + j, h=1e-9)[7 + j], rel=1e-3, abs=1e-2)
        assert dd[7 + j, 7 + j] == pytest.approx(numeric(NDOF + 7 + j)[7 + j], rel=1e-4, abs=1e-9)


def test_leg_module_compliance_is_the_model_spring_in_series_with_the_link():
    """At every joint angle the torque it leaves is the model's spring at s, where s plus the link's
    bending |tau(s)| / k equals the joint angle (checked by solving that independently here)."""
    from scipy.optimize import brentq

    from archimede_sim.model.extensions import leg_module_compliance

    rover, m0 = _retuned_rover()
    ss = rover.s_structure
    kc = 20.0
    x = np.zeros(NX)
    x[7:15] = [0.005, -0.004, 0.03, -0.05, 0.0, 0.09, -0.2, 0.1]
    values = {"leg_module_compliance.stiffness": kc}
    dq, _, dk, numeric = _force_difference(leg_module_compliance(), values, x, rover)
    for j, b in enumerate(x[7:15]):
        law = lambda s, j=j: -(2 * m0[j] / np.pi) * np.arctan(ss.sharpness * s) - ss.stiffness * s  # noqa: E731
        s = brentq(lambda s, b=b, law=law: s - law(s) / kc - b, min(b, 0.0) - 1e-12, max(b, 0.0) + 1e-12,
                   xtol=1e-15) if b else 0.0
        assert dq[7 + j] == pytest.approx(law(s) - law(b), rel=1e-9, abs=1e-9)
        assert dk[j] == pytest.approx(numeric(7 + j, h=1e-9)[7 + j], rel=1e-3, abs=1e-2)


def test_tyre_compliance_puts_a_spring_in_series_with_the_ground():
    """Resting on a compliant tyre the rover stands lower, by about its weight over the four tyre
    springs, and a stiffer tyre gives back the rigid wheel."""
    from archimede_sim.model.extensions import tyre_compliance

    rigid = run_drop(duration=0.8)
    soft = run_drop(duration=0.8, extensions=(tyre_compliance(),),
                    extension_values={"tyre_compliance.stiffness": 2.0e4})
    hard = run_drop(duration=0.8, extensions=(tyre_compliance(),),
                    extension_values={"tyre_compliance.stiffness": 1.0e9})
    drop = rigid.channels["G_z"][-1] - soft.channels["G_z"][-1]
    # ~11 N per wheel on 2e4 N/m is 0.55 mm of the contact's penetration measure, the centroid's
    # (a third of the arc's depth), so the wheel centre sinks about three times that
    assert 1.0e-3 < drop < 2.5e-3
    assert abs(rigid.channels["G_z"][-1] - hard.channels["G_z"][-1]) < 2e-5
