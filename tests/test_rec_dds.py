"""Recording and replay across real processes over DDS.

A talker publishes standard and project messages, `archimede record` (its own process) records
them, and an independent reader (mcap-ros2-support) decodes the file; the file is replayed into a
listener process; a recorder killed with SIGKILL is recovered by `archimede bag recover`.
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

from archimede_bringup.recording.check import check, errors
from archimede_description.bag.qos import from_yaml

pytestmark = pytest.mark.dds

# Shared by the talker (which builds messages from it) and the test (which expects it back).
EXPECTED = '''
def expected(i):
    return {
        "/joint_states": {"position": [0.01 * i + k for k in range(8)], "velocity": [-0.5 * i] * 8,
                          "stamp": (i, 1000 * i)},
        "/odom": {"x": 0.25 * i, "child": "base_link",
                  "covariance": [float(i if r == c else 0) for r in range(6) for c in range(6)]},
        "/tf": {"parent": "odom", "child": "base_link", "x": 0.1 * i},
        "/diagnostics": {"level": 1 if i % 2 else 2, "name": "motor fl", "values": [["temp", str(40 + i)]]},
        "/wheel_commands": {"steer": [0.1 * i, -0.1 * i, 0.2, -0.2], "rate": [1.0, 2.0, 3.0, float(i)]},
    }


def gap(i):  # alternating short and long pauses, so replay timing has a shape to keep
    return 0.03 if i % 2 == 0 else 0.12
'''

TALKER = EXPECTED + '''
import sys, time
import numpy as np
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from archimede_description.names import JOINT_NAMES
from archimede_msgs.msg import WheelCommands

count, mode = int(sys.argv[1]), sys.argv[2]
rclpy.init()
node = rclpy.create_node("rec_talker")
latched = node.create_publisher(String, "/robot_description",
                                QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
latched.publish(String(data="<robot name='archimede'/>"))
pubs = {"/joint_states": node.create_publisher(JointState, "/joint_states", 10),
        "/wheel_commands": node.create_publisher(WheelCommands, "/wheel_commands", 10)}
if mode == "paced":
    pubs["/odom"] = node.create_publisher(Odometry, "/odom", 10)
    pubs["/tf"] = node.create_publisher(TFMessage, "/tf", 100)
    pubs["/diagnostics"] = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    pubs["/encoders"] = node.create_publisher(JointState, "/encoders", qos_profile_sensor_data)  # best effort
deadline = time.monotonic() + 30
watched = [pubs["/joint_states"]] if mode == "fast" else list(pubs.values())
while time.monotonic() < deadline and not all(p.get_subscription_count() for p in watched):
    time.sleep(0.05)
time.sleep(0.3)


def build(i):
    e = expected(i)
    js = JointState(name=list(JOINT_NAMES), position=e["/joint_states"]["position"],
                    velocity=e["/joint_states"]["velocity"])
    js.header.stamp.sec, js.header.stamp.nanosec = e["/joint_states"]["stamp"]
    odom = Odometry(child_frame_id=e["/odom"]["child"])
    odom.pose.pose.position.x = e["/odom"]["x"]
    odom.pose.covariance = np.array(e["/odom"]["covariance"])
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id = e["/tf"]["parent"], e["/tf"]["child"]
    tf.transform.translation.x = e["/tf"]["x"]
    d = e["/diagnostics"]
    status = DiagnosticStatus(level=bytes([d["level"]]), name=d["name"],
                              values=[KeyValue(key=k, value=v) for k, v in d["values"]])
    w = e["/wheel_commands"]
    return {"/joint_states": js, "/encoders": js, "/odom": odom, "/tf": TFMessage(transforms=[tf]),
            "/diagnostics": DiagnosticArray(status=[status]),
            "/wheel_commands": WheelCommands(steer_angle=w["steer"], wheel_rate=w["rate"])}


for i in range(count):
    msgs = build(i)
    for topic, pub in pubs.items():
        pub.publish(msgs[topic])
    time.sleep(gap(i) if mode == "paced" else 0.002)
print("published", count, flush=True)
time.sleep(0.5)
'''

LISTENER = '''
import json, os, sys, time
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

want, need_latched = int(sys.argv[1]), sys.argv[2] == "latched"
rclpy.init()
node = rclpy.create_node("rec_listener")
joints, latched, clock = [], [], []
# Stamped at reception by the middleware, so the listener's own scheduling does not blur gaps.
node.create_subscription(
    JointState, "/replayed_joints",
    lambda m, info: joints.append((info["received_timestamp"] / 1e9, m.position[0])), 100)
# Transient-local subscriber: matches only if the player offers transient_local again.
node.create_subscription(String, "/robot_description", lambda m: latched.append(m.data),
                         QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
print("listening", flush=True)
deadline = time.monotonic() + 60
while time.monotonic() < deadline and (len(joints) < want or (need_latched and not latched)):
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"joints": joints, "latched": latched, "clock": clock}), flush=True)
# Done, and said: the middleware's teardown at interpreter exit is not under test, and on a loaded
# machine it once held this process past the test's 90 s after its answer was out.
os._exit(0)
'''

COUNT = 16


def _expected(i: int) -> dict:
    scope: dict = {}
    exec(EXPECTED, scope)  # the same source the talker runs
    return scope["expected"](i)


def _wait_for_text(path: Path, text: str, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    pytest.fail(f"never saw {text!r}:\n{path.read_text() if path.exists() else '(no output)'}")


def _start(args: list[str], env: dict, out: Path) -> subprocess.Popen:
    with out.open("w") as sink:
        return subprocess.Popen([sys.executable, *args], env=env, stdout=sink, stderr=subprocess.STDOUT,
                                text=True)


def _record(tmp: Path, env: dict, extra: list[str], name: str) -> tuple[subprocess.Popen, Path]:
    log = tmp / f"{name}.log"
    proc = _start(["-m", "archimede_bringup.cli", "record", *extra], env, log)
    _wait_for_text(log, "recording to", proc)
    return proc, log


def _talk(tmp: Path, env: dict, count: int, mode: str) -> None:
    script = tmp / "talker.py"
    script.write_text(TALKER)
    done = subprocess.run([sys.executable, str(script), str(count), mode], env=env, capture_output=True,
                          text=True, timeout=90)
    assert done.returncode == 0 and f"published {count}" in done.stdout, done.stdout + done.stderr


@pytest.fixture(scope="module")
def recording(tmp_path_factory, ros_env) -> Path:
    tmp = tmp_path_factory.mktemp("rec")
    path = tmp / "run.mcap"
    args = ["-a", "--exclude", "^/(rosout|parameter_events)$", "-o", str(path)]
    recorder, log = _record(tmp, ros_env, args, "recorder")
    _talk(tmp, ros_env, COUNT, "paced")  # its topics appear after the recorder started: discovery
    time.sleep(0.5)
    recorder.send_signal(signal.SIGINT)
    assert recorder.wait(timeout=30) == 0, log.read_text()
    assert "wrote" in log.read_text()
    return path


def _decoded(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with path.open("rb") as f:
        for _schema, channel, message, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message, msg))
    return out


def test_recorded_values_decode_independently_as_published(recording):
    got = _decoded(recording)
    assert set(got) == {"/joint_states", "/encoders", "/odom", "/tf", "/diagnostics", "/wheel_commands",
                        "/robot_description"}
    for topic, entries in got.items():
        if topic not in ("/robot_description", "/encoders"):
            assert len(entries) == COUNT, topic
    # Best effort: the recorder must have subscribed best effort to match at all; loopback may drop one.
    encoders = [msg.position[0] for _m, msg in got["/encoders"]]
    assert len(encoders) >= COUNT - 2 and encoders == sorted(encoders)
    for i in range(COUNT):
        e = _expected(i)
        js = got["/joint_states"][i][1]
        assert list(js.position) == pytest.approx(e["/joint_states"]["position"])
        assert list(js.velocity) == pytest.approx(e["/joint_states"]["velocity"])
        assert (js.header.stamp.sec, js.header.stamp.nanosec) == e["/joint_states"]["stamp"]
        assert len(js.name) == 8 and js.name[0].startswith("steer_")
        odom = got["/odom"][i][1]
        assert odom.pose.pose.position.x == pytest.approx(e["/odom"]["x"])
        assert list(odom.pose.covariance) == e["/odom"]["covariance"]
        assert odom.child_frame_id == e["/odom"]["child"]
        (tf,) = got["/tf"][i][1].transforms
        assert (tf.header.frame_id, tf.child_frame_id) == (e["/tf"]["parent"], e["/tf"]["child"])
        assert tf.transform.translation.x == pytest.approx(e["/tf"]["x"])
        (status,) = got["/diagnostics"][i][1].status
        assert (status.level, status.name) == (e["/diagnostics"]["level"], e["/diagnostics"]["name"])
        assert [[kv.key, kv.value] for kv in status.values] == e["/diagnostics"]["values"]
        wheels = got["/wheel_commands"][i][1]
        assert list(wheels.steer_angle) == pytest.approx(e["/wheel_commands"]["steer"])
        assert list(wheels.wheel_rate) == pytest.approx(e["/wheel_commands"]["rate"])
    ((first, latched),) = got["/robot_description"]
    assert latched.data == "<robot name='archimede'/>"
    times = [m.log_time for m, _ in got["/joint_states"]]
    assert times == sorted(times)
    assert all(m.publish_time <= m.log_time for m, _ in got["/joint_states"])  # sent before received


def test_channels_carry_the_publishers_qos_and_type_hash(recording):
    with recording.open("rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    (latched,) = from_yaml(channels["/robot_description"].metadata["offered_qos_profiles"])
    assert latched.durability == "transient_local" and latched.reliability == "reliable"
    (plain,) = from_yaml(channels["/joint_states"].metadata["offered_qos_profiles"])
    assert plain.durability == "volatile" and plain.reliability == "reliable"
    (sensor,) = from_yaml(channels["/encoders"].metadata["offered_qos_profiles"])
    assert sensor.reliability == "best_effort"
    assert all(c.metadata["topic_type_hash"].startswith("RIHS01_") for c in channels.values())
    assert {summary.schemas[c.schema_id].name for c in channels.values()} >= {
        "sensor_msgs/msg/JointState", "tf2_msgs/msg/TFMessage", "archimede_msgs/msg/WheelCommands"}


def test_bag_check_and_info_accept_the_recording(recording):
    cli = [sys.executable, "-m", "archimede_bringup.cli", "bag"]
    check = subprocess.run([*cli, "check", str(recording)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 0 and "0 errors" in check.stdout, check.stdout + check.stderr
    info = subprocess.run([*cli, "info", str(recording)], capture_output=True, text=True, timeout=60)
    line = rf"Topic: /odom +\| Type: nav_msgs/msg/Odometry \| Count: {COUNT} "
    assert re.search(line, info.stdout), info.stdout


def test_replay_keeps_order_latching_and_timing_scaled_by_rate(recording, ros_env, tmp_path):
    script = tmp_path / "listener.py"
    script.write_text(LISTENER)
    listener = subprocess.Popen([sys.executable, str(script), str(COUNT), "latched"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert listener.stdout.readline().strip() == "listening"
    rate = 2.0
    player = subprocess.run(
        [sys.executable, "-m", "archimede_bringup.cli", "replay", str(recording), "--rate", str(rate),
         "--topics", "/joint_states", "/robot_description", "--remap", "/joint_states:=/replayed_joints",
         "--clock", "50", "--wait-for-subscribers", "20"],
        env=ros_env, capture_output=True, text=True, timeout=90)
    assert player.returncode == 0, player.stdout + player.stderr
    out, err = listener.communicate(timeout=90)
    heard = json.loads(out.strip().splitlines()[-1])
    assert heard["latched"] == ["<robot name='archimede'/>"]
    values = [v for _t, v in heard["joints"]]
    assert values == pytest.approx([_expected(i)["/joint_states"]["position"][0] for i in range(COUNT)])

    recorded = [m.log_time / 1e9 for m, _ in _decoded(recording)["/joint_states"]]
    rec_gaps = [b - a for a, b in zip(recorded, recorded[1:], strict=False)]
    got_gaps = [b[0] - a[0] for a, b in zip(heard["joints"], heard["joints"][1:], strict=False)]
    span_ratio = sum(got_gaps) / (sum(rec_gaps) / rate)
    # the whole span within a third of the recorded one over the rate (a listener on a busy machine
    # takes some messages in a burst); the pacing itself is the long and short gaps below
    assert 0.67 < span_ratio < 1.5, (span_ratio, rec_gaps, got_gaps)
    long_gaps = [g for g, r in zip(got_gaps, rec_gaps, strict=True) if r > 0.08]
    short_gaps = [g for g, r in zip(got_gaps, rec_gaps, strict=True) if r < 0.06]
    long_mean, short_mean = sum(long_gaps) / len(long_gaps), sum(short_gaps) / len(short_gaps)
    assert long_mean > 1.5 * short_mean, (long_mean, short_mean, got_gaps)  # recorded: 4x

    clock = heard["clock"]
    assert clock and clock == sorted(clock)
    with recording.open("rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_start_time <= clock[0] and clock[-1] <= stats.message_end_time  # recorded time
    assert clock[-1] - clock[0] > 0.5 * (recorded[-1] - recorded[0]) * 1e9


def test_replay_loops_from_the_start_offset_until_interrupted(recording, ros_env, tmp_path):
    with recording.open("rb") as f:
        start = make_reader(f).get_summary().statistics.message_start_time
    times = [m.log_time for m, _ in _decoded(recording)["/joint_states"]]
    first = COUNT // 2
    offset = (times[first] - start) / 1e9 - 0.005  # just before message `first` (gaps are >= 30 ms)
    script = tmp_path / "listener.py"
    script.write_text(LISTENER)
    want = 2 * (COUNT - first)
    listener = subprocess.Popen([sys.executable, str(script), str(want), "no"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert listener.stdout.readline().strip() == "listening"
    player = subprocess.Popen(
        [sys.executable, "-m", "archimede_bringup.cli", "replay", str(recording), "--loop", "--rate", "4",
         "--start-offset", f"{offset:.6f}", "--topics", "/joint_states",
         "--remap", "/joint_states:=/replayed_joints", "--wait-for-subscribers", "20"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, _err = listener.communicate(timeout=90)
    player.send_signal(signal.SIGTERM)  # handled like Ctrl-C
    p_out, p_err = player.communicate(timeout=30)
    assert player.returncode == 0 and "replayed" in p_out, p_out + p_err
    values = [v for _t, v in json.loads(out.strip().splitlines()[-1])["joints"]][:want]
    one_pass = [_expected(i)["/joint_states"]["position"][0] for i in range(first, COUNT)]
    assert values == pytest.approx(one_pass * 2)


def test_sim_time_recording_takes_the_replayed_clock_and_splits_files(recording, ros_env, tmp_path):
    """Recording a replay with use_sim_time stamps messages in the original recording's time."""
    base = tmp_path / "sim.mcap"
    recorder, log = _record(tmp_path, ros_env, ["/sim_joints", "-o", str(base), "--use-sim-time",
                                                "--max-size", "2048", "--chunk-size", "1024"], "sim")
    player = subprocess.run(
        [sys.executable, "-m", "archimede_bringup.cli", "replay", str(recording), "--clock", "200",
         "--topics", "/joint_states", "--remap", "/joint_states:=/sim_joints", "--wait-for-subscribers", "20",
         "--delay", "0.5"], env=ros_env, capture_output=True, text=True, timeout=90)
    assert player.returncode == 0, player.stdout + player.stderr
    time.sleep(0.5)
    recorder.send_signal(signal.SIGTERM)  # finishes the file like Ctrl-C
    assert recorder.wait(timeout=30) == 0, log.read_text()
    files = sorted(tmp_path.glob("sim_*.mcap"))
    assert len(files) >= 2, log.read_text()
    assert all(errors(check(f)) == [] for f in files)  # each split file complete, the last one too
    with recording.open("rb") as f:
        stats = make_reader(f).get_summary().statistics
    stamps = []
    for path in files:
        stamps += [m.log_time for m, _ in _decoded(path).get("/sim_joints", [])]
    assert len(stamps) >= COUNT - 2  # the first may beat the first /clock tick and is not stamped
    # Replayed seconds after it was recorded, yet stamped inside the original span: sim time.
    assert all(stats.message_start_time <= t <= stats.message_end_time + 10**8 for t in stamps)


