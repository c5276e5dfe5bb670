"""Every integrator reproduces a tight-tolerance reference of the drop; bad inputs are named."""

import numpy as np
import pytest

from archimede_sim.model.integrators import DEFAULT_INTEGRATOR, DEFAULT_TOLERANCES
from archimede_sim.studies.scenarios import run_drop

DURATION = 0.35  # free fall, impact, deepest deflection and rebound


@pytest.fixture(scope="module")
def reference():
    return run_drop(integrator="dopri5", rtol=1e-8, atol=1e-10, duration=DURATION)


@pytest.mark.parametrize("integrator, tolerance", [
    # implicit Euler at its 5e-5 s: first order, so where the friction catches the sliding wheels
    # (docs/sim-model.md) is off by up to a millimetre, by how much depends on the last bits (the start
    # height moved by 1e-12 m moves its error between 0.2 and 0.8 mm)
    ("dopri5", 5e-4), ("implicit_euler", 1.5e-3), ("rk4", 5e-4), ("rk45", 1e-3),
])
def test_left_pin_follows_the_reference(reference, integrator, tolerance):
    rtol = 1e-4 if integrator == "dopri5" else 1e-3
    result = run_drop(integrator=integrator, duration=DURATION, rtol=rtol)
    error = np.max(np.abs(result.channels["Bl_z"] - reference.channels["Bl_z"]))
    assert error < tolerance
    assert result.states.shape == (reference.t.size, 46)
    assert len(result.state_names) == 46
    assert result.sim_s == pytest.approx(DURATION) and result.t[-1] == pytest.approx(DURATION)


ROSENBROCK_W = ("rosenbrock2", "ros34pw2", "rosenbrock4")


@pytest.mark.parametrize("integrator", ROSENBROCK_W)
def test_rosenbrock_w_meets_the_drop_target_at_its_default_tolerances(reference, integrator):
    """Left pin within 0.5 mm of the reference through impact and rebound, in fewer model
    evaluations over the whole 1 s drop than implicit Euler at 5e-5 s (about as accurate); tighter
    tolerances converge on the reference (the error control works)."""
    result = run_drop(integrator=integrator, duration=DURATION)
    error = np.max(np.abs(result.channels["Bl_z"] - reference.channels["Bl_z"]))
    assert error < 5e-4
    assert (result.rtol, result.atol) == DEFAULT_TOLERANCES[integrator]
    whole = run_drop(integrator=integrator)
    euler = run_drop(integrator="implicit_euler", step=5e-5)
    assert whole.info["rhs_evaluations"] < euler.info["rhs_evaluations"]
    tight = run_drop(integrator=integrator, duration=DURATION, rtol=1e-4, atol=1e-6)
    assert np.max(np.abs(tight.channels["Bl_z"] - reference.channels["Bl_z"])) < 1e-5


@pytest.mark.parametrize("integrator", ROSENBROCK_W)
def test_rosenbrock_w_follows_the_skewed_drop(integrator):
    reference = run_drop("skewed", integrator="dopri5", rtol=1e-8, atol=1e-10, duration=DURATION)
    result = run_drop("skewed", integrator=integrator, duration=DURATION)
    assert np.max(np.abs(result.channels["Bl_z"] - reference.channels["Bl_z"])) < 5e-4


def test_the_authors_configuration_runs_rosenbrock4_at_its_own_tolerances():
    """Friction off and light damping: the legs ring against their preload stops for half a second.
    At its own defaults (van Veldhuizen's order-4 Rosenbrock method at its authors' tolerances) the
    whole drop stays within 0.5 mm of a tight reference on both pins, in at most 0.55 x the model
    evaluations ROS34PW2 takes at its own (which also hold the pins within 0.5 mm, in far fewer
    steps than at the nominal's tolerances); with an extension (not part of that check) the nominal's
    integrator and tolerances apply."""
    from archimede_sim.model.extensions import steer_hub_compliance
    from archimede_sim.studies.scenarios import AUTHORS_INTEGRATOR, AUTHORS_TOLERANCES

    for attitude in ("horizontal", "skewed"):
        reference = run_drop(attitude, authors_config=True, integrator="dopri5", rtol=1e-8, atol=1e-10)
        result = run_drop(attitude, authors_config=True)
        ros34 = run_drop(attitude, authors_config=True, integrator="ros34pw2")
        assert (result.integrator, result.rtol, result.atol) == (
            AUTHORS_INTEGRATOR, *AUTHORS_TOLERANCES[AUTHORS_INTEGRATOR])
        assert (ros34.rtol, ros34.atol) == AUTHORS_TOLERANCES["ros34pw2"]
        for run in (result, ros34):
            for pin in ("Bl_z", "Br_z"):
                assert np.max(np.abs(run.channels[pin] - reference.channels[pin])) < 5e-4
        assert result.info["rhs_evaluations"] < 0.55 * ros34.info["rhs_evaluations"]
    rtol, atol = DEFAULT_TOLERANCES["ros34pw2"]
    tighter = run_drop("skewed", authors_config=True, integrator="ros34pw2", rtol=rtol, atol=atol)
    assert ros34.info["accepted_steps"] < 0.8 * tighter.info["accepted_steps"]
    extended = run_drop(authors_config=True, extensions=(steer_hub_compliance(),), duration=0.01)
    assert (extended.integrator, extended.rtol, extended.atol) == (
        DEFAULT_INTEGRATOR, *DEFAULT_TOLERANCES[DEFAULT_INTEGRATOR])


