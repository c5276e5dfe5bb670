"""`archimede sim fidelity` arguments and `make-case`: bad ones fail before any run, naming them;
the answer of a generated case is sealed apart from what the diagnosis reads."""

import json

import pytest

from archimede_fidelity.cli import main


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--out", "x", "--candidates", "drive_train_play,bogus"], "--candidates: unknown candidate 'bogus'"),
        (["--out", "x", "--rounds", "0"], "--rounds"),
        (["--out", "x", "--rounds", "9" * 400], "--rounds"),
        (["--out", "x", "--holdout", "landing"], "--holdout"),
        (["--out", "x", "--budget", "many"], "--budget"),
        (["--out", "x", "--duration", "1e308"], "--duration"),
        (["--out", "x", "--reference", "no/such/file.csv"], "cannot read recording"),
        (["--out", "x", "--calibration", "no/such/cal.csv"], "cannot read recording"),
        (["--out", "x", "--set", "s_structure.dampin=0.1"], "unknown key"),
        (["--out", "x", "--also", "no/such/skewed.csv"], "--also/--also-calibration: cannot read recording"),
        (["--out", "x", "--also-calibration", "cal.csv"], "--also-calibration: needs exactly one --also"),
        (["--out", "x", "--also", "a.csv", "--holdout", "rest"], "--holdout: not with --also"),
        (["--candidates", "module_damping"], "--out: needed"),
        (["make-case", "--out", "x"], "--answers"),
        (["make-case", "--out", "x", "--answers", "x/inside"], "--answers: must lie outside --out"),
        (
            ["make-case", "--out", "x", "--answers", "a", "--simulator", "own", "--effect", "cable"],
            "--effect: 'cable' is not one the own simulator has",
        ),
        (["make-case", "--out", "x", "--answers", "a", "--name", "../up"], "--name"),
        (["make-case", "--out", "x", "--answers", "a", "--seed", "-5"], "--seed must not be negative"),
        (["make-drive-case", "--out", "x", "--answers", "a", "--seed", "9" * 400], "--seed must be a whole"),
    ],
)
def test_bad_arguments_fail_naming_them(argv, named, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "a").exists()


def test_a_recording_that_does_not_fall_is_refused_naming_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    still = tmp_path / "still.csv"
    still.write_text("time,left_pin_z\n" + "".join(f"{0.01 * k:.2f},0.2\n" for k in range(50)))
    assert main(["--out", "x", "--reference", str(still), "--candidates", "module_damping", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "the recording: no drop" in err
    assert not (tmp_path / "x").exists()


def test_make_case_writes_the_recordings_and_seals_the_answer_apart(tmp_path):
    out, answers = tmp_path / "cases", tmp_path / "answers"
    assert (
        main(
            [
                "make-case",
                "--out",
                str(out),
                "--answers",
                str(answers),
                "--simulator",
                "own",
                "--effect",
                "damping",
                "--seed",
                "3",
                "--name",
                "c1",
            ]
        )
        == 0
    )
    case = out / "c1"
    assert sorted(p.name for p in case.iterdir()) == [
        "calibration.csv",
        "calibration.scenario.json",
        "calibration2.csv",
        "calibration2.scenario.json",
        "calibration2_skewed.csv",
        "calibration2_skewed.scenario.json",
        "calibration_skewed.csv",
        "calibration_skewed.scenario.json",
        "recording.csv",
        "recording.scenario.json",
        "recording_skewed.csv",
        "recording_skewed.scenario.json",
    ]
    skewed = json.loads((case / "recording_skewed.scenario.json").read_text())
    assert skewed["attitude"] == "skewed"
    answer = json.loads((answers / "c1.json").read_text())
    assert answer["effect"] == "damping" and answer["right"] == ["module_damping"]
    # nothing the diagnosis reads names the effect or its magnitude
    for path in case.iterdir():
        text = path.read_text()
        assert "damping" not in text and str(answer["magnitudes"]["factor"])[:6] not in text
    header = (case / "recording.csv").read_text().splitlines()[0]
    assert header == "time,left_pin_z,right_pin_z,G_z,pitch,roll"
