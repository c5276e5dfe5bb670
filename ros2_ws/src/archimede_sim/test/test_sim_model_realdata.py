"""The horizontal drop against the real prototype's left bogie pin (paper eq. 10, 11).

(a) nominal model: Table 1, ground friction on, steer and drive motors holding.
(b) the authors' drop-script configuration: friction off, module damping 0.01 / 0.005 N m s/rad,
    initial bogie angle 0.0189 rad.
"""


import pytest

from archimede_sim.studies.metrics import drop_indices, marker_offset
from archimede_sim.studies.reference import LEFT_PIN_DROP, load_reference
from archimede_sim.studies.scenarios import run_drop

REFERENCE = LEFT_PIN_DROP


@pytest.fixture(scope="module")
def reference():
    return load_reference(REFERENCE)


@pytest.fixture(scope="module")
def indices(reference):
    """Per configuration: the indices of B_l itself and of the marker placed by the release heights."""
    out = {}
    for name, authors in (("a", False), ("b", True)):
        result = run_drop("horizontal", authors_config=authors, duration=1.2)
        t, z = result.t, result.channels["Bl_z"]
        offset = marker_offset(t, z, reference.t, reference.z)
        out[name] = drop_indices(t, z, reference.t, reference.z)
        out[name + "_marker"] = drop_indices(t, z, reference.t, reference.z, marker_offset=offset)
    return out


def test_authors_configuration_matches_the_prototype(indices):
    b, marker = indices["b"], indices["b_marker"]
    assert abs(b.deflection_error) < 0.15
    assert marker.deflection_error == pytest.approx(b.deflection_error, abs=1e-9)  # a difference
    # The filmed marker hangs a few millimetres below the model's B_l before the release; placed
    # there, the rest height is within 1 % (the paper's SA model: 0.7 %). B_l itself rests high by
    # about that offset (docs/sim-model.md).
    assert 0.002 < marker.marker_offset < 0.010
    assert abs(marker.at_rest_error) < 0.01
    assert abs(b.at_rest_error) < 0.035


def test_nominal_friction_stiffens_the_landing(indices):
    """Friction on locked wheels keeps the legs from splaying: far less deflection than measured,
    and than the frictionless configuration; the rest height is the same as (b)'s (legs straight)."""
    a, b = indices["a"], indices["b"]
    assert a.deflection < 0.6 * b.deflection
    assert a.deflection_error < -0.3
    assert a.at_rest == pytest.approx(b.at_rest, abs=1e-3)
    assert abs(indices["a_marker"].at_rest_error) < 0.01
