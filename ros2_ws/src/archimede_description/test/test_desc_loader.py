"""The rover description loads, and every kind of bad file fails naming its key."""

from __future__ import annotations

import math

import pytest
import yaml

from archimede_description import WHEELS, DescriptionError, load_rover, with_overrides
from archimede_description.rover import default_description_path


@pytest.fixture()
def raw() -> dict:
    return yaml.safe_load(default_description_path().read_text())


def _write(tmp_path, data) -> str:
    path = tmp_path / "rover.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_default_file_loads_with_the_papers_numbers():
    rover = load_rover()
    assert rover.geometry.wheelbase == pytest.approx(0.720)
    assert rover.geometry.track == pytest.approx(0.443)
    assert rover.geometry.wheel_radius == pytest.approx(0.085)
    assert math.degrees(rover.bogie.inclination) == pytest.approx(13.818, abs=1e-3)
    assert set(rover.steering.limits) == set(WHEELS)
    assert len(set(rover.motors.ids())) == 8


def test_steering_limits_are_the_asymmetric_published_defaults():
    lim = load_rover().steering.limits
    for w in ("fl", "rr"):
        assert (lim[w].lower, lim[w].upper) == (-1.6057, 0.5875)
    for w in ("fr", "rl"):
        assert (lim[w].lower, lim[w].upper) == (-0.5875, 1.6057)


def test_each_role_names_a_model_whose_figures_match_its_datasheet():
    motors = load_rover().motors
    assert motors.model_name("steer") == motors.model_name("drive") == "XM430-W350"
    xm430, xm540 = motors.models["XM430-W350"], motors.models["XM540-W270"]
    assert xm430.no_load_speed == pytest.approx(46 * 2 * math.pi / 60, rel=1e-3)
    assert xm540.no_load_speed == pytest.approx(30 * 2 * math.pi / 60, rel=1e-4)
    assert (xm430.stall_torque, xm540.stall_torque) == (4.1, 10.6)
    assert motors.model_names() == ("XM430-W350",) * 8


@pytest.mark.parametrize(("edit", "key", "reason"), [
    (lambda d: d["geometry"].pop("track"), "geometry.track", "missing"),
    (lambda d: d["geometry"].__setitem__("track", -0.4), "geometry.track", "greater than 0"),
    (lambda d: d["geometry"].__setitem__("track", "wide"), "geometry.track", "must be a number"),
    (lambda d: d["geometry"].__setitem__("trak", 0.4), "geometry.trak", "unknown key"),
    (lambda d: d["steering"]["limits"]["fl"].__setitem__("lower", 1.0), "steering.limits.fl.lower",
     "below upper"),
    (lambda d: d["steering"]["limits"].pop("rr"), "steering.limits.rr", "missing"),
    (lambda d: d["motors"]["wheels"]["fr"].__setitem__("drive_id", 4), "motors.wheels.fr.drive_id",
     "already used"),
    (lambda d: d["motors"]["drive"].__setitem__("model", "MX-64"), "motors.drive.model", "is not one of"),
    (lambda d: d["motors"]["wheels"]["fr"].__setitem__("drive_direction", 0),
     "motors.wheels.fr.drive_direction", "one of"),
    (lambda d: d["friction"].__setitem__("mu_kinetic", 0.5), "friction.mu_kinetic", "must not exceed"),
    (lambda d: d["s_structure"]["preload"]["rl"]["tau_2"].__setitem__("m0", float("nan")),
     "s_structure.preload.rl.tau_2.m0", "finite"),
    (lambda d: d["chassis"]["inertia"].__setitem__("zz", 1.0), "chassis.inertia", "triangle"),
])
def test_bad_file_names_key_and_reason(tmp_path, raw, edit, key, reason):
    edit(raw)
    with pytest.raises(DescriptionError) as err:
        load_rover(_write(tmp_path, raw))
    assert err.value.key == key
    assert reason in str(err.value)


def test_unreadable_and_non_yaml_files_are_named(tmp_path):
    with pytest.raises(DescriptionError, match="cannot read"):
        load_rover(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [unclosed")
    with pytest.raises(DescriptionError, match="not valid YAML"):
        load_rover(bad)


def test_override_path_by_environment(tmp_path, raw, monkeypatch):
    raw["geometry"]["track"] = 0.5
    monkeypatch.setenv("ARCHIMEDE_DESCRIPTION", _write(tmp_path, raw))
    assert load_rover().geometry.track == 0.5


def test_a_rolling_radius_beyond_the_wheel_is_refused_by_name(tmp_path, raw):
    raw["geometry"]["rolling_radius"] = 0.09  # above the 0.085 m wheel
    with pytest.raises(DescriptionError, match="geometry.rolling_radius"):
        load_rover(_write(tmp_path, raw))


def test_with_overrides_validates_like_the_file():
    rover = load_rover()
    changed = with_overrides(rover, {"s_structure.preload.fl.tau_1.m0": 2.5})
    assert changed.s_structure.preload["fl"].tau_1.m0 == 2.5
    assert rover.s_structure.preload["fl"].tau_1.m0 != 2.5
    with pytest.raises(DescriptionError, match="s_structure.damping"):
        with_overrides(rover, {"s_structure.damping": -1.0})
    with pytest.raises(DescriptionError, match="unknown key"):
        with_overrides(rover, {"s_structure.preload.xx.tau_1.m0": 1.0})
