"""Recordings and scenarios: the format round-trips, the experiment's CSV stays readable, and bad
input fails naming the file and what is wrong."""

import json

import numpy as np
import pytest

from archimede_fidelity.recording import (
    Recording,
    RecordingError,
    Scenario,
    load_recording,
    parse_scenario,
    scenario_path,
    write_recording,
)
from archimede_sim.studies.reference import default_reference


def test_a_recording_and_its_scenario_round_trip(tmp_path):
    t = np.arange(0.0, 0.5, 0.01)
    channels = {"left_pin_z": 0.2 + 0.001 * t, "pitch": -0.03 + 0.0 * t}
    scen = Scenario("skewed", {"G_z": (0.299, 0.002)}, {"left_pin_z": 3e-4}, 100.0)
    write_recording(tmp_path / "r.csv", Recording(t, channels, scen))
    back = load_recording(tmp_path / "r.csv")
    assert list(back.channels) == ["left_pin_z", "pitch"]
    assert np.allclose(back.t, t) and np.allclose(back.channels["left_pin_z"], channels["left_pin_z"])
    assert back.scenario.attitude == "skewed" and back.scenario.initial["G_z"] == (0.299, 0.002)
    assert back.scenario.noise == {"left_pin_z": 3e-4} and back.scenario.tolerance("pitch") == 5e-3
    assert back.scenario.initial_values()["G_z"] == 0.299


def test_the_experiments_left_pin_csv_is_read_as_the_left_pin_channel():
    rec = load_recording(default_reference())
    assert list(rec.channels) == ["left_pin_z"]
    assert rec.channels["left_pin_z"][0] == pytest.approx(0.2758726)  # the Smoothed column, as sim drop
    assert rec.scenario.attitude == "horizontal" and rec.scenario.source == "default"


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("time,left_pin_z\n" + "".join(f"{k * 0.01},0.2\n" for k in range(5)), "at least 20 samples"),
        ("time,left_pin\n" + "".join(f"{k * 0.01},0.2\n" for k in range(30)), "unknown channel 'left_pin'"),
        ("t,left_pin_z\n" + "".join(f"{k * 0.01},0.2\n" for k in range(30)), "must start with 'time'"),
        (
            "time,left_pin_z\n" + "".join(f"{k * 0.01},{'nan' if k == 7 else 0.2}\n" for k in range(30)),
            "line 9: non-finite",
        ),
        (
            "time,left_pin_z\n" + "".join(f"{k * 0.01},{'9' * 400 if k == 3 else 0.2}\n" for k in range(30)),
            "line 5: non-finite",
        ),
        ("time,left_pin_z\n" + "".join(f"{(k % 10) * 0.01},0.2\n" for k in range(30)), "time must increase"),
        ("time,left_pin_z\n0.0,0.2,0.3\n", "expected 2 values"),
        ("time,left_pin_z,left_pin_z\n" + "".join(f"{k * 0.01},0.2,0.2\n" for k in range(30)), "each once"),
    ],
)
def test_bad_recordings_fail_naming_what_is_wrong(tmp_path, text, named):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RecordingError, match=named):
        load_recording(path)


def test_binary_a_directory_and_a_missing_file_are_refused(tmp_path):
    path = tmp_path / "bin.csv"
    path.write_bytes(b"time,left_pin_z\n\xff\xfe\x00\x01")
    with pytest.raises(RecordingError, match="not UTF-8"):
        load_recording(path)
    with pytest.raises(RecordingError, match="is a directory"):
        load_recording(tmp_path)
    with pytest.raises(RecordingError, match="cannot read recording"):
        load_recording(tmp_path / "none.csv")


@pytest.mark.parametrize(
    ("data", "named"),
    [
        ([1, 2], "must be a JSON object"),
        ({"attitude": "upside-down"}, "attitude must be one of"),
        ({"initial": {"G_z": [0.28]}}, "initial.G_z must be \\[value, tolerance\\]"),
        ({"initial": {"G_z": [0.28, -1.0]}}, "tolerance must be positive"),
        ({"initial": {"yaw": [0.0, 0.1]}}, "initial.yaw: unknown"),
        ({"noise": {"left_pin_z": 1e400}}, "noise.left_pin_z: must be a finite number"),
        ({"noise": {"left_pin_z": {"a": {"b": 1}}}}, "noise.left_pin_z: must be a finite number"),
        ({"conventions": {"angles": "deg"}}, "conventions.angles"),
        ({"colour": "red"}, "unknown field 'colour'"),
        ({"format": "other/2"}, "format must be"),
    ],
)
def test_bad_scenarios_fail_naming_the_field(data, named):
    with pytest.raises(RecordingError, match=named):
        parse_scenario(data, "s.json")


def test_a_scenario_beside_the_recording_is_read_and_a_broken_one_refused(tmp_path):
    t = np.arange(0.0, 0.5, 0.01)
    write_recording(tmp_path / "r.csv", Recording(t, {"G_z": 0.2 + 0 * t}, Scenario()))
    scenario_path(tmp_path / "r.csv").write_text("{" * 100000)
    with pytest.raises(RecordingError, match="not JSON"):
        load_recording(tmp_path / "r.csv")
    scenario_path(tmp_path / "r.csv").write_text(json.dumps({"attitude": "skewed"}))
    assert load_recording(tmp_path / "r.csv").scenario.attitude == "skewed"


def test_a_scenario_whose_sample_rate_the_samples_contradict_is_refused(tmp_path):
    t = np.arange(0.0, 0.5, 0.01)  # 100 per second
    write_recording(tmp_path / "r.csv", Recording(t, {"G_z": 0.2 + 0 * t}, Scenario(sample_rate=240.0)))
    with pytest.raises(RecordingError, match="100.0 per second, its scenario says 240"):
        load_recording(tmp_path / "r.csv")
