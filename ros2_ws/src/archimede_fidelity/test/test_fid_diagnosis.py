"""Diagnoses of small concealed-effect cases: made by the generator (effects written apart from the
catalog), diagnosed from the recording alone, the answer compared last. Few candidates each, so
that every test runs in seconds; bench/bench_fidelity_blind.py is the full blind proof."""

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_fidelity import generator
from archimede_fidelity.candidates import select
from archimede_fidelity.diagnosis import run_diagnosis

ROVER = load_rover()
NOMINAL = {"G_z": 0.281, "pitch": -0.039, "roll": 0.0042}


def _case(simulator, effect, p, seed, initial=None):
    rng = np.random.default_rng(seed)
    init = {k: v + rng.uniform(-generator.TOLERANCE[k], generator.TOLERANCE[k]) for k, v in NOMINAL.items()}
    t, ch = generator.simulate(simulator, effect, p, initial or init, ROVER)
    return generator.film(t, ch, rng, NOMINAL)


def test_a_drop_with_nothing_changed_is_nothing_missing():
    rec = _case("own", "none", {}, 11)
    report = run_diagnosis(
        rec, select(["payload", "module_damping", "s_structure_backlash"]), rover=ROVER, rounds=1, budget=6
    )
    assert report["named"] is None
    assert report["verdict"].startswith("nothing missing"), report["verdict"]
    assert report["baseline"]["reduced_chi2"] < 1.5


def test_a_concealed_payload_is_named_with_its_mass_within_20_percent():
    p = {"mass": 0.4, "dx": 0.02, "dy": -0.01, "dz": 0.02, "box": [0.1, 0.08, 0.04]}
    rec = _case("own", "payload", p, 12)
    report = run_diagnosis(
        rec, select(["payload", "preload_scale", "s_structure_backlash"]), rover=ROVER, rounds=1, budget=12
    )
    assert report["named"] == "payload", report["verdict"]
    fit = report["rounds"][0]["fit"]
    assert fit["values"]["mass"] == pytest.approx(0.4, rel=0.2)
    low, high = fit["intervals"]["mass"]
    assert low < fit["values"]["mass"] < high
    assert report["final"]["reduced_chi2"] < report["baseline"]["reduced_chi2"] / 3


def test_a_difference_no_candidate_explains_is_said_to_be_unexplained():
    """A heavy payload diagnosed with a catalog that lacks anything like it: no candidate is named
    as the cause, and what is left is shown rather than absorbed."""
    p = {"mass": 0.5, "dx": 0.0, "dy": 0.0, "dz": 0.02, "box": [0.1, 0.08, 0.04]}
    rec = _case("own", "payload", p, 13)
    report = run_diagnosis(rec, select(["steer_hub_compliance"]), rover=ROVER, rounds=1, budget=6)
    assert report["verdict"].startswith("not explained by the catalog"), report["verdict"]
    assert "left" in report["verdict"] and "phase" in report["verdict"]


def test_a_calibrated_baseline_absorbs_the_independent_rigs_form():
    """A drop of the independent MuJoCo rig with nothing changed: against the model as described
    its other contact and spring forms look like missing physics; calibrated on two other nominal
    drops of the same rig, nothing is missing."""
    rec, cal1, cal2 = (_case("mujoco", "none", {}, seed) for seed in (21, 22, 23))
    plain = run_diagnosis(rec, select(["module_damping"]), rover=ROVER, rounds=1, budget=4)
    assert plain["baseline"]["reduced_chi2"] > 5.0  # the form difference, many sigma
    calibrated = run_diagnosis(rec, select(["module_damping"]), rover=ROVER, rounds=1, budget=4,
                               calibrations=[cal1, cal2], calibration_rounds=1)
    assert calibrated["named"] is None
    assert calibrated["verdict"].startswith("nothing missing"), calibrated["verdict"]
    assert calibrated["calibration"]["floor"] is not None
    # where it was released against its calibrations, in the report (reach.py)
    release = calibrated["calibration"]["release"]
    assert release["number"] in ("pitch", "roll") and release["ratio"] > 0.0, release


def _set_up_fits(height: float):
    """A nominal own drop released `height` above the scenario's, compared with the set-up held
    fixed and fitted: (fixed, fitted, the scenario's height less the nominal)."""
    from archimede_fidelity import compare as cmp
    from archimede_fidelity import diagnosis
    from archimede_sim.model.extensions import Variant

    rng = np.random.default_rng(31)
    t, ch = generator.simulate("own", "none", {}, {**NOMINAL, "G_z": NOMINAL["G_z"] + height}, ROVER)
    rec = generator.film(t, ch, rng, NOMINAL)
    setting = cmp.setting_for(rec, gravity=ROVER.ground.gravity, window_end=generator.DURATION)
    start = diagnosis.initial_conditions(rec, setting)
    values = {k: v["value"] for k, v in start.items()}
    run = diagnosis.drop_runner(rec.scenario.attitude, values, generator.DURATION, None, None)
    slopes = diagnosis.set_up_fit(
        rec.scenario.attitude, start, generator.DURATION, None, None, setting.channels
    )
    t_run, raw = run(Variant())
    fixed = setting.compare_run(t_run, raw)
    fitted = setting.compare_run(t_run, raw, slopes(Variant()))
    return fixed, fitted, values["G_z"] - NOMINAL["G_z"], start["G_z"]["sigma"]


def test_a_release_set_up_high_is_fitted_as_set_up_not_left_as_a_difference():
    """A nominal drop released 1.2 mm above the scenario's height (within its +-1.5 mm tolerance):
    held fixed, the set-up leaves a difference after the impact that reads as physics; fitted with
    the run, the height comes out within its interval of the true 1.2 mm and the chi^2 drops."""
    fixed, fitted, offset, _ = _set_up_fits(1.2e-3)
    change, sigma = fitted.nuisances["G_z"]
    assert abs(change + offset - 1.2e-3) < max(2 * sigma, 3e-4), (change, sigma, offset)
    assert fitted.chi2 < 0.7 * fixed.chi2, (fitted.chi2, fixed.chi2)


def test_a_release_beyond_its_tolerance_moves_the_set_up_only_to_its_limit():
    """Released 5 mm high, more than three times the tolerance: the set-up goes to its limit (two
    prior sigmas) and no further, however much the data would pull it; the rest is left to be seen."""
    _, fitted, _, prior = _set_up_fits(5e-3)
    change, _ = fitted.nuisances["G_z"]
    assert 1.9 * prior < change <= 2.0 * prior * (1 + 1e-6), (change, prior)
    assert fitted.reduced > 1.5  # what the set-up may not take is left as a difference
