"""A recording released beyond its calibrations (archimede_fidelity.reach): the spread a nominal
drop may show there, from the release states the recordings measured."""

import pytest

from archimede_fidelity.identify import NOISE_MATCH
from archimede_fidelity.reach import Reach, from_calibrations, release_state

QUIET_EXCESS = NOISE_MATCH - 1.0  # what identify passes: a pair within the noise may hide this


def _initial(pitch, roll, sigma=2e-4, source="recorded (12 free-fall samples)"):
    return {
        "G_z": {"value": 0.281, "sigma": 7.5e-4, "source": "scenario"},
        "pitch": {"value": pitch, "sigma": sigma, "source": source},
        "roll": {"value": roll, "sigma": sigma, "source": source},
    }


def _summary(pitch, roll, reduced):
    return {"initial": _initial(pitch, roll), "reduced_chi2": reduced}


CALS = [_summary(-0.040, 0.008, 4.3), _summary(-0.039, 0.009, 3.3)]  # 1 mrad apart, form excess 2.3


def test_only_what_the_recording_measured_is_a_release_state():
    state = release_state(_initial(-0.04, 0.008))
    assert state == {"pitch": (-0.04, 2e-4), "roll": (0.008, 2e-4)}  # the scenario's height is not measured
    assert release_state(_initial(-0.04, 0.008, source="scenario")) == {}


def test_a_recording_between_its_calibrations_widens_nothing():
    reach = from_calibrations(CALS).at(_initial(-0.0395, 0.0085))
    assert reach.ratio()[0] < 1.0
    assert reach.excess(0.9, QUIET_EXCESS) == 0.0


def test_beyond_them_the_pair_excess_grows_as_the_square_of_the_distance_up_to_the_form_excess():
    """1.5 mrad in roll from their mean, 1 mrad apart: 1.5^2 times the quiet excess (the pair
    repeats within the noise); 8.5 mrad out: at most the form excess; the number said is roll."""
    near = from_calibrations(CALS).at(_initial(-0.0395, 0.0100))
    ratio, name, distance, spacing = near.ratio()
    assert name == "roll" and ratio == pytest.approx(1.5) and spacing == pytest.approx(1e-3)
    assert near.summary() == {"ratio": ratio, "number": "roll", "distance": distance, "spacing": spacing,
                              "form_excess": pytest.approx(2.3)}
    assert near.excess(0.9, QUIET_EXCESS) == pytest.approx(QUIET_EXCESS * 1.5**2)
    assert near.excess(1.2, QUIET_EXCESS) == pytest.approx(QUIET_EXCESS * 1.5**2)  # under the quiet excess
    assert near.excess(1.8, QUIET_EXCESS) == pytest.approx(0.8 * 1.5**2)
    far = from_calibrations(CALS).at(_initial(-0.0395, 0.0)).excess(0.9, QUIET_EXCESS)
    assert far == pytest.approx(3.3 - 1.0)  # the lesser of the calibrations' chi^2/N, less the noise's 1
    assert "8.5 mrad in roll" in from_calibrations(CALS).at(_initial(-0.0395, 0.0)).describe()


def test_two_calibrations_released_alike_do_not_make_every_distance_infinite():
    """Released 0.1 mrad apart with 0.2 mrad sigmas: the spacing taken is twice the sigma."""
    alike = [_summary(-0.040, 0.008, 4.0), _summary(-0.040, 0.0081, 4.0)]
    reach = from_calibrations(alike).at(_initial(-0.040, 0.0092))
    assert reach.ratio()[0] == pytest.approx((0.0092 - 0.00805) / 4e-4)


def test_a_model_that_matches_its_calibrations_widens_nothing_however_far_out():
    """The own simulator's calibrations read chi^2/N under 1 against its own model: no form excess."""
    matched = [_summary(-0.040, 0.008, 0.8), _summary(-0.039, 0.009, 1.1)]
    assert from_calibrations(matched).at(_initial(-0.035, -0.004)).excess(0.9, QUIET_EXCESS) == 0.0


def test_one_calibration_has_no_reach_and_a_recording_without_attitude_none():
    assert from_calibrations(CALS[:1]) is None
    blind = Reach(from_calibrations(CALS).calibrations, 2.3).at(_initial(-0.03, 0.0, source="scenario"))
    assert blind.ratio()[0] == 0.0 and blind.excess(0.9, QUIET_EXCESS) == 0.0
