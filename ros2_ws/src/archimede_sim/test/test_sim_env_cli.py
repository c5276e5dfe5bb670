"""`archimede sim` arguments: bad ones fail before any run, with a message naming them."""

import pytest

from archimede_description import load_rover
from archimede_description.arguments import overridden_rover
from archimede_sim.cli import main
from archimede_sim.studies.sweep import preload_draw
from archimede_sim.studies.terrain import source_terrain_dir


@pytest.mark.parametrize(("argv", "named"), [
    (["obstacle", "--speed", "3", "--out", "x"], "--speed"),
    (["obstacle", "--speed", "fast", "--out", "x"], "--speed"),
    (["drop", "--attitude", "upside-down", "--out", "x"], "--attitude"),
    (["drop", "--attitude", "horizontal"], "--out"),
    (["drop", "--out", "x", "--rtol", "-1"], "--rtol"),
    (["drop", "--out", "x", "--integrator", "euler"], "--integrator"),
    (["drop", "--out", "x", "--integrator", "rk4", "--step", "0"], "--step"),
    (["drop", "--out", "x", "--set", "s_structure.dampin=0.1"], "--set s_structure.dampin: unknown key"),
    (["drop", "--out", "x", "--set", "s_structure.damping=-1"], "s_structure.damping: must be at least"),
    (["drop", "--out", "x", "--set", "s_structure.damping"], "--set: expected key=value"),
    (["drop", "--out", "x", "--reference", "no/such/file.csv"], "--reference: cannot read"),
    (["obstacle", "--speed", "1", "--out", "x", "--terrain", "no/such.json"], "--terrain: cannot read"),
    (["drop", "--out", "x", "--fitted", "no/such/fidelity.json"], "--fitted: cannot read"),
    (["sweep", "--out", "x", "--workers", "0"], "--workers"),
    (["sweep", "--out", "x", "--damping", "0.1,abc"], "--damping"),
    (["sweep", "--out", "x", "--workers", "2", "--scheduler", "tcp://h:1"], "--scheduler"),
    (["sweep", "--out", "x", "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "0.5"],
     "--scheduler: cannot connect to 'tcp://127.0.0.1:1'"),
])
def test_bad_arguments_fail_naming_them(argv, named, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_set_values_are_typed_and_checked_on_the_description():
    assert overridden_rover(["s_structure.damping=0.2", "ground.exponent=1.5"])[0] == {
        "s_structure.damping": 0.2, "ground.exponent": 1.5}


def test_terrains_command_regenerates_the_shipped_files(tmp_path, capsys):
    assert main(["terrains", "--out", str(tmp_path)]) == 0
    for shipped in source_terrain_dir().glob("*.json"):
        assert (tmp_path / shipped.name).read_text() == shipped.read_text()


def test_preload_draws_are_seeded_and_follow_the_description():
    rover = load_rover()
    assert preload_draw(rover, 7, 3) == preload_draw(rover, 7, 3)
    assert preload_draw(rover, 7, 3) != preload_draw(rover, 7, 4)
    draws = [preload_draw(rover, 11, k) for k in range(400)]
    p = rover.s_structure.preload["fl"].tau_1
    values = [d["s_structure.preload.fl.tau_1.m0"] for d in draws]
    assert sum(values) / len(values) == pytest.approx(p.m0, abs=4 * p.sigma / 20)
    assert len(draws[0]) == 8


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    from pathlib import Path

    from archimede_description.outputs import write_text

    target = tmp_path / "summary.json"
    write_text(target, '{"old": true}\n')

    def write_half_then_fail(self, text):  # a disk filling up mid-write
        with open(self, "w") as f:
            f.write(text[: len(text) // 2])
        raise OSError("No space left on device")

    monkeypatch.setattr(Path, "write_text", write_half_then_fail)
    with pytest.raises(OSError, match="No space"):
        write_text(target, '{"new": "a longer document"}\n')
    assert target.read_text() == '{"old": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


@pytest.mark.parametrize(("report", "named"), [
    ({"final": {}}, "is not a `sim fidelity` report"),
    ({"final": {"model": {"extensions": {"bogus": {"x": 1.0}}}}}, "unknown extension 'bogus'"),
    ({"final": {"model": {"extensions": {"s_structure_backlash": {"gap": "wide"}}}}},
     "s_structure_backlash.gap: must be a finite number"),
    ({"final": {"model": {"extensions": {"s_structure_backlash": {"width": 0.1}}}}},
     "s_structure_backlash: parameters must be among"),
    ({"final": {"model": {"overrides": {"s_structure.damping": [1]}}}}, "override s_structure.damping"),
    ({"final": {"model": {"extensions": [], "colour": 1}}}, "a model variant is"),
])
def test_drop_refuses_a_bad_fitted_report_naming_what_is_wrong(report, named, tmp_path, capsys,
                                                               monkeypatch):
    import json

    monkeypatch.chdir(tmp_path)
    path = tmp_path / "fidelity.json"
    path.write_text(json.dumps(report))
    assert main(["drop", "--out", "x", "--fitted", str(path)]) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_fitted_model_round_trips_through_plain_data():
    from archimede_sim.model.extensions import Variant, drive_train_play, s_structure_backlash

    variant = Variant((drive_train_play(), s_structure_backlash()),
                      {"drive_train_play.gap": 0.1, "s_structure_backlash.gap": 0.01},
                      {"s_structure.damping": 0.2})
    data = variant.as_dict()
    assert data["extensions"]["drive_train_play"]["gap"] == 0.1
    assert data["extensions"]["drive_train_play"]["stiffness"] == 1.0  # a default, saved too
    again = Variant.from_dict(data)
    assert [e.name for e in again.extensions] == ["drive_train_play", "s_structure_backlash"]
    assert [e.body for e in again.extensions] == [e.body for e in variant.extensions]
    assert again.overrides == {"s_structure.damping": 0.2}
    assert again.extension_values["s_structure_backlash.gap"] == 0.01


def test_json_outputs_are_strict_json_with_null_for_non_finite_numbers(tmp_path):
    import json
    import math

    import numpy as np

    from archimede_description.outputs import write_json

    report = {"rms": math.inf, "shift": float("nan"), "ok": 1.5, "trials": [{"rms": np.float64("nan")}],
              "array": np.array([1.0, np.inf])}
    path = write_json(tmp_path / "r.json", report)

    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    data = json.loads(path.read_text(), parse_constant=refuse)
    assert data == {"rms": None, "shift": None, "ok": 1.5, "trials": [{"rms": None}], "array": [1.0, None]}