def test_rosenbrock4_converges_on_the_drop():
    """Tighter tolerances take it onto the reference (the error control works); at tight tolerances the
    partial Jacobian costs it its fourth order: 10 x tighter takes about 10^(1/2) x the steps, like a
    second-order pair (docs/sim-model.md), not the 10^(1/4) it would take with the exact Jacobian."""
    reference = run_drop(authors_config=True, integrator="dopri5", rtol=1e-8, atol=1e-10, duration=DURATION)

    def run(tol):
        return run_drop(authors_config=True, integrator="rosenbrock4", duration=DURATION, rtol=tol,
                        atol=0.1 * tol)

    loose, tight = run(1e-5), run(1e-6)
    assert 2.4 < tight.info["accepted_steps"] / loose.info["accepted_steps"] < 3.6
    errors = [max(np.max(np.abs(r.channels[pin] - reference.channels[pin])) for pin in ("Bl_z", "Br_z"))
              for r in (loose, tight)]
    assert errors[1] < errors[0] < 1e-5


def test_ros34pw2_is_third_order_on_the_model_with_its_partial_jacobian():
    """A W-method keeps its order whatever the Jacobian: with the error controlled to a tolerance
    10 x tighter, an order-p pair (embedded p - 1) needs 10^(1/p) x more steps: 2.15 for ROS34PW2
    against 3.16 for ROS2 (whose count this also checks)."""
    def steps(integrator, tol):
        result = run_drop(integrator=integrator, duration=DURATION, rtol=tol, atol=0.1 * tol)
        return result.info["accepted_steps"]

    ratio3 = steps("ros34pw2", 1e-6) / steps("ros34pw2", 1e-5)
    ratio2 = steps("rosenbrock2", 1e-6) / steps("rosenbrock2", 1e-5)
    assert 1.9 < ratio3 < 2.45
    assert 2.8 < ratio2 < 3.5


def test_ros34pw2_hands_the_quiet_periods_to_one_ros2_step(reference):
    """In free fall and at rest the control period, not the error, bounds the step: those periods go
    to a single error-controlled ROS2 step (half the evaluations); the impact does not."""
    result = run_drop(integrator="ros34pw2")
    quiet = result.info["ros2_periods"]
    assert 500 < quiet < 1000
    # the other periods (the impact and the legs' ringing) took several ROS34PW2 steps each
    assert result.info["accepted_steps"] - quiet > 2 * (1000 - quiet)
    short = run_drop(integrator="ros34pw2", duration=DURATION)
    assert np.max(np.abs(short.channels["Bl_z"] - reference.channels["Bl_z"])) < 5e-4


@pytest.mark.parametrize("integrator", ROSENBROCK_W)
def test_rosenbrock_w_per_period_path_equals_the_compiled_loop(integrator):
    """Stepper.advance (used when the motor law is not compiled) runs the same integrator, its step
    carried across periods the same way, as the whole-run C loop."""
    from archimede_sim.model.integrators import Stepper
    from archimede_sim.studies.scenarios import drop_model, simulate

    model, x0 = drop_model()
    compiled = simulate(model, x0, 0.3, integrator=integrator, motors=False)
    model, x0 = drop_model()
    model.set_motor_drive(np.zeros(8), np.zeros(8))
    stepper, x = Stepper(model, integrator), x0.copy()
    for k in range(300):
        t = k * 1e-3
        stepper.advance(x, t, t + 1e-3)
    # period k from k T to k T + T, as the C loop does (not to (k + 1) T, a bit away, which the impact
    # amplified to 4.5 % more steps on one path): the same computation to the last bit
    np.testing.assert_array_equal(x, compiled.states[-1])
    assert stepper.stats[0] == compiled.info["accepted_steps"]
    assert stepper.stats[1] == compiled.info["rejected_steps"]


def test_bad_solver_settings_are_named():
    with pytest.raises(ValueError, match="integrator"):
        run_drop(integrator="euler", duration=0.01)
    with pytest.raises(ValueError, match="rtol"):
        run_drop(rtol=0.0, duration=0.01)
    with pytest.raises(ValueError, match="attitude"):
        run_drop("upside_down", duration=0.01)
    with pytest.raises(ValueError, match="duration"):
        run_drop(duration=-1.0)
