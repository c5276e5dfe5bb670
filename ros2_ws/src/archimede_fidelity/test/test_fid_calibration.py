"""Candidates fitted on a calibrated model: their numbers build on the model as it stands."""

import pytest

from archimede_description import load_rover
from archimede_fidelity import identify
from archimede_fidelity.candidates import CANDIDATES
from archimede_sim.model.extensions import Variant

ROVER = load_rover()


def test_a_candidate_is_fitted_relative_to_the_calibrated_model():
    """Calibrated as a lighter chassis with stronger preloads, the model keeps both when a payload
    or a preload scale is tried: a candidate's numbers build on the model as it stands, not on the
    description (else the payload fitted is partly the calibration's missing mass put back, and a
    preload scale is not the rig's change)."""
    m0 = ROVER.s_structure.preload["fl"].tau_1.m0
    ev = identify.Evaluator(lambda v: None, ROVER, None)
    ev.base = Variant(
        overrides={"chassis.mass": ROVER.chassis.mass - 0.2, "s_structure.preload.fl.tau_1.m0": m0 * 1.2}
    )
    payload = ev.variant(CANDIDATES["payload"], {"mass": 0.1, "dx": 0.0, "dy": 0.0})
    assert payload.overrides["chassis.mass"] == pytest.approx(ROVER.chassis.mass - 0.1)
    assert payload.extension_values["centre_of_mass_offset.mass"] == pytest.approx(ROVER.chassis.mass - 0.1)
    scaled = ev.variant(CANDIDATES["preload_scale"], {"scale": 0.5})
    assert scaled.overrides["s_structure.preload.fl.tau_1.m0"] == pytest.approx(m0 * 0.6)
    ev.base = Variant()  # nothing re-tuned: the description itself
    assert ev.variant(CANDIDATES["payload"], {"mass": 0.1, "dx": 0.0, "dy": 0.0}).overrides[
        "chassis.mass"
    ] == pytest.approx(ROVER.chassis.mass + 0.1)
