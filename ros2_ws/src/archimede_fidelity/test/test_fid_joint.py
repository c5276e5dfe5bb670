"""Several recordings of the same rig and change, diagnosed as one (archimede_fidelity.joint): each
recording keeps its own set-up, shift and offsets, the physics is shared, and candidates are ranked
by how well their numbers carry from one recording to the other."""

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_fidelity import generator
from archimede_fidelity.candidates import select
from archimede_fidelity.diagnosis import run_diagnosis
from archimede_fidelity.identify import Score, Trial, cross_validated_chi2

ROVER = load_rover()


def _score(name, parts):
    cand = select([name])[0]
    return Score(cand, [Trial({}, sum(p), 0.0, 0.0, tuple(p)) for p in parts])


def test_a_look_alike_that_fits_each_recording_with_other_numbers_loses_on_cross_validation():
    """In-sample the look-alike's best trial is better (26 against 30); but its numbers fitted on
    one recording predict the other badly (25 each), the consistent candidate's do not (15 each)."""
    consistent = _score("payload", [(15.0, 15.0), (40.0, 45.0)])
    look_alike = _score("preload_scale", [(1.0, 25.0), (25.0, 1.0), (40.0, 40.0)])
    assert look_alike.best.chi2 < consistent.best.chi2
    assert cross_validated_chi2(consistent, 2) == pytest.approx(30.0)
    assert cross_validated_chi2(look_alike, 2) == pytest.approx(50.0)
    # a trial without every recording's chi^2 (one recording diagnosed) is not cross-validated
    assert cross_validated_chi2(_score("payload", [(3.0,)]), 2) is None


def _recording(effect, p, attitude, seed):
    from archimede_sim.studies.scenarios import DROP_ATTITUDES

    rng = np.random.default_rng(seed)
    z, chi, psi = DROP_ATTITUDES[attitude]
    nominal = {"G_z": z, "pitch": -chi, "roll": psi}
    init = {k: v + rng.uniform(-generator.TOLERANCE[k], generator.TOLERANCE[k]) for k, v in nominal.items()}
    t, ch = generator.simulate("own", effect, p, init, ROVER)
    return generator.film(t, ch, rng, nominal, attitude)


def test_a_payload_dropped_in_two_set_ups_is_named_from_both_with_each_its_own_set_up():
    """A concealed payload dropped horizontal and skewed: diagnosed jointly, it is named, its mass
    within 20 % with an interval around it, the support is the cross-validated one, and each
    recording keeps its own filmed-point offsets (the generator draws them apart)."""
    p = {"mass": 0.35, "dx": 0.03, "dy": -0.02, "dz": 0.02, "box": [0.1, 0.08, 0.04]}
    flat, skewed = _recording("payload", p, "horizontal", 41), _recording("payload", p, "skewed", 42)
    report = run_diagnosis(
        flat, select(["payload", "preload_scale"]), rover=ROVER, rounds=1, budget=6, also=[(skewed, [])]
    )
    assert report["named"] == "payload", report["verdict"]
    assert report["rounds"][0]["decision"]["cross_validated"]
    fit = report["rounds"][0]["fit"]
    assert fit["values"]["mass"] == pytest.approx(0.35, rel=0.2)
    low, high = fit["intervals"]["mass"]
    assert low < fit["values"]["mass"] < high
    parts = report["final"]["recordings"]
    assert len(parts) == 2 and report["settings"]["attitudes"] == ["horizontal", "skewed"]
    left = [part["offsets"]["left_pin_z"]["value"] for part in parts]
    assert abs(left[0] - left[1]) > 1e-3, left
    # each recording fitted within its noise by the one set of numbers
    assert all(part["reduced_chi2"] < 3.0 for part in parts), [part["reduced_chi2"] for part in parts]


