"""The fidelity tool: locate, diagnose and fit, first on recordings whose missing physics is known
(made by the model itself with an extension switched on), then on the real prototype's drop."""

import math

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_sim import candidates as C
from archimede_sim import fidelity as F
from archimede_sim import identify, metrics
from archimede_sim.cli import default_reference

G = 9.81
FRAME = 0.0091  # s: the real recording's frame interval


def _synthetic_drop(t, touchdown=0.12, depth=0.05, rest=0.2, period=0.25, decay=6.0):
    """Free fall from 0.27 m released at 0, then a damped ring about the rest height."""
    z0 = 0.27
    fall = z0 - 0.5 * G * t**2
    v_td = G * touchdown
    w = 2 * math.pi / period
    s = t - touchdown
    # continuous in height and rate at touchdown: rest + A e^{-decay s} sin(w s + phi)
    h0 = z0 - 0.5 * G * touchdown**2 - rest
    phi = math.atan2(w * h0, -v_td + decay * h0)
    amp = h0 / math.sin(phi)
    ring = rest + amp * np.exp(-decay * s) * np.sin(w * s + phi)
    return np.where(t < touchdown, fall, ring)


def test_phases_of_a_drop_follow_its_shape():
    t = np.arange(0.0, 1.5, FRAME)
    z = _synthetic_drop(t)
    phases = F.drop_phases(t, z, G)
    assert [p.name for p in phases] == list(F.PHASES)
    by = {p.name: p for p in phases}
    assert by["free fall"].end == pytest.approx(0.12, abs=2 * FRAME)  # the first braking
    assert by["compression"].end == pytest.approx(t[np.argmin(z)])
    lowest = int(np.argmin(z))
    assert z[lowest] < z[lowest + 1] and by["rebound"].end > by["compression"].end
    after = (t >= by["rest"].start)
    rest = np.median(z[t > 1.2])
    assert np.all(np.abs(z[after] - rest) <= max(F.SETTLE_BAND, 0.05 * (rest - z.min())) + 1e-12)
    assert by["rest"].start > by["rebound"].end


def test_impact_speed_is_the_falling_speed_just_before_the_braking():
    t = np.arange(0.0, 1.5, FRAME)
    for touchdown in (0.1, 0.12):
        z = _synthetic_drop(t, touchdown=touchdown)
        speed = F.impact_speed(t, z, touchdown + 0.005, 0.009, G)
        assert speed == pytest.approx(G * (touchdown - 0.004), rel=0.01)
        phases = F.drop_phases(t, z, G)
        features = F.drop_features(t, z, phases, FRAME, G)
        assert features["impact_speed"] == pytest.approx(G * (phases[1].start - FRAME), rel=0.01)
        # The early braking: the rate's change over the window after the detected impact.
        fine = np.arange(0.0, 1.5, 1e-5)
        rate = np.gradient(_synthetic_drop(fine, touchdown=touchdown), fine)
        td = phases[1].start
        truth = (np.interp(td + F.EARLY_WINDOW, fine, rate) - np.interp(td, fine, rate)) / F.EARLY_WINDOW
        assert features["early_deceleration"] == pytest.approx(truth, rel=0.15)


def test_compare_recovers_a_known_clock_shift_and_ignores_free_fall():
    t_sim = np.arange(0.0, 1.2, 1e-3)
    z_sim = _synthetic_drop(t_sim)
    t_ref = np.arange(0.004, 1.3, FRAME)
    z_ref = _synthetic_drop(t_ref + 0.0123)  # the recording's clock runs 12.3 ms behind
    comp = F.compare(t_sim, z_sim, t_ref, z_ref, window_end=1.0, gravity=G)
    assert comp.shift == pytest.approx(0.0123, abs=3e-4)
    assert comp.rms < 2e-4
    # A difference confined to free fall leaves the compared error alone and shows in its phase only.
    bent = z_ref + np.where(t_ref + 0.0123 < 0.1, 0.004, 0.0)
    comp2 = F.compare(t_sim, z_sim, t_ref, bent, window_end=1.0, gravity=G, phases=comp.phases)
    assert comp2.rms == pytest.approx(comp.rms, abs=1e-4)
    assert comp2.phase_errors()[0]["rms"] > 0.003


def test_a_held_out_part_stays_out_of_the_cost_and_is_reported_apart():
    t_sim = np.arange(0.0, 1.2, 1e-3)
    z_sim = _synthetic_drop(t_sim)
    t_ref = np.arange(0.004, 1.3, FRAME)
    z_ref = _synthetic_drop(t_ref) + np.where(t_ref >= 0.5, 0.003, 0.0)  # differs only after 0.5 s
    phases = F.drop_phases(t_ref, _synthetic_drop(t_ref), G)
    held = F.compare(t_sim, z_sim, t_ref, z_ref, window_end=1.0, phases=phases, gravity=G, holdout_from=0.5)
    assert held.rms < 2e-4 and held.holdout_rms == pytest.approx(0.003, rel=0.05)
    whole = F.compare(t_sim, z_sim, t_ref, z_ref, window_end=1.0, phases=phases, gravity=G)
    assert whole.rms > 1e-3 and whole.holdout_rms is None


