"""`archimede resim` on a drive the real stack recorded: `archimede up sim` (the shipped profile,
nothing overridden), `archimede record -a` beside it, `archimede drive` over /cmd_vel, each its own
process over real DDS, as the demo's closed-loop step runs them.

The recording is re-simulated both ways (its commands through the kinematics and driver cores and
the bus; its wheel commands at the motors); the /resim/ file is decoded by an independent reader
(mcap-ros2-support, not the project's reader); the re-simulated rover must end where the recorded
one did within a tolerance, and a deliberately wrong ground or model must compare worse, so each
check can fail.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

pytestmark = pytest.mark.dds

CLI = [sys.executable, "-m", "archimede_bringup.cli"]
END_TOLERANCE_M = 0.05  # the demo's: the same simulator, only the loop's timing apart
STOP_TIMEOUT_S = 60.0
FIRST_TRUTH_S = 0.25  # simulated s: the recorder matches sim serve's publishers while its bus starts


def _start(argv: list[str], env: dict, log: Path) -> subprocess.Popen:
    return subprocess.Popen([*CLI, *argv], env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C, as a user stops them
        try:
            return proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            return -9
    return proc.returncode


def _wait_for(log: Path, text: str, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in log.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    raise AssertionError(f"{text!r} never appeared:\n{log.read_text(errors='replace')}")


@pytest.fixture(scope="module")
def recording(tmp_path_factory, ros_env) -> Path:
    tmp = tmp_path_factory.mktemp("resim_dds")
    path = tmp / "drive.mcap"
    recorder = _start(["record", "-a", "-o", str(path)], ros_env, tmp / "record.log")
    stack = None
    try:
        _wait_for(tmp / "record.log", "recording to", recorder)
        stack = _start(["up", "sim"], ros_env, tmp / "stack.log")  # the recorder runs first, as the demo's
        # the recorder subscribed to the stack's topics before the drive starts (else it starts in motion)
        # /cmd_vel too: the kinematics listens on it, so the recorder hears drive's first command
        for topic in ("/joint_states", "/odom", "/imu", "/ground_truth/odom", "/cmd_vel"):
            _wait_for(tmp / "record.log", f"recording {topic} ", recorder, timeout=120)
        drive = subprocess.run([*CLI, "drive", "--vx", "0.2", "--wz", "0.1", "--duration", "3",
                                "--wait", "90", "--ground-truth", "--report"], env=ros_env,
                               capture_output=True, text=True, timeout=240)
        assert drive.returncode == 0, drive.stdout + drive.stderr
        (tmp / "drive.log").write_text(drive.stdout)
        time.sleep(1.0)  # the rover standing still after the stop, recorded
    finally:
        rec_rc = _stop(recorder)
        if stack is not None:
            _stop(stack)
    assert rec_rc == 0, (tmp / "record.log").read_text()
    return path


def _resim(recording: Path, out: Path, *extra: str) -> tuple[subprocess.CompletedProcess, dict | None]:
    proc = subprocess.run([*CLI, "resim", str(recording), "--out", str(out), *extra], capture_output=True,
                          text=True, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr
    report = out / "resim.json"
    return proc, (json.loads(report.read_text()) if report.exists() else None)


@pytest.fixture(scope="module")
def bus(recording, tmp_path_factory):
    out = tmp_path_factory.mktemp("resim_bus")
    proc, report = _resim(recording, out, "--tolerance", str(END_TOLERANCE_M))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out, report


def _decoded(path: Path) -> dict[str, list]:
    got: dict[str, list] = {}
    with path.open("rb") as f:
        for _schema, channel, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]) \
                .iter_decoded_messages(log_time_order=True):
            got.setdefault(channel.topic, []).append((message, msg))
    return got


def test_the_recording_carries_its_set_up(recording):
    with recording.open("rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert records["archimede.sim"]["terrain"] == "flat"
    assert json.loads(records["archimede.sim"]["scenario"])["format"] == "archimede-sim-scenario/1"


def test_the_recorded_ground_truth_starts_with_simulated_time(recording):
    """A recorder running before `up sim` holds the simulated world from its first moments, the rover
    at rest: sim serve is on the graph before its engine steps. When the engine started first, the
    truth and /clock began 1.3-2.3 s of simulated time late (rclpy and DDS coming up), after the
    drive had begun, and resim then started from a moving pose 4 cm down the road."""
    import numpy as np

    from archimede_fidelity.drive_log import read_drive

    drive = read_drive(recording)
    truth = drive.ground_truth
    assert truth.t[0] <= FIRST_TRUTH_S, truth.t[0]
    assert truth.t[0] < drive.joint_states.t[0] and truth.t[0] < drive.commands.t[0]
    assert np.hypot(truth.values["vx"][0], truth.values["vy"][0]) < 0.01


def test_a_recorder_started_after_the_simulator_still_gets_the_worlds_start(tmp_path, ros_env):
    """The ground truth is offered with its first seconds kept (transient local): a recorder that
    matches sim serve late, whether started after `up sim` or slow to discover it on a loaded
    machine (2.2 s of simulated time in one CI run), still records the world from its start, by the
    messages' own stamps. Volatile, it would begin where it joined."""
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "late.mcap"
    stack = _start(["up", "sim"], ros_env, tmp_path / "stack.log")
    recorder = None
    try:
        _wait_for(tmp_path / "stack.log", "sim serve: rover on", stack, timeout=120)
        time.sleep(1.0)  # the world has run for a while before anyone records it (within the history)
        recorder = _start(["record", "-a", "-o", str(path)], ros_env, tmp_path / "record.log")
        _wait_for(tmp_path / "record.log", "recording /ground_truth/odom ", recorder, timeout=120)
        time.sleep(1.0)
    finally:
        rec_rc = _stop(recorder) if recorder is not None else None
        _stop(stack)
    assert rec_rc == 0, (tmp_path / "record.log").read_text()
    stamps = []
    with path.open("rb") as f:
        for _s, _c, _m, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/ground_truth/odom"]):
            stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
    assert stamps, "no ground truth recorded"
    from archimede_sim.plant.node import TRUTH_HISTORY_S
    joined = max(stamps) - 1.0  # it recorded for 1 s after saying it was recording
    assert joined < TRUTH_HISTORY_S, f"the recorder matched at {joined:.1f} s, beyond the history"
    assert min(stamps) <= FIRST_TRUTH_S, (min(stamps), max(stamps))
    assert max(stamps) > 1.5  # and it joined late indeed


