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


@pytest.mark.skipif(default_reference() is None, reason="this install carries no experiment copy")
def test_on_the_real_drop_the_tool_re_tunes_the_preloads_then_names_the_drive_train(rover):
    """The nominal model against the prototype's drop: held wheels and friction brace the legs
    (deflection -62 %). The tool must find the difference after the impact, re-tune the preloads
    first (they set the load a leg folds under), then name the drive train as missing physics, and
    the two together must bring the RMS and the paper's deflection index well down while the rest
    height stays within 1 %."""
    ref = metrics.load_reference(default_reference())
    run = F.drop_runner(duration=1.0)
    t, z = run(C.Setup())
    offset = metrics.marker_offset(t, z, ref.t, ref.z, G)
    evaluator = identify.Evaluator(run, rover, ref.t, ref.z, window_end=1.0, offset=offset,
                            phases=F.drop_phases(ref.t, ref.z, G), gravity=G)
    baseline, rounds = identify.improve(evaluator, list(C.CANDIDATES.values()), rounds=2, budget=12)
    first, second = rounds
    assert first.location.worst_phase in ("compression", "rebound")
    assert any("too stiff at impact" in f for f in first.location.findings)
    assert (first.verdict["candidate"], first.verdict["kind"]) == ("preload_scale", "description")
    assert (second.verdict["candidate"], second.verdict["kind"]) == ("drive_train_play", "extension")
    before = F.indices(baseline, ref.t, ref.z, G)
    after = F.indices(second.fit.comparison, ref.t, ref.z, G)
    assert before["deflection_error"] < -0.5 and abs(after["deflection_error"]) < 0.25
    assert abs(after["at_rest_error"]) < 0.01
    assert second.fit.rms_after < 0.35 * baseline.rms
