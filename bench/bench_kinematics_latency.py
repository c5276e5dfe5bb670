"""/cmd_vel -> /wheel_commands latency through DDS at 100 Hz, against a plain relay.

The kinematics node runs as its own process; this process publishes Twists at 100 Hz, each with
a unique forward speed, and recognises the first wheel command carrying it (straight driving:
every wheel rate is vx / r). Baseline: a minimal rclpy relay process (/cmd_vel in, a Twist out
on another topic, no work) measured the same way in the same run, so the ratio shows what the
kinematics adds on top of DDS and rclpy.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from _results import publish
from geometry_msgs.msg import Twist

from archimede_description import topics
from archimede_kinematics.model import default_model
from archimede_msgs.msg import WheelCommands

RESULTS = Path(__file__).resolve().parent / "results" / "bench_kinematics_latency.json"
RATE_HZ = 100.0
COUNT = 1000
BASE, STEP = 0.05, 1e-5  # vx of message i = BASE + i * STEP (well below the top speed)
RELAY_TOPIC = "/bench_kinematics_relay"
RELAY = f"""
import rclpy
from geometry_msgs.msg import Twist
rclpy.init()
node = rclpy.create_node("bench_relay")
pub = node.create_publisher(Twist, "{RELAY_TOPIC}", 10)
node.create_subscription(Twist, "{topics.CMD_VEL}", pub.publish, 10)
rclpy.spin(node)
"""


def _measure(decode, msg_type, topic) -> np.ndarray:
    node = rclpy.create_node("bench_kinematics_latency")
    pub = node.create_publisher(Twist, topics.CMD_VEL, 10)
    sent: dict[int, float] = {}
    latency: dict[int, float] = {}

    def on_reply(msg):
        now = time.perf_counter()
        i = decode(msg)
        if i is not None and i in sent and i not in latency:
            latency[i] = now - sent[i]

    node.create_subscription(msg_type, topic, on_reply, 100)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    # Wait for discovery: keep sending warm-up commands (index -1 never counts) until a reply comes.
    warm = Twist()
    warm.linear.x = BASE - 10 * STEP
    deadline = time.monotonic() + 30
    got_any = []
    node.create_subscription(msg_type, topic, lambda m: got_any.append(1), 10)
    while not got_any and time.monotonic() < deadline:
        pub.publish(warm)
        executor.spin_once(timeout_sec=0.05)
    if not got_any:
        raise RuntimeError(f"no reply on {topic}")
    period = 1.0 / RATE_HZ
    start = time.perf_counter()
    for i in range(COUNT):
        while time.perf_counter() < start + i * period:
            executor.spin_once(timeout_sec=max(0.0, start + i * period - time.perf_counter()))
        msg = Twist()
        msg.linear.x = BASE + i * STEP
        sent[i] = time.perf_counter()
        pub.publish(msg)
    end = time.perf_counter() + 1.0
    while time.perf_counter() < end:
        executor.spin_once(timeout_sec=0.01)
    executor.shutdown()
    node.destroy_node()
    lost = COUNT - len(latency)
    if lost > COUNT // 20:
        raise RuntimeError(f"{lost} of {COUNT} commands never came back on {topic}")
    return np.array(sorted(latency.values()))


def _start(args, env):
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return proc


def _stop(proc):
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


def main() -> dict:
    model = default_model()
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(60 + os.getpid() % 40))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    rclpy.init()

    def from_wheels(msg):
        vx = msg.wheel_rate[0] * model.radius
        return int(round((vx - BASE) / STEP)) if abs(msg.wheel_rate[0]) > 0 else None

    def from_twist(msg):
        return int(round((msg.linear.x - BASE) / STEP))

    figures = {"rate_hz": RATE_HZ, "commands": COUNT}
    relay = _start([sys.executable, "-c", RELAY], env)
    try:
        base = _measure(from_twist, Twist, RELAY_TOPIC)
    finally:
        _stop(relay)
    kin = _start([sys.executable, "-m", "archimede_kinematics.node", "--ros-args", "-p", "rate_hz:=50.0",
                  "-p", "mode:=GENERAL_ACKERMANN"], env)
    try:
        lat = _measure(from_wheels, WheelCommands, topics.WHEEL_COMMANDS)
    finally:
        _stop(kin)
    rclpy.shutdown()
    for name, arr in (("relay", base), ("kinematics", lat)):
        figures[name] = {"received": int(arr.size), "p50_ms": float(np.percentile(arr, 50) * 1e3),
                         "p99_ms": float(np.percentile(arr, 99) * 1e3), "max_ms": float(arr.max() * 1e3)}
    figures["p50_ratio_vs_relay"] = figures["kinematics"]["p50_ms"] / figures["relay"]["p50_ms"]
    figures["p99_ratio_vs_relay"] = figures["kinematics"]["p99_ms"] / figures["relay"]["p99_ms"]
    publish(RESULTS, figures)
    return figures


if __name__ == "__main__":
    main()