def test_apparent_gravity_sees_a_recording_with_a_wrong_time_base():
    t = np.arange(0.0, 1.5, FRAME)
    z = _synthetic_drop(t)
    phases = F.drop_phases(t, z, G)
    assert F.apparent_gravity(t, z, phases) == pytest.approx(G, rel=1e-3)
    slow = t / 1.02  # a clock 2 % fast: the same fall appears to take 2 % less time
    fast_phases = F.drop_phases(slow, z, G)
    assert F.apparent_gravity(slow, z, fast_phases) == pytest.approx(G * 1.02**2, rel=5e-3)


def test_a_candidate_parameter_outside_its_range_or_an_unknown_name_fails_naming_it():
    with pytest.raises(KeyError, match="bogus"):
        C.select(["drive_train_play", "bogus"])
    with pytest.raises(ValueError, match="gap"):
        C.Parameter("gap", 0.0, 0.1, (0.5,))
    p = C.Parameter("k", 0.1, 10.0, (1.0,), log=True)
    assert p.from_unit(p.to_unit(2.5)) == pytest.approx(2.5) and p.from_unit(0.5) == pytest.approx(1.0)


@pytest.fixture(scope="module")
def rover():
    return load_rover()


def test_known_missing_physics_is_named_and_its_parameters_recovered(rover):
    """A 'recording' made by the model with drive-train play switched on (gap 0.1 rad, 0.5 N m/rad),
    filmed at the real camera's frame rate, 6 mm below the pin, 4 ms late, with 0.2 mm noise: from
    the model without it the tool must name that physics among look-alikes and fit it back."""
    run = F.drop_runner(duration=1.0)
    truth = C.CANDIDATES["drive_train_play"]
    t, z = run(truth.setup(rover, {"gap": 0.1, "stiffness": 0.5}))
    t_rec = np.arange(0.0076, 1.3, FRAME)
    noise = np.random.default_rng(1).normal(0.0, 2e-4, t_rec.size)
    z_rec = np.interp(t_rec - 0.004, t, z) - 0.006 + noise
    offset = metrics.marker_offset(*run(C.Setup()), t_rec, z_rec, G)
    assert offset == pytest.approx(0.006, abs=5e-4)
    evaluator = identify.Evaluator(run, rover, t_rec, z_rec, window_end=1.0, offset=offset,
                            phases=F.drop_phases(t_rec, z_rec, G), gravity=G)
    names = ["steer_hub_compliance", "drive_train_play", "s_structure_backlash", "module_damping"]
    baseline, rounds = identify.improve(evaluator, C.select(names), rounds=1, budget=25)
    (first,) = rounds
    assert first.verdict["candidate"] == "drive_train_play" and first.verdict["kind"] == "extension"
    assert [s.name for s in first.scores][0] == "drive_train_play"
    assert first.fit.rms_after < 1.5 * 2e-4 < 0.1 * baseline.rms
    assert first.fit.values["gap"] == pytest.approx(0.1, rel=0.1)
    assert first.fit.values["stiffness"] == pytest.approx(0.5, rel=0.15)
    assert first.fit.comparison.shift == pytest.approx(-0.004, abs=1e-3)


def test_when_re_tuning_explains_the_difference_no_missing_physics_is_claimed(rover):
    """A 'recording' of the model itself with only its module damping changed: re-tuning c_q must
    win and be fitted back, and no extension may be claimed in any round."""
    run = F.drop_runner(duration=1.0)
    t, z = run(C.Setup(overrides={"s_structure.damping": 0.2}))
    t_rec = np.arange(0.0076, 1.3, FRAME)
    z_rec = np.interp(t_rec, t, z)
    evaluator = identify.Evaluator(run, rover, t_rec, z_rec, window_end=1.0, offset=0.0,
                            phases=F.drop_phases(t_rec, z_rec, G), gravity=G)
    names = ["module_damping", "steer_hub_compliance"]
    baseline, rounds = identify.improve(evaluator, C.select(names), rounds=2, budget=10)
    assert rounds[0].verdict["kind"] == "description"
    assert "re-tune: module_damping" in rounds[0].verdict["text"]
    assert rounds[0].fit.values["damping"] == pytest.approx(0.2, rel=0.1)
    assert all(r.fit is None for r in rounds if r.verdict["kind"] == "extension")


