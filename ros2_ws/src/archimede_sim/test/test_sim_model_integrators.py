"""Every integrator reproduces a tight-tolerance reference of the drop; bad inputs are named."""

import numpy as np
import pytest

from archimede_sim.scenarios import run_drop

DURATION = 0.35  # free fall, impact, deepest deflection and rebound


@pytest.fixture(scope="module")
def reference():
    return run_drop(integrator="dopri5", rtol=1e-8, atol=1e-10, duration=DURATION)


@pytest.mark.parametrize("integrator, tolerance", [
    ("dopri5", 5e-4), ("implicit_euler", 5e-4), ("rk4", 5e-4), ("rk45", 1e-3),
])
def test_left_pin_follows_the_reference(reference, integrator, tolerance):
    rtol = 1e-4 if integrator == "dopri5" else 1e-3
    result = run_drop(integrator=integrator, duration=DURATION, rtol=rtol)
    error = np.max(np.abs(result.channels["Bl_z"] - reference.channels["Bl_z"]))
    assert error < tolerance
    assert result.states.shape == (reference.t.size, 46)
    assert len(result.state_names) == 46
    assert result.real_time_factor > 0


def test_bad_solver_settings_are_named():
    with pytest.raises(ValueError, match="integrator"):
        run_drop(integrator="euler", duration=0.01)
    with pytest.raises(ValueError, match="rtol"):
        run_drop(rtol=0.0, duration=0.01)
    with pytest.raises(ValueError, match="attitude"):
        run_drop("upside_down", duration=0.01)
    with pytest.raises(ValueError, match="duration"):
        run_drop(duration=-1.0)