def test_sigkill_loses_at_most_the_open_chunk_and_recover_restores_the_rest(ros_env, tmp_path):
    path = tmp_path / "killed.mcap"
    env = dict(ros_env)
    # Hide the workspace's archimede_msgs definitions: that topic must be skipped, not crash the recorder.
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        p for p in env["AMENT_PREFIX_PATH"].split(os.pathsep) if not p.rstrip("/").endswith("archimede_msgs"))
    chunk = 2048
    recorder, log = _record(tmp_path, env, ["/joint_states", "/wheel_commands", "-o", str(path),
                                            "--chunk-size", str(chunk)], "killed")
    sent = 300
    _talk(tmp_path, ros_env, sent, "fast")
    time.sleep(0.3)
    recorder.send_signal(signal.SIGKILL)
    recorder.wait(timeout=10)
    text = log.read_text()
    assert "not recording /wheel_commands" in text and "archimede_msgs/msg/WheelCommands" in text, text

    cli = [sys.executable, "-m", "archimede_bringup.cli", "bag"]
    check = subprocess.run([*cli, "check", str(path)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 1 and "truncated" in check.stdout
    fixed = tmp_path / "fixed.mcap"
    rec = subprocess.run([*cli, "recover", str(path), "-o", str(fixed)], capture_output=True, text=True,
                         timeout=60)
    assert rec.returncode in (0, 3) and "saved" in rec.stdout, rec.stdout + rec.stderr
    check = subprocess.run([*cli, "check", str(fixed)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 0, check.stdout

    got = _decoded(fixed)
    assert set(got) == {"/joint_states"}
    firsts = [msg.position[0] for _m, msg in got["/joint_states"]]
    assert firsts == pytest.approx([0.01 * i for i in range(len(firsts))])  # a prefix, no holes
    per_chunk = chunk // (len(got["/joint_states"][0][0].data) + 31) + 1
    assert sent - len(firsts) <= per_chunk, (len(firsts), per_chunk)
    assert f"saved {len(firsts)} messages" in rec.stdout


AHEAD = '''
import sys, time
import rclpy
from geometry_msgs.msg import Twist, Vector3
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

rclpy.init()
node = rclpy.create_node("ahead_" + sys.argv[1])
if sys.argv[1] == "listener":  # the kinematics' part: listening on a topic nobody publishes yet
    node.create_subscription(Twist, "/ahead", lambda m: None, 10)
    node.create_subscription(Twist, "/ahead_kept", lambda m: None, 10)  # volatile, as the demo's follower
    print("listening", flush=True)
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)
elif sys.argv[1] == "keeper":  # sim serve's part: streams from the start, all kept for late joiners
    pub = node.create_publisher(Twist, "/ahead_kept", QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    for i in range(300):  # 3 s at 100 Hz, whoever has matched
        pub.publish(Twist(linear=Vector3(x=float(i + 1))))
        time.sleep(0.01)
    time.sleep(1.0)
    print("published", pub.get_subscription_count(), flush=True)
else:  # the teleop's part: publishes as soon as both listeners (the node and the recorder) match
    pub = node.create_publisher(Twist, "/ahead", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    for i in range(5):
        pub.publish(Twist(linear=Vector3(x=float(i + 1))))
    time.sleep(1.0)
    print("published", pub.get_subscription_count(), flush=True)
'''


def _record_ahead(tmp_path: Path, env: dict, topic: str, publisher: str) -> tuple[Path, str]:
    """A listener on `topic` first, then the recorder (which subscribes ahead), then AHEAD's
    `publisher` part run to its end; the recording and the recorder's log."""
    script = tmp_path / "ahead.py"
    script.write_text(AHEAD)
    listener = _start([str(script), "listener"], env, tmp_path / "listener.log")
    path, name = tmp_path / f"{publisher}.mcap", f"{publisher}_recorder"
    recorder = None
    try:
        _wait_for_text(tmp_path / "listener.log", "listening", listener)
        recorder, log = _record(tmp_path, env, [topic, "-o", str(path)], name)
        ahead = f"recording {topic} [geometry_msgs/msg/Twist] reliable/volatile (no publisher yet)"
        _wait_for_text(log, ahead, recorder)
        done = subprocess.run([sys.executable, str(script), publisher], env=env, capture_output=True,
                              text=True, timeout=90)
        assert "published 2" in done.stdout, done.stdout + done.stderr
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0, log.read_text()
    finally:
        for proc in (listener, recorder):  # a failed check leaves no process behind
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    return path, log.read_text()


def test_a_topic_subscribed_ahead_takes_the_history_its_publisher_keeps(ros_env, tmp_path):
    """The demo's follower listens (volatile) to the ground truth before sim serve starts, so the
    recorder subscribes ahead, volatile. sim serve keeps its truth for late joiners: once its
    publisher is discovered the recorder subscribes again to take that history (what was sent
    before a late match; on a loaded machine discovery took seconds), without a gap at the change
    and without writing twice what both subscriptions heard."""
    path, log = _record_ahead(tmp_path, ros_env, "/ahead_kept", "keeper")
    assert "recording /ahead_kept again reliable/transient_local" in log
    got = _decoded(path)["/ahead_kept"]
    # Each once, none lost; the history's come in after what was heard live (log time is reception).
    assert sorted(m.linear.x for _message, m in got) == [float(i + 1) for i in range(300)]


def test_a_topic_with_only_subscribers_is_recorded_from_its_first_message(ros_env, tmp_path):
    """/cmd_vel before a teleop starts: the kinematics listens, nobody publishes. The recorder
    subscribes then, not once it discovers the publisher (which lost a drive's first commands)."""
    path, _ = _record_ahead(tmp_path, ros_env, "/ahead", "talker")
    got = _decoded(path)["/ahead"]
    assert [m.linear.x for _message, m in got] == [1.0, 2.0, 3.0, 4.0, 5.0]
    with path.open("rb") as f:
        (channel,) = make_reader(f).get_summary().channels.values()
    (offer,) = from_yaml(channel.metadata["offered_qos_profiles"])  # the publisher's, known by then
    assert offer.reliability == "reliable" and channel.metadata["topic_type_hash"].startswith("RIHS01_")