def test_the_recording_holds_the_first_command(recording):
    """The recorder heard /cmd_vel from its first message: the kinematics' wheels turn only after it
    (a recording missing the first commands is re-simulated short of the recorded drive)."""
    import numpy as np

    from archimede_fidelity.drive_log import read_drive

    drive = read_drive(recording)
    wheels = drive.wheel_commands
    rates = np.max(np.abs([wheels.values[f"rate_{w}"] for w in ("fl", "fr", "rl", "rr")]), axis=0)
    first_turn = wheels.t[np.argmax(rates > 1e-3)]
    c = drive.commands
    moving = c.t[(np.abs(c.values["vx"]) > 0) | (np.abs(c.values["wz"]) > 0)]
    assert moving[0] <= first_turn + 0.05, (moving[0], first_turn)
    # every command drive sent is in the recording, the first one too
    sent = int(re.search(r"sent (\d+) commands", (recording.parent / "drive.log").read_text()).group(1))
    assert moving.size == sent, (moving.size, sent)


def test_bus_mode_says_so_and_ends_where_the_recorded_rover_did(bus):
    _out, report = bus
    assert report["mode"] == "bus"
    assert "kinematics and driver cores" in report["mode_means"]
    assert report["setup"]["source"] == "the recording's metadata"
    assert not report["initial"]["moving"]  # recorded from before the drive
    assert report["end_position_error"]["from"] == "ground_truth"
    assert report["end_position_error"]["metres"] < END_TOLERANCE_M
    kinds = {s["kind"] for s in report["segments"]}
    assert "turning" in kinds  # the recorded drive turns (0.1 rad/s)
    for name in ("truth.x", "truth.yaw", "joint.wheel_fl.velocity", "odom.x"):
        assert report["channels"][name]["rms"] is not None, name