def test_a_difference_no_candidate_explains_is_shown_per_recording():
    """A heavy payload diagnosed jointly with a catalog that lacks anything like it: not explained,
    and what is left is shown for each recording, named by its number."""
    p = {"mass": 0.5, "dx": 0.0, "dy": 0.0, "dz": 0.02, "box": [0.1, 0.08, 0.04]}
    flat, skewed = _recording("payload", p, "horizontal", 43), _recording("payload", p, "skewed", 44)
    report = run_diagnosis(
        flat, select(["steer_hub_compliance"]), rover=ROVER, rounds=1, budget=4, also=[(skewed, [])]
    )
    assert report["verdict"].startswith("not explained by the catalog"), report["verdict"]
    assert "#1 left_pin_z" in report["verdict"] and "#2 left_pin_z" in report["verdict"], report["verdict"]


def _part(rec, floor):
    from archimede_fidelity import compare, joint
    from archimede_fidelity.diagnosis import drop_runner, initial_conditions

    setting = compare.setting_for(rec, gravity=ROVER.ground.gravity, window_end=1.0, floor=floor)
    init = initial_conditions(rec, setting)
    values = {k: v["value"] for k, v in init.items()}
    return joint.Part(drop_runner(rec.scenario.attitude, values, 1.0), setting)


def test_each_recording_is_held_to_its_own_floor_not_to_the_mean_of_the_floors():
    """A small payload shows on the horizontal drop (its calibrations repeat within the noise,
    floor 1) but not on the skewed one (a floor of 12). The joint chi^2/N is under 1.5 times the
    mean floor, which the former rule called a match; held to its own floor the horizontal drop
    does not match, so with nothing supported the verdict is "not explained", not "nothing
    missing". The same drops with the floors the other way round match: the rule is per recording,
    not merely stricter."""
    from archimede_fidelity import identify, joint

    p = {"mass": 0.04, "dx": 0.0, "dy": 0.0, "dz": 0.0, "box": [0.1, 0.08, 0.04]}
    flat, skewed = _recording("payload", p, "horizontal", 45), _recording("none", {}, "skewed", 46)
    comp = joint.JointEvaluator([_part(flat, 1.0), _part(skewed, 12.0)], ROVER).compare()
    first, second = (part.reduced for part in comp.parts)
    assert identify.NOISE_MATCH < first < identify.NOISE_MATCH * 12.0, first
    assert second < identify.NOISE_MATCH, second
    assert comp.reduced <= identify.NOISE_MATCH * comp.setting.floor  # the mean-floor rule's match
    assert not identify.matches(comp)
    decision = identify.rank([], comp)
    assert decision["verdict"] == "unexplained", decision
    swapped = joint.JointEvaluator([_part(flat, 12.0), _part(skewed, 1.0)], ROVER).compare()
    assert identify.matches(swapped)
    assert identify.rank([], swapped)["verdict"] == "nothing"
    assert "recording 2, at most 1.50" in identify.match_text(swapped)


def test_a_drop_within_its_calibrations_spread_is_nothing_missing_and_beyond_it_not_explained():
    """A floor above the noise is one draw of the drop-to-drop spread (three release numbers): a
    nominal drop may read several times its excess. The same drop (chi^2/N r) with no candidate
    supported: against a floor whose excess is a third of r's, within the spread, "nothing
    missing", said as such; against a floor just above the noise (r's excess is 30 times its) not
    explained. A floor at or below the noise spreads nothing: 1.5 is the match level."""
    from archimede_fidelity import identify, joint

    p = {"mass": 0.04, "dx": 0.0, "dy": 0.0, "dz": 0.0, "box": [0.1, 0.08, 0.04]}
    flat = _recording("payload", p, "horizontal", 45)
    r = joint.JointEvaluator([_part(flat, None)], ROVER).compare().parts[0].reduced
    assert r > 2.0 * identify.NOISE_MATCH, r  # beyond the noise either way
    wide = joint.JointEvaluator([_part(flat, 1.0 + (r - 1.0) / 3.0)], ROVER).compare()
    narrow = joint.JointEvaluator([_part(flat, 1.0 + (r - 1.0) / 30.0)], ROVER).compare()
    assert not identify.matches(wide) and not identify.matches(narrow)
    assert identify.within_spread(wide) and not identify.within_spread(narrow)
    assert identify.rank([], narrow)["verdict"] == "unexplained"
    decision = identify.rank([], wide)
    assert decision["verdict"] == "nothing", decision
    assert "drop-to-drop spread" in identify._text(decision, [], wide)
    # never past what the closing verdict calls unexplained, and no spread under the noise
    assert identify.spread_level(wide.parts[0]) <= identify.UNEXPLAINED * wide.parts[0].setting.floor
    quiet = joint.JointEvaluator([_part(flat, 0.9)], ROVER).compare()
    assert identify.spread_level(quiet.parts[0]) == identify.match_level(quiet.parts[0])