@pytest.fixture(scope="module")
def real_drop(rover):
    """An evaluator factory for the nominal model against the prototype's drop."""
    if default_reference() is None:
        pytest.skip("this install carries no experiment copy")
    ref = metrics.load_reference(default_reference())
    run = F.drop_runner(duration=1.0)
    t, z = run(C.Setup())
    offset = metrics.marker_offset(t, z, ref.t, ref.z, G)
    phases = F.drop_phases(ref.t, ref.z, G)

    def evaluator(holdout: str | None = None):
        holdout_from = next((p.start for p in phases if p.name == holdout), None)
        return identify.Evaluator(run, rover, ref.t, ref.z, window_end=1.0, offset=offset, phases=phases,
                                  gravity=G, holdout_from=holdout_from)

    return ref, evaluator


def test_on_the_real_drop_the_tool_names_a_preload_that_engages_late(real_drop):
    """The nominal model against the prototype's drop (deflection -62 %). The tool must find the
    difference after the impact, name the late-engaging preload as the physics left out (it beats
    every re-tuning, the preload scale included), and its one fitted rate must bring the RMS and
    the paper's deflection index well down while leaving the rest height where it was."""
    ref, evaluator = real_drop
    baseline, rounds = identify.improve(evaluator(), list(C.CANDIDATES.values()), rounds=2, budget=12)
    first = rounds[0]
    assert first.location.worst_phase in ("compression", "rebound")
    assert any("too stiff at impact" in f for f in first.location.findings)
    assert (first.verdict["candidate"], first.verdict["kind"]) == ("preload_rate_softening", "extension")
    rival = max((s for s in first.scores if s.kind == "description"), key=lambda s: s.explained)
    assert rival.name == "preload_scale" and rival.explained < first.scores[0].explained
    final, fitted = identify.outcome(baseline, rounds)
    before, after = F.indices(baseline, ref.t, ref.z, G), F.indices(final, ref.t, ref.z, G)
    assert before["deflection_error"] < -0.5 and abs(after["deflection_error"]) < 0.2
    assert abs(after["at_rest_error"] - before["at_rest_error"]) < 0.002
    assert final.rms < 0.25 * baseline.rms and "preload_rate_softening" in fitted


def test_a_fit_that_predicts_the_held_out_part_worse_is_not_adopted(real_drop):
    """Fitted on the impact and rebound only, every adopted round must predict the unseen settling
    and rest at least as well as the model before it, and a round that does not is reported, not
    adopted. On the prototype the late-engaging preload predicts the unseen part better than the
    model as described."""
    ref, evaluator = real_drop
    candidates = list(C.CANDIDATES.values())
    baseline, rounds = identify.improve(evaluator("settling"), candidates, rounds=3, budget=12)
    held = baseline.holdout_rms
    for r in rounds:
        if r.fit is None:
            continue
        if r.adopted:
            assert r.fit.comparison.holdout_rms <= held
            held = r.fit.comparison.holdout_rms
        else:
            assert r.fit.comparison.holdout_rms > held and r.verdict["text"].startswith("rejected")
    final, fitted = identify.outcome(baseline, rounds)
    assert "preload_rate_softening" in fitted and final.holdout_rms < baseline.holdout_rms


def test_a_fit_the_held_out_part_contradicts_is_rejected(rover):
    """A 'recording' whose seen part (impact, rebound) comes from the model with its damping at
    0.3 N m s/rad and whose held-out part (settling, rest) from the model as described: fitting
    c_q to the seen part must make the held-out part worse, so the fit is reported, not adopted."""
    run = F.drop_runner(duration=1.0)
    t0, z0 = run(C.Setup())
    t1, z1 = run(C.Setup(overrides={"s_structure.damping": 0.3}))
    t_rec = np.arange(0.0076, 1.3, FRAME)
    phases = F.drop_phases(t_rec, np.interp(t_rec, t0, z0), G)
    split = next(p.start for p in phases if p.name == "settling")
    z_rec = np.where(t_rec < split, np.interp(t_rec, t1, z1), np.interp(t_rec, t0, z0))
    evaluator = identify.Evaluator(run, rover, t_rec, z_rec, window_end=1.0, offset=0.0, phases=phases,
                                   gravity=G, holdout_from=split)
    baseline, rounds = identify.improve(evaluator, C.select(["module_damping"]), rounds=1, budget=10)
    (only,) = rounds
    assert only.fit is not None and not only.adopted
    assert only.fit.rms_after < baseline.rms and only.fit.comparison.holdout_rms > baseline.holdout_rms
    assert only.verdict["text"].startswith("rejected: module_damping")
    final, fitted = identify.outcome(baseline, rounds)
    assert final is baseline and fitted == {}
