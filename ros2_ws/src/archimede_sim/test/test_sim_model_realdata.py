"""The horizontal drop against the real prototype's left bogie pin (paper eq. 10, 11).

(a) nominal model: Table 1, ground friction on, steer and drive motors holding.
(b) the authors' drop-script configuration: friction off, module damping 0.01 / 0.005 N m s/rad,
    initial bogie angle 0.0189 rad.
"""

from pathlib import Path

import pytest

from archimede_sim.metrics import drop_indices, load_reference
from archimede_sim.scenarios import run_drop

REFERENCE = (Path(__file__).resolve().parent.parent / "archimede_sim" / "data" / "drop-test-experiment"
             / "pin1_y_proc_valid.csv")


@pytest.fixture(scope="module")
def reference():
    return load_reference(REFERENCE)


@pytest.fixture(scope="module")
def indices(reference):
    out = {}
    for name, authors in (("a", False), ("b", True)):
        result = run_drop("horizontal", authors_config=authors, integrator="implicit_euler", duration=1.2)
        out[name] = drop_indices(result.t, result.channels["Bl_z"], reference.t, reference.z)
    return out


def test_authors_configuration_matches_the_prototype(indices):
    b = indices["b"]
    assert abs(b.deflection_error) < 0.15
    # The paper's own SA model reached 0.7 %; this model settles 1-2 % high (see docs/sim-model.md).
    assert abs(b.at_rest_error) < 0.025


def test_nominal_friction_stiffens_the_landing(indices):
    """Friction on locked wheels keeps the legs from splaying: far less deflection than measured,
    and than the frictionless configuration; the rest height stays within a few per cent."""
    a, b = indices["a"], indices["b"]
    assert a.deflection < 0.6 * b.deflection
    assert a.deflection_error < -0.3
    assert abs(a.at_rest_error) < 0.05
