"""The live view through a real WebSocket client speaking the Foxglove protocol.

robot_state and view run as processes; this test publishes the driver's /joint_states and a
simulator's /ground_truth/joint_states and /ground_truth/odom over DDS, connects with the
`websockets` client, reads the server's advertisements, subscribes, and decodes the binary
message frames with mcap_ros2's CDR decoder built from the schema text the server advertised
(nothing of rclpy's), then checks what the view says against what was published.
"""

from __future__ import annotations

import json
import math
import re
import struct
import subprocess
import sys
import time

import pytest

from archimede_bringup.launcher import find_executable
from archimede_bringup.view.layout import layout_json, topics_used
from archimede_bringup.view.state import TOPICS
from archimede_description import load_rover
from archimede_description.frames import quaternion
from archimede_description.robot import robot_model, urdf_text

pytestmark = pytest.mark.dds
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
STEER_FL = 0.3
BETA_RR_2 = -0.12


@pytest.fixture(scope="module")
def view(ros_env):
    procs = [subprocess.Popen([str(find_executable("archimede_bringup", "robot_state"))], env=ros_env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT),
             subprocess.Popen([str(find_executable("archimede_bringup", "view")),
                               "--ros-args", "-p", "port:=0"],
                              env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)]
    port = None
    deadline = time.monotonic() + 60
    while port is None and time.monotonic() < deadline:
        line = procs[1].stdout.readline()
        assert line, "view exited before serving"
        found = re.search(r"ws://[^:]+:(\d+)", line)
        port = int(found.group(1)) if found else None
    yield port
    for p in reversed(procs):
        p.terminate()
        p.wait(timeout=15)


class Publisher:
    def __init__(self):
        import rclpy
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("view_test_publisher", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.JointState, self.Odometry = JointState, Odometry
        self.motors = self.node.create_publisher(JointState, "/joint_states", 10)
        self.passive = self.node.create_publisher(JointState, "/ground_truth/joint_states", 10)
        self.truth = self.node.create_publisher(Odometry, "/ground_truth/odom", 10)
        self.node.create_timer(0.05, self.publish)
        self.x = 0.0

    def publish(self) -> None:
        js = self.JointState()
        js.name = ["steer_fl", "steer_fr", "wheel_fl"]
        js.position, js.velocity = [STEER_FL, 0.0, 1.0], [0.5, 0.0, 2.0]
        self.motors.publish(js)
        gt = self.JointState()
        gt.name = ["phi", "beta_rr_2", "steer_fl", "x"]  # the sim's steer_fl must not override the driver's
        gt.position, gt.velocity = [0.05, BETA_RR_2, -1.0, 9.0], [0.0, 0.0, 0.0, 0.0]
        self.passive.publish(gt)
        odom = self.Odometry()
        self.x += 0.02
        odom.pose.pose.position.x = self.x
        pitch = 0.1
        odom.pose.pose.orientation.y, odom.pose.pose.orientation.w = math.sin(pitch / 2), math.cos(pitch / 2)
        self.truth.publish(odom)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


class FoxgloveClient:
    """The client side of the Foxglove WebSocket protocol: advertise, subscribe, message data."""

    def __init__(self, port: int):
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=20)
        self.channels: dict[int, dict] = {}
        self.subscribed: dict[int, int] = {}  # subscription id -> channel id
        self.messages: dict[str, list[bytes]] = {}

    def pump(self, seconds: float, publisher: Publisher | None = None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if publisher is not None:
                publisher.spin(0.01)
            try:
                frame = self.ws.recv(timeout=0.05)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["id"]] = ch
            elif frame[0] == 0x01:  # message data: opcode, subscription id, log time, payload
                sub, _log_time = struct.unpack_from("<IQ", frame, 1)
                topic = self.channels[self.subscribed[sub]]["topic"]
                self.messages.setdefault(topic, []).append(frame[13:])

    def subscribe(self, topics) -> None:
        subs = []
        for cid, ch in self.channels.items():
            if ch["topic"] in topics and cid not in self.subscribed.values():
                sid = len(self.subscribed) + 1
                self.subscribed[sid] = cid
                subs.append({"id": sid, "channelId": cid})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def decode(self, topic: str, index: int = -1):
        from mcap_ros2._dynamic import generate_dynamic

        ch = next(c for c in self.channels.values() if c["topic"] == topic)
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
        decoders = generate_dynamic(ch["schemaName"], ch["schema"])
        return decoders[ch["schemaName"]](self.messages[topic][index])

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def publisher(view):
    p = Publisher()
    yield p
    p.close()