def test_within_the_spread_even_a_supported_candidate_is_not_named():
    """The payload itself, at its true mass, fits the drop above: its support is far above the
    threshold (it is measured against the noise). Against the wide floor the drop is within what a
    repeated nominal drop differs by, so that fit is no evidence: "nothing missing", the candidate
    said beside it; against the narrow floor it is named."""
    from archimede_fidelity import identify, joint
    from archimede_fidelity.candidates import CANDIDATES

    p = {"mass": 0.04, "dx": 0.0, "dy": 0.0, "dz": 0.0, "box": [0.1, 0.08, 0.04]}
    flat = _recording("payload", p, "horizontal", 45)
    r = joint.JointEvaluator([_part(flat, None)], ROVER).compare().parts[0].reduced
    payload, values = CANDIDATES["payload"], {"mass": 0.04, "dx": 0.0, "dy": 0.0}
    for floor, named in ((1.0 + (r - 1.0) / 3.0, None), (1.0 + (r - 1.0) / 30.0, "payload")):
        evaluator = joint.JointEvaluator([_part(flat, floor)], ROVER)
        current, fit = evaluator.compare(), evaluator.compare(payload, values)
        trial = identify.Trial(values, fit.chi2, fit.shift, 0.0, fit.part_chi2)
        score = identify.Score(payload, [trial], fit)
        decision = identify.rank([score], current)
        assert score.support > identify.SUPPORT, score.support
        assert decision["candidate"] == named, decision
        if named is None:
            assert decision["verdict"] == "nothing"
            assert "payload fits it closer" in identify._text(decision, [score], current)


def test_a_drop_released_beyond_its_calibrations_may_differ_by_more_than_their_floor():
    """The drop above against a floor within the noise, as two calibrations released 1 mrad apart
    give it: not explained. The same calibrations 8 mrad away in roll, with a model-form excess
    beyond the drop's own: within what a nominal drop released there may read, "nothing missing",
    saying where it was released; with the drop released between them, still not explained."""
    import dataclasses

    from archimede_fidelity import identify, joint
    from archimede_fidelity.diagnosis import initial_conditions
    from archimede_fidelity.reach import Reach

    p = {"mass": 0.04, "dx": 0.0, "dy": 0.0, "dz": 0.0, "box": [0.1, 0.08, 0.04]}
    flat = _recording("payload", p, "horizontal", 45)
    part = _part(flat, 1.0)
    init = initial_conditions(flat, part.setting)
    pitch, roll = init["pitch"]["value"], init["roll"]["value"]

    def judged(rolls):
        cals = tuple({"pitch": (pitch, 2e-4), "roll": (roll + d, 2e-4)} for d in rolls)
        reach = Reach(cals, form_excess=20.0).at(init)
        setting = dataclasses.replace(part.setting, reach=reach)
        return joint.JointEvaluator([joint.Part(part.run, setting)], ROVER).compare()

    quiet = joint.JointEvaluator([part], ROVER).compare()
    r = quiet.parts[0].reduced
    assert 2.0 * identify.NOISE_MATCH < r < 20.0, r
    assert identify.rank([], quiet)["verdict"] == "unexplained"
    beyond = judged((0.0075, 0.0085))
    decision = identify.rank([], beyond)
    assert decision["verdict"] == "nothing", (decision, identify.spread_level(beyond.parts[0]))
    assert "released 8.0 mrad in roll" in identify._text(decision, [], beyond)
    between = judged((-0.004, 0.004))
    assert identify.rank([], between)["verdict"] == "unexplained"