def test_the_resim_file_decodes_independently_with_every_topic_under_resim(bus, recording):
    out, report = bus
    got = _decoded(out / f"{recording.stem}.resim.mcap")
    recorded = _decoded(recording)
    for topic in ("/joint_states", "/odom", "/imu", "/ground_truth/odom", "/wheel_commands"):
        assert topic in recorded, topic
        resim = got.get(f"/resim{topic}", [])
        assert len(resim) > 0.5 * len(recorded[topic]), (topic, len(resim), len(recorded[topic]))
        assert type(resim[0][1]).__name__ == type(recorded[topic][0][1]).__name__
        assert report["outputs"]["topics"][f"/resim{topic}"] == len(resim)
    check = subprocess.run([*CLI, "bag", "check", str(out / f"{recording.stem}.resim.mcap")],
                           capture_output=True, text=True, timeout=60)
    assert check.returncode == 0, check.stdout + check.stderr
    # the re-simulated odometry on the recording's clock: its stamps within the recorded span
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in got["/resim/odom"]]
    rec = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
           for topic in ("/odom", "/joint_states", "/imu", "/ground_truth/odom") for _, m in recorded[topic]]
    assert min(rec) - 1.0 <= stamps[0] and stamps[-1] <= max(rec) + 1.0


def test_motors_mode_says_so_and_ends_within_the_tolerance_too(recording, tmp_path):
    proc, report = _resim(recording, tmp_path, "--mode", "motors", "--tolerance", str(END_TOLERANCE_M))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert report["mode"] == "motors"
    assert "straight into the motors" in report["mode_means"]
    assert "(motors)" in proc.stdout
    assert report["end_position_error"]["metres"] < END_TOLERANCE_M


def test_a_wrong_ground_compares_worse_and_is_said(bus, recording, tmp_path):
    """On a 6 degree side slope instead of the recorded flat ground the rover drifts and tilts."""
    slope = tmp_path / "slope.json"
    heights = [[round(0.1 * (-5.0 + 0.5 * j), 6) for _ in range(21)] for j in range(21)]
    slope.write_text(json.dumps({"type": "grid", "origin": [-5.0, -5.0], "spacing": [0.5, 0.5],
                                 "heights": heights, "name": "side slope"}))
    proc, report = _resim(recording, tmp_path / "out", "--terrain", str(slope))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    right = bus[1]
    assert report["setup"]["terrain"] == str(slope)
    assert any("instead of the recorded terrain 'flat'" in n for n in report["notes"])
    assert report["channels"]["truth.z"]["rms"] > 10 * right["channels"]["truth.z"]["rms"]
    assert report["reduced_chi2"] > 2 * right["reduced_chi2"]


def test_a_wrong_model_compares_worse_and_fails_the_tolerance(bus, recording, tmp_path):
    """Wheels 15 % smaller than described: the re-simulated rover falls short of the recorded one."""
    from archimede_description import load_rover
    from archimede_sim.model.extensions import Variant
    from archimede_sim.plant.fitted import FittedModel, write_fitted

    g = load_rover().geometry
    model = tmp_path / "small-wheels.json"
    write_fitted(model, FittedModel(Variant(overrides={"geometry.wheel_radius": 0.85 * g.wheel_radius,
                                                       "geometry.rolling_radius": 0.85 * g.rolling_radius})))
    right = bus[1]
    # The tolerance between the right model's end error and the 15 % shortfall of the recorded
    # distance (a loaded machine runs the simulated drive shorter than its 3 s of wall time).
    travelled = right["features"]["distance"]["recorded"]
    assert travelled > 0.1, f"the recorded drive travelled only {travelled:.3f} m"
    tolerance = right["end_position_error"]["metres"] + 0.5 * 0.15 * travelled
    proc, report = _resim(recording, tmp_path / "out", "--model", str(model), "--tolerance",
                          f"{tolerance:.4f}")
    assert proc.returncode == 1, proc.stdout + proc.stderr  # beyond the tolerance: said, exit 1
    assert "beyond --tolerance" in proc.stdout
    assert "geometry.wheel_radius" in report["model"]
    assert report["end_position_error"]["metres"] > 2 * right["end_position_error"]["metres"]
    assert report["reduced_chi2"] > right["reduced_chi2"]
