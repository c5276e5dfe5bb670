"""The blind proof's ceiling (archimede_fidelity.transfer): a change read noise-free, and the
catalog candidate that comes closest to it on the model as described."""

import math

import pytest

from archimede_description import load_rover
from archimede_fidelity import generator, transfer
from archimede_fidelity.candidates import CANDIDATES, select

ROVER = load_rover()
ONE = ("horizontal",)
SOFT = {"stiffness_factor": 0.1, "damping_factor": 1.0}


@pytest.fixture(scope="module")
def soft_floor():
    return transfer.effect_change("own", "soft_floor", SOFT, ROVER, ONE)


def test_a_change_carries_onto_itself_exactly_and_not_onto_another(soft_floor):
    """The transfer error is 0 for the same change and large for another one; no change at all
    has none to carry."""
    assert transfer.distance(soft_floor) > 100.0  # a 10 x softer floor sinks the rover by mm
    assert transfer.transfer_error(soft_floor, soft_floor) == 0.0
    slippery = transfer.effect_change("own", "low_friction", {"factor": 0.3}, ROVER, ONE)
    assert transfer.transfer_error(soft_floor, slippery) > 0.5
    nothing = {att: {c: 0.0 * x for c, x in chans.items()} for att, chans in soft_floor.items()}
    assert math.isinf(transfer.transfer_error(nothing, soft_floor))


def test_the_oracle_names_the_candidate_whose_change_it_is(soft_floor):
    """A softer floor made by the generator's own form is closest to the catalog's ground contact,
    not to more joint damping or a payload; refined from its coarse grid point, the ground contact
    explains nearly all of it."""
    names = ["ground_contact", "module_damping", "payload"]
    changes = transfer.candidate_changes(select(names), ONE, points=3)
    assert [len(changes[n]) for n in names] == [9, 3, 27]
    grid = transfer.oracle(soft_floor, changes)
    assert grid[0]["name"] == "ground_contact" and not grid[0]["refined"]
    [ranking] = transfer.refined_oracles([soft_floor], changes, keep=1, runs=16)
    assert ranking[0]["name"] == "ground_contact" and ranking[0]["refined"]
    assert ranking[0]["share_left"] < 0.1 < 0.5 < grid[0]["share_left"] < ranking[1]["share_left"]


def test_the_grid_spans_each_range_evenly_in_its_own_scale():
    damping = [p["damping"] for p in transfer.grid(CANDIDATES["module_damping"], 3)]
    assert damping == pytest.approx([1e-3, math.sqrt(1e-3), 1.0])  # log: even in decades
    scale = [p["scale"] for p in transfer.grid(CANDIDATES["preload_scale"], 3)]
    assert scale == pytest.approx([0.4, 1.0, 1.6])
    assert len(transfer.grid(CANDIDATES["payload"])) == transfer.GRID_POINTS[3] ** 3


def test_case_magnitudes_are_the_ones_a_case_is_made_with():
    *_, answer = generator.make_case("c", "own", "payload", 77, ROVER)
    assert answer["magnitudes"] == generator.case_magnitudes("payload", 77)
    assert generator.case_magnitudes("payload", 78) != generator.case_magnitudes("payload", 77)
