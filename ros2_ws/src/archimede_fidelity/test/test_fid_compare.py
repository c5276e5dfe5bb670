"""The comparison's fast paths give the answers of the slow ones: the set-up change held within its
limits against a general bounded minimiser, and the coarse-then-fine shift search against the full
grid, on real runs of generated drops."""

import numpy as np
import pytest
from scipy.optimize import minimize

from archimede_description import load_rover
from archimede_fidelity import compare, generator
from archimede_fidelity.candidates import CANDIDATES
from archimede_fidelity.compare import _bounded_change
from archimede_fidelity.diagnosis import drop_runner, initial_conditions, set_up_fit
from archimede_sim.studies.scenarios import DROP_ATTITUDES

ROVER = load_rover()
PAYLOAD = {"mass": 0.3, "dx": 0.02, "dy": 0.0, "dz": 0.02, "box": [0.1, 0.08, 0.04]}
CHANGES = (("payload", {"mass": 0.1, "dx": 0.0, "dy": 0.0}), ("module_damping", {"damping": 0.3}))


@pytest.mark.parametrize("k", [1, 2, 3])
def test_the_set_up_change_within_its_limits_is_the_bounded_minimum(k):
    """Random positive-definite normal equations whose free optimum is often beyond the limits:
    the exact enumeration agrees with L-BFGS-B on the same bounded quadratic."""
    rng = np.random.default_rng(k)
    for _ in range(60):
        a = rng.normal(size=(k, k))
        prior = rng.uniform(0.5, 4.0, k)
        normal = a @ a.T + np.diag(prior)
        rhs = rng.normal(scale=6.0, size=k)
        limit = compare.SET_UP_LIMIT / np.sqrt(prior)
        got = _bounded_change(normal, rhs, prior)
        ref = minimize(
            lambda x, n=normal, r=rhs: 0.5 * x @ n @ x + r @ x,
            np.zeros(k),
            jac=lambda x, n=normal, r=rhs: n @ x + r,
            method="L-BFGS-B",
            bounds=list(zip(-limit, limit, strict=True)),
            options={"ftol": 1e-15, "gtol": 1e-12},
        ).x
        assert got == pytest.approx(ref, abs=1e-5), (normal, rhs, prior)


def test_the_coarse_then_fine_shift_search_finds_the_full_grids_shift(monkeypatch):
    """Generated drops in both set-ups, the model as described and two changed ones, the set-up
    fitted: the shift and chi^2 are the full grid's (SHIFT_COARSE 1 is every grid point)."""
    rows = []
    for attitude, seed in (("horizontal", 5), ("skewed", 6)):
        rng = np.random.default_rng(seed)
        z, chi, psi = DROP_ATTITUDES[attitude]
        nominal = {"G_z": z, "pitch": -chi, "roll": psi}
        tol = generator.TOLERANCE
        init = {k: v + rng.uniform(-tol[k], tol[k]) for k, v in nominal.items()}
        t, ch = generator.simulate("own", "payload", PAYLOAD, init, ROVER)
        rec = generator.film(t, ch, rng, nominal, attitude)
        setting = compare.setting_for(rec, gravity=ROVER.ground.gravity, window_end=1.0)
        start = initial_conditions(rec, setting)
        run = drop_runner(attitude, {k: v["value"] for k, v in start.items()}, 1.0)
        slopes = set_up_fit(attitude, start, 1.0, None, None, setting.channels)
        for name, values in CHANGES:
            variant = CANDIDATES[name].variant(ROVER, values)
            t_sim, raw = run(variant)
            nuisances = slopes(variant)
            fast = setting.compare_run(t_sim, raw, nuisances)
            monkeypatch.setattr(compare, "SHIFT_COARSE", 1)
            full = setting.compare_run(t_sim, raw, nuisances)
            monkeypatch.undo()
            rows.append((fast.shift, full.shift, fast.chi2, full.chi2))
    for fast_shift, full_shift, fast_chi2, full_chi2 in rows:
        assert fast_shift == pytest.approx(full_shift, abs=1e-9), rows
        assert fast_chi2 == pytest.approx(full_chi2, rel=1e-9), rows
