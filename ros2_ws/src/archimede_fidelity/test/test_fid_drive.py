"""`archimede resim` and `sim fidelity --drive` on concealed drives from the blind generator
(drive_generator: effects written apart from the catalog), and on every kind of bad recording.

The diagnosis here is the shipped one through its CLI, on a subset of the catalog (the effect's
right candidate among wrong ones, so naming can fail) with one round, to keep it to about a minute.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from archimede_description import load_rover
from archimede_fidelity import cli as fidelity_cli
from archimede_fidelity import drive_generator, resim_cli
from archimede_fidelity.drive_candidates import DRIVE_CANDIDATES

TYRES_SEED = 11  # a worn-tyre case: wheels some 4.5 % smaller than described
NOTHING_SEED = 3
CANDIDATES = "wheel_radius,ground_friction,rolling_resistance"


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    root = tmp_path_factory.mktemp("drive_cases")
    rover = load_rover()
    cases, answers = root / "cases", root / "answers"
    tyres = drive_generator.write_case(cases, answers, "tyres", "worn_tyres", TYRES_SEED, rover)
    nothing = drive_generator.write_case(cases, answers, "nothing", "none", NOTHING_SEED, rover)
    answer = json.loads((root / "answers" / "tyres.json").read_text())
    return {"tyres": tyres / "recording.mcap", "nothing": nothing / "recording.mcap", "answer": answer}


def _copy(src: Path, dst: Path, *, keep=lambda topic: True, metadata=True) -> Path:
    """The recording again, only the topics `keep` takes, its metadata records or not."""
    with src.open("rb") as f, dst.open("wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        writer = Writer(out)
        writer.start(profile="ros2", library="test")
        schemas = {sid: writer.register_schema(s.name, s.encoding, s.data)
                   for sid, s in summary.schemas.items()}
        channels = {cid: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id],
                                                 c.metadata)
                    for cid, c in summary.channels.items() if keep(c.topic)}
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.id in channels:
                writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        if metadata:
            for record in reader.iter_metadata():
                writer.add_metadata(record.name, record.metadata)
        writer.finish()
    return dst


def _bad_inputs(cases, tmp: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, what the message must say)."""
    (tmp / "text.mcap").write_text("not a recording\n")
    (tmp / "binary.mcap").write_bytes(bytes(range(256)) * 8)
    whole = cases["tyres"].read_bytes()
    (tmp / "truncated.mcap").write_bytes(whole[: len(whole) // 2])
    (tmp / "folder.mcap").mkdir()
    return {
        "missing": (tmp / "absent.mcap", "no such file"),
        "directory": (tmp / "folder.mcap", "is a directory"),
        "text": (tmp / "text.mcap", "not an MCAP file"),
        "binary": (tmp / "binary.mcap", "not an MCAP file"),
        "truncated": (tmp / "truncated.mcap", "never finished"),
        "no state": (_copy(cases["tyres"], tmp / "commands-only.mcap",
                           keep=lambda t: t in ("/cmd_vel", "/clock")), "no recorded state"),
        "no set-up": (_copy(cases["tyres"], tmp / "no-setup.mcap", metadata=False),
                      "no simulator set-up recorded"),
    }


def _no_files(folder: Path) -> bool:
    return not folder.exists() or not any(folder.iterdir())


def test_resim_refuses_every_bad_recording_naming_it_and_writes_nothing(cases, tmp_path, capsys):
    for name, (path, says) in _bad_inputs(cases, tmp_path).items():
        out = tmp_path / f"out-{name.replace(' ', '-')}"
        assert resim_cli.main([str(path), "--out", str(out)]) == 2, name
        err = capsys.readouterr().err
        assert says in err and str(path) in err, (name, err)
        assert "Traceback" not in err
        assert _no_files(out), (name, list(out.iterdir()))


def test_drive_fidelity_refuses_every_bad_recording_naming_it_and_writes_nothing(cases, tmp_path, capsys):
    for name, (path, says) in _bad_inputs(cases, tmp_path).items():
        out = tmp_path / f"out-{name.replace(' ', '-')}"
        assert fidelity_cli.main(["--drive", str(path), "--out", str(out), "--quiet"]) == 2, name
        err = capsys.readouterr().err
        assert says in err and "--drive" in err, (name, err)
        assert _no_files(out), (name, list(out.iterdir()))


def test_a_recording_without_set_up_runs_on_the_terrain_given_and_says_so(cases, tmp_path, capsys):
    bare = _copy(cases["nothing"], tmp_path / "bare.mcap", metadata=False)
    assert resim_cli.main([str(bare), "--out", str(tmp_path / "out"), "--terrain", "flat", "--quiet"]) == 0
    report = json.loads((tmp_path / "out" / "resim.json").read_text())
    assert report["setup"]["terrain"] == "flat"
    assert any("no simulator set-up" in n for n in report["notes"])
    assert resim_cli.main([str(bare), "--out", str(tmp_path / "x"), "--terrain", "no_such_ground"]) == 2
    assert "--terrain 'no_such_ground'" in capsys.readouterr().err
    assert _no_files(tmp_path / "x")


def test_bad_model_files_are_refused_naming_the_option(cases, tmp_path, capsys):
    g = load_rover().geometry
    bad = {
        "not json": "{",
        "not a model": json.dumps({"format": "something else"}),
        "latency in ms": json.dumps({"format": "archimede-fitted-model/1", "model": {}, "latency_s": 80}),
        "unknown key": json.dumps({"format": "archimede-fitted-model/1",
                                   "model": {"overrides": {"geometry.nope": 1.0}}, "latency_s": 0}),
        # a radius the description's own rule refuses (the loaded radius must stay within 10 % below)
        "inconsistent": json.dumps({"format": "archimede-fitted-model/1",
                                    "model": {"overrides": {"geometry.wheel_radius": 1.3 * g.wheel_radius}}}),
    }
    for name, text in bad.items():
        model = tmp_path / f"{name.replace(' ', '-')}.json"
        model.write_text(text)
        out = tmp_path / f"out-{name.replace(' ', '-')}"
        assert resim_cli.main([str(cases["nothing"]), "--out", str(out), "--model", str(model)]) == 2, name
        err = capsys.readouterr().err
        assert "--model" in err and "Traceback" not in err, (name, err)
        assert _no_files(out), name
    model = tmp_path / "not-json.json"
    assert fidelity_cli.main(["--drive", str(cases["nothing"]), "--model", str(model), "--out",
                              str(tmp_path / "f"), "--quiet"]) == 2
    assert "--model" in capsys.readouterr().err


@pytest.fixture(scope="module")
def diagnosed(cases, tmp_path_factory):
    """The worn-tyre case through `sim fidelity --drive`, its last 30 % held out of every fit."""
    out = tmp_path_factory.mktemp("diagnosed")
    code = fidelity_cli.main(["--drive", str(cases["tyres"]), "--candidates", CANDIDATES, "--rounds", "1",
                              "--budget", "8", "--holdout-share", "0.3", "--out", str(out), "--quiet"])
    assert code == 0
    return out, json.loads((out / "fidelity.json").read_text())


def test_the_concealed_tyres_are_located_named_and_fitted_with_held_out_gain(cases, diagnosed):
    _out, report = diagnosed
    answer = cases["answer"]
    assert report["named"] in answer["right"], report["verdict"]
    findings = " ".join(report["rounds"][0]["location"]["findings"])
    assert "travels" in findings and "further" in findings  # located: the distance, not the turn
    fitted = report["final"]["model"]["overrides"]["geometry.wheel_radius"]
    true = answer["magnitudes"]["scale"] * load_rover().geometry.wheel_radius
    assert abs(fitted - true) / true < 0.02
    assert report["final"]["holdout_chi2"] < 0.7 * report["baseline"]["holdout_chi2"]


def test_the_fitted_radius_interval_covers_the_truth_and_says_what_it_rests_on(cases, diagnosed):
    """The 95 % interval holds the concealed scale (the chi^2 curvature's, [0.9610, 0.9620] about a
    fitted 0.9615 for a true 0.9550, did not), is narrower than the candidate's range, and the
    report says how it was made."""
    _out, report = diagnosed
    true = cases["answer"]["magnitudes"]["scale"]
    low, high = report["final"]["intervals"]["wheel_radius"]["scale"]
    assert low <= true <= high, (low, high, true)
    scale = DRIVE_CANDIDATES["wheel_radius"].parameters[0]
    assert high - low < 0.25 * (scale.high - scale.low)
    fit = report["rounds"][0]["fit"]
    assert fit["interval_basis"]["method"].startswith("re-fit per block")
    assert fit["identifiable"]["scale"]


def test_the_fitted_model_file_round_trips_into_resim(cases, diagnosed, tmp_path):
    from archimede_sim.plant.fitted import load_fitted

    out, report = diagnosed
    model = load_fitted(out / "drive-model.json")
    assert model.variant.overrides == report["final"]["model"]["overrides"]
    assert resim_cli.main([str(cases["tyres"]), "--out", str(tmp_path / "as"), "--quiet"]) == 0
    assert resim_cli.main([str(cases["tyres"]), "--out", str(tmp_path / "fit"), "--quiet", "--model",
                           str(out / "drive-model.json")]) == 0
    as_recorded = json.loads((tmp_path / "as" / "resim.json").read_text())
    fitted = json.loads((tmp_path / "fit" / "resim.json").read_text())
    assert fitted["model"] == model.describe() and "geometry.wheel_radius" in fitted["model"]
    assert fitted["reduced_chi2"] < 0.7 * as_recorded["reduced_chi2"]
    assert fitted["end_position_error"]["metres"] < as_recorded["end_position_error"]["metres"]


@pytest.mark.dds
def test_sim_serve_loads_the_fitted_model_and_refuses_a_bad_one(diagnosed, ros_env, tmp_path):
    out, _report = diagnosed
    cli = [sys.executable, "-m", "archimede_bringup.cli", "sim", "serve"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "archimede-fitted-model/1", "model": {}, "latency_s": -1}))
    refused = subprocess.run([*cli, "--model", str(bad)], env=ros_env, capture_output=True, text=True,
                             timeout=60)
    assert refused.returncode == 2 and "--model" in refused.stderr and "Traceback" not in refused.stderr
    log = tmp_path / "serve.log"
    proc = subprocess.Popen([*cli, "--model", str(out / "drive-model.json"), "--link", str(tmp_path / "bus")],
                            env=ros_env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while "fitted model:" not in log.read_text() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert "fitted model: geometry.wheel_radius=" in log.read_text(), log.read_text()
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
    assert code == 0, log.read_text()


def test_a_drive_with_nothing_changed_gives_nothing_missing(cases, tmp_path, capsys):
    code = fidelity_cli.main(["--drive", str(cases["nothing"]), "--candidates", CANDIDATES, "--rounds", "1",
                              "--budget", "4", "--out", str(tmp_path), "--quiet"])
    assert code == 0
    report = json.loads((tmp_path / "fidelity.json").read_text())
    assert report["named"] is None
    assert report["verdict"].startswith("nothing missing"), report["verdict"]


# Concealed drives whose effect's magnitude is the catalog number a fit gives (answers read last):
# worn tyres over the obstacle, where the chi^2 is rugged and the fit lands 1.6 % off the truth
# (0.969 for 0.9539; the chi^2 curvature's interval about it, [0.96893, 0.96907], fails this test).
COVERAGE_CASES = (("worn_tyres", 201, "scale", "wheel_radius", "scale"),)


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    """Each coverage case diagnosed on its right candidate alone (the naming is tested above): its
    fit's 95 % interval and the concealed value."""
    from archimede_fidelity.drive_candidates import select_drive
    from archimede_fidelity.drive_diagnosis import run_drive_diagnosis
    from archimede_fidelity.drive_log import read_drive

    root = tmp_path_factory.mktemp("coverage")
    out = []
    for effect, seed, magnitude, candidate, parameter in COVERAGE_CASES:
        case = drive_generator.write_case(root / "cases", root / "answers", f"{effect}{seed}", effect, seed,
                                          load_rover())
        report = run_drive_diagnosis(read_drive(case / "recording.mcap"), select_drive([candidate]), rounds=1,
                                     budget=8)
        answer = json.loads((root / "answers" / f"{effect}{seed}.json").read_text())
        fit = report["rounds"][0]["fit"]
        out.append((f"{effect} {seed}", candidate, parameter, fit, answer["magnitudes"][magnitude]))
    return out


def test_the_95_percent_intervals_hold_the_concealed_values(walked):
    for name, candidate, parameter, fit, true in walked:
        low, high = fit["intervals"][parameter]
        assert low <= true <= high, (name, low, high, true, fit["values"])
        p = next(p for p in DRIVE_CANDIDATES[candidate].parameters if p.name == parameter)
        assert high - low < 0.25 * (p.high - p.low), (name, low, high)  # an interval, not the range
        assert fit["identifiable"][parameter], name