WANTED = ["/robot_description", "/tf", "/tf_static", TOPICS["joints"], TOPICS["attitude"],
          TOPICS["ground_truth_path"]]


def _connected(port, publisher) -> FoxgloveClient:
    client = FoxgloveClient(port)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not set(WANTED) <= {c["topic"] for c in client.channels.values()}:
        client.pump(0.2, publisher)
    missing = set(WANTED) - {c["topic"] for c in client.channels.values()}
    assert not missing, f"not advertised: {missing}"
    return client


def test_the_view_serves_the_model_its_links_and_plots(view, publisher):
    client = _connected(view, publisher)
    try:
        client.subscribe(WANTED)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not all(client.messages.get(t) for t in WANTED):
            client.pump(0.2, publisher)
        counts = {t: len(client.messages.get(t, [])) for t in WANTED}
        assert all(counts.values()), counts
        # The model: the URDF generated from the rover description, sent again to this late client.
        assert client.decode("/robot_description").data == urdf_text(load_rover())
        static = client.decode("/tf_static").transforms
        assert {(t.header.frame_id, t.child_frame_id) for t in static} >= {("base_link", "chassis")}
        # Every link's transform, the steer joint at the driver's angle (not the simulator's).
        tf = client.decode("/tf").transforms
        children = {t.child_frame_id for t in tf}
        for link in ("wheel_fl", "steer_rr", "module2_rl", "bogie_left", "ground_truth/wheel_fl",
                     "ground_truth/base_link"):
            assert link in children, link
        steer = next(t for t in tf if t.child_frame_id == "steer_fl")
        joint = next(j for j in robot_model(load_rover()).joints if j.name == "steer_fl")
        r = steer.transform.rotation
        assert steer.header.frame_id == "module2_fl"
        assert (r.x, r.y, r.z, r.w) == pytest.approx(quaternion(joint.pose(STEER_FL).rotation))
        assert (r.x, r.y, r.z, r.w) != pytest.approx(quaternion(joint.pose(0.0).rotation))
        # The plot topic: every joint in the model's order, passive ones from the simulator.
        joints = client.decode(TOPICS["joints"])
        pos = dict(zip(joints.name, joints.position, strict=True))
        assert pos["steer_fl"] == pytest.approx(STEER_FL)
        assert pos["beta_rr_2"] == pytest.approx(BETA_RR_2)
        assert pos["phi"] == pytest.approx(0.05) and pos["steer_rl"] == 0.0
        attitude = client.decode(TOPICS["attitude"]).vector
        assert (attitude.x, attitude.y) == pytest.approx((0.0, 0.1))
        path = client.decode(TOPICS["ground_truth_path"])
        assert path.header.frame_id == "odom" and len(path.poses) >= 2
        xs = [p.pose.position.x for p in path.poses]
        assert xs == sorted(xs)
    finally:
        client.close()


def test_the_shipped_layout_is_the_generated_one_and_names_served_topics(repo_root):
    shipped = (repo_root / "ros2_ws/src/archimede_bringup/config/foxglove-layout.json").read_text()
    assert shipped == layout_json(), "regenerate: python -m archimede_bringup.view.layout > config/..."
    assert topics_used(shipped) <= set(TOPICS.values())
    needed = {TOPICS["joints"], TOPICS["attitude"], TOPICS["odom_path"], TOPICS["description"]}
    assert needed <= topics_used(shipped)


def test_a_bad_port_is_refused(ros_env):
    proc = subprocess.run([str(find_executable("archimede_bringup", "view")),
                           "--ros-args", "-p", "port:=70000"],
                          env=ros_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "port" in proc.stderr and "out of range" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    cli = subprocess.run([sys.executable, "-m", "archimede_bringup.cli", "view", "--port", "1e308"],
                         env=ros_env, capture_output=True, text=True, timeout=60)
    assert cli.returncode == 2 and "--port must be a whole number" in cli.stderr
