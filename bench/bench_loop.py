"""The closed loop as users run it: latency, loop rate, stopping and the simulator's pace, idle and
beside two CPU-bound processes.

Each stack is `archimede up fake` or `archimede up sim` as shipped (the real launcher, nothing
overridden), one after the other in this run, first idle and then with two `while True: pass`
processes beside it. Per trial, from rest, this process publishes a 0.2 m/s forward /cmd_vel at
20 Hz for 1.5 s and then stops commanding; it notes:
  - latency: from its first command (its own clock) to the first /joint_states with all four wheels
    turning at 5 % of v / R;
  - loop rate: /joint_states messages per second of the stack's clock while driving (simulated time
    for sim: its stamps), against the driver's 100 Hz;
  - stop delay: from the last command to the wheels below 0.05 rad/s for good, on the stack's clock
    (sim: /ground_truth/joint_states, the wheels themselves; fake: /joint_states);
  - for sim, the real-time factor while driving from its diagnostics (simulated s per wall s, and the
    model's capacity: simulated s per wall s spent stepping).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _results import publish

from archimede_description import load_rover

RESULTS = Path(__file__).resolve().parent / "results" / "loop.json"
SPEED = 0.2  # m/s
DRIVE_S = 1.5
MOVING = 0.05  # fraction of the wheel rate that counts as turning
STOPPED_RATE = 0.05  # rad/s
ROVER = load_rover()
WHEELS = ("fl", "fr", "rl", "rr")


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _measure(profile: str, trials: int, hogs: int) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    sim = profile == "sim"
    rate_goal = SPEED / ROVER.geometry.rolling_radius
    got = {"joints": [], "wheels": [], "diag": [], "clock": [0.0], "first_turning": None}

    def rates(msg):
        index = {n: k for k, n in enumerate(msg.name)}
        return [msg.velocity[index[f"wheel_{w}"]] for w in WHEELS if f"wheel_{w}" in index]

    def on_joints(msg):
        got["joints"].append(msg)
        r = rates(msg)
        if len(r) == 4 and all(v > MOVING * rate_goal for v in r) and got["first_turning"] is None:
            got["first_turning"] = time.perf_counter()
        if not sim:
            got["wheels"].append((_stamp(msg), max(abs(v) for v in r) if r else 0.0))

    def on_truth(msg):
        got["wheels"].append((_stamp(msg), max(abs(v) for v in rates(msg))))

    def on_diag(msg):
        for s in msg.status:
            if s.name == "sim: plant":
                got["diag"].append({kv.key: kv.value for kv in s.values} | {"driving": got.get("driving")})

    load = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
            for _ in range(hogs)]
    stack = subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", "up", profile],
                             stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(f"bench_loop_{profile}", context=ctx)
    node.create_subscription(JointState, "/joint_states", on_joints, 100)
    if sim:
        node.create_subscription(JointState, "/ground_truth/joint_states", on_truth, 100)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        node.create_subscription(Clock, "/clock",
                                 lambda m: got["clock"].append(m.clock.sec + 1e-9 * m.clock.nanosec),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    pub = node.create_publisher(Twist, "/cmd_vel", 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    def spin_for(seconds, every=None):
        end, next_call = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + 0.05
            executor.spin_once(timeout_sec=0.002)

    def now_on_stack_clock():
        return got["clock"][-1] if sim else time.time()

    go = Twist()
    go.linear.x = SPEED
    latencies, loop_rates, stops = [], [], []
    try:
        end = time.monotonic() + 120
        while not (got["joints"] and pub.get_subscription_count() > 0) and time.monotonic() < end:
            spin_for(0.1)
        spin_for(3.0)
        for _ in range(trials):
            got["first_turning"] = None
            got["driving"] = True
            n0 = len(got["joints"])
            start = time.perf_counter()
            spin_for(DRIVE_S, every=lambda: pub.publish(go))
            last = now_on_stack_clock()
            got["driving"] = False
            driving = got["joints"][n0:]
            if got["first_turning"] is not None:
                latencies.append(got["first_turning"] - start)
            if len(driving) > 2:
                span = _stamp(driving[-1]) - _stamp(driving[0])
                loop_rates.append((len(driving) - 1) / span)
            spin_for(2.0)
            after = [(t, r) for t, r in got["wheels"] if t >= last]
            moving = [t for t, r in after if r >= STOPPED_RATE]
            stops.append((moving[-1] - last) if moving else 0.0)
            spin_for(0.3 + random.random() * 0.2)  # decorrelate from the stack's cycles
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        os.killpg(stack.pid, signal.SIGINT)
        stack.wait(timeout=60)
        for proc in load:
            proc.kill()

    def pct(values, scale=1e3, unit="ms"):
        a = np.array(values) * scale
        return {f"p50_{unit}": round(float(np.percentile(a, 50)), 2),
                f"max_{unit}": round(float(a.max()), 2), "n": len(values)} if len(a) else None

    out = {"cmd_vel_to_wheels_turning": pct(latencies),
           "joint_states_per_second_of_stack_clock": round(float(np.median(loop_rates)), 1)
           if loop_rates else None,
           "stop_delay_at_the_wheel": pct(stops, 1.0, "s"),
           "load_average_1": round(os.getloadavg()[0], 2)}
    if sim:
        driving = [d for d in got["diag"] if d.get("driving")]
        rtf = [float(d["real_time_factor"]) for d in driving]
        capacity = [float(d["capacity_real_time_factor"]) for d in driving
                    if d["capacity_real_time_factor"] != "inf"]
        out["real_time_factor_while_driving"] = {"median": round(float(np.median(rtf)), 2),
                                                 "min": round(float(np.min(rtf)), 2), "windows": len(rtf)}
        out["capacity_real_time_factor_while_driving"] = round(float(np.median(capacity)), 2)
        out["behind_real_time_s_at_end"] = (float(got["diag"][-1]["behind_real_time_s"]) if got["diag"]
                                            else None)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10, help="drives per stack and load (default 10)")
    args = parser.parse_args(argv)
    # A private domain, loopback only, so the bench hears neither another run nor a user's stack.
    os.environ["ROS_DOMAIN_ID"] = str(1 + (os.getpid() + random.randrange(1000)) % 101)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    figures = {"speed_m_s": SPEED, "drive_s": DRIVE_S, "driver_rate_hz": 100.0, "cpus": os.cpu_count()}
    for hogs in (0, 2):
        for profile in ("fake", "sim"):
            figures[f"{profile}, {hogs} CPU hogs"] = _measure(profile, args.trials, hogs)
    publish(RESULTS, figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
