"""The closed loop's speed: the simulator's real-time factor while driving, and command latency.

Two stacks, one after the other in this run, each as real processes on a pty and DDS (the
`fake` and `sim` profiles' driver and kinematics, their parameters from archimede_bringup.stack):
  fake: fakebus (free motor shafts) + driver + kinematics
  sim:  sim serve (the 23-DOF rover) + driver + kinematics
Per trial, from rest, this process starts publishing a 0.2 m/s forward /cmd_vel at 20 Hz and
notes when (its own clock, on arrival) the first /joint_states shows all four wheels turning
(5 % of v / R) and, for sim, the first /ground_truth/odom with the chassis moving (5 % of v);
then it stops commanding and waits for rest. The fake stack's /cmd_vel -> /joint_states is the
baseline: the sim's extra latency is what the rover's inertia and the tyres add, plus the
ground-truth publishing period. The sim serve process reports (its /diagnostics) the sim seconds
per wall second of plant stepping and that stepping's share of one core; the serve process's
whole CPU share is read from /proc over the driving trials.
"""

from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import publish

from archimede_bringup.launcher import ros_value
from archimede_bringup.stack import PROFILES
from archimede_description import load_rover

RESULTS = Path(__file__).resolve().parent / "results" / "loop.json"
SPEED = 0.2  # m/s
MOVING = 0.05  # fraction of the commanded speed / wheel rate that counts as moving
GROUND_TRUTH_HZ = 200.0
ROVER = load_rover()


def _node_command(spec, link) -> list[str]:
    module = {"driver_node": "archimede_driver.node", "kinematics_node": "archimede_kinematics.node"}
    params = dict(spec.parameters)
    if "port" in params:
        params["port"] = str(link)
    cmd = [sys.executable, "-m", module[spec.executable], "--ros-args", "-r", f"__node:={spec.name}"]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={ros_value(value)}"]
    return cmd


def _start(profile: str, link: Path, env: dict) -> list[subprocess.Popen]:
    if profile == "sim":
        bus = [sys.executable, "-m", "archimede_sim.cli", "serve", "--link", str(link),
               "--rate", str(GROUND_TRUTH_HZ)]
    else:
        bus = [sys.executable, "-m", "archimede_driver.fakebus_cli", "--link", str(link)]
    procs = [subprocess.Popen(bus, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    end = time.monotonic() + 60
    while not link.exists():
        if time.monotonic() > end or procs[0].poll() is not None:
            raise RuntimeError(f"{profile}: the bus never made its link {link}")
        time.sleep(0.05)
    for spec in PROFILES[profile][1:]:
        procs.append(subprocess.Popen(_node_command(spec, link), env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
    return procs


def _stop(procs: list[subprocess.Popen]) -> None:
    for proc in reversed(procs):
        proc.send_signal(2)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _measure(profile: str, trials: int) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    rate_goal = SPEED / ROVER.geometry.wheel_radius
    state = {"wheels_at": None, "truth_at": None, "wheels_still": True, "truth_still": True, "diag": []}

    def on_joints(msg):
        rates = dict(zip(msg.name, msg.velocity, strict=True))
        moving = all(rates[f"wheel_{w}"] > MOVING * rate_goal for w in ("fl", "fr", "rl", "rr"))
        if moving and state["wheels_at"] is None:
            state["wheels_at"] = time.perf_counter()
        state["wheels_still"] = all(abs(rates[f"wheel_{w}"]) < 0.01 for w in ("fl", "fr", "rl", "rr"))

    def on_truth(msg):
        vx = msg.twist.twist.linear.x
        if vx > MOVING * SPEED and state["truth_at"] is None:
            state["truth_at"] = time.perf_counter()
        state["truth_still"] = abs(vx) < 0.002

    def on_diag(msg):
        for s in msg.status:
            if s.name == "sim: plant" and state.get("driving"):
                state["diag"].append({kv.key: kv.value for kv in s.values})

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        procs = _start(profile, Path(tmp) / "bus", env)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = rclpy.create_node(f"bench_loop_{profile}", context=ctx)
        node.create_subscription(JointState, "/joint_states", on_joints, 50)
        node.create_subscription(Odometry, "/ground_truth/odom", on_truth, 50)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        pub = node.create_publisher(Twist, "/cmd_vel", 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def spin_until(predicate, timeout, every=None):
            end, next_call = time.monotonic() + timeout, 0.0
            while time.monotonic() < end:
                if every is not None and time.monotonic() >= next_call:
                    every()
                    next_call = time.monotonic() + 0.05
                executor.spin_once(timeout_sec=0.002)
                if predicate():
                    return True
            return False

        go, halt = Twist(), Twist()
        go.linear.x = SPEED
        sim = profile == "sim"
        try:
            # Discovery: the driver is up and the wheels report, the subscription to /cmd_vel is matched.
            if not spin_until(lambda: pub.get_subscription_count() > 0 and state["wheels_still"], 60):
                raise RuntimeError(f"{profile}: the stack never came up")
            spin_until(lambda: False, 2.0)
            wheels, truth = [], []
            cpu0, wall0, driving_wall = _cpu_seconds(procs[0].pid), time.monotonic(), 0.0
            for _ in range(trials):
                state.update(wheels_at=None, truth_at=None, driving=True)
                start = time.perf_counter()
                pub.publish(go)
                done = (lambda: state["wheels_at"] and state["truth_at"]) if sim else (
                    lambda: state["wheels_at"])
                if not spin_until(done, 5.0, every=lambda: pub.publish(go)):
                    raise RuntimeError(f"{profile}: no motion within 5 s of a command")
                wheels.append(state["wheels_at"] - start)
                if sim:
                    truth.append(state["truth_at"] - start)
                spin_until(lambda: False, 0.5, every=lambda: pub.publish(go))  # keep driving a little
                driving_wall += time.perf_counter() - start
                state["driving"] = False
                pub.publish(halt)
                still = (lambda: state["wheels_still"] and state["truth_still"]) if sim else (
                    lambda: state["wheels_still"])
                spin_until(still, 5.0)
                spin_until(lambda: False, 0.2 + random.random() * 0.1)  # decorrelate from the bus cycles
            cpu_share = (_cpu_seconds(procs[0].pid) - cpu0) / (time.monotonic() - wall0)
        finally:
            node.destroy_node()
            rclpy.shutdown(context=ctx)
            _stop(procs)

    def pct(values):
        a = np.array(values) * 1e3
        return {"p50_ms": round(float(np.percentile(a, 50)), 2),
                "p99_ms": round(float(np.percentile(a, 99)), 2), "n": len(values)}

    out = {"cmd_vel_to_joint_states": pct(wheels), "bus_process_core_share": round(cpu_share, 3)}
    if sim:
        def finite(key):
            return [float(d[key]) for d in state["diag"] if d[key] != "inf"]

        rtf, share, cpu_rtf = finite("real_time_factor"), finite("stepping_core_share"), finite(
            "cpu_real_time_factor")
        out["cmd_vel_to_ground_truth_motion"] = pct(truth)
        out["plant_real_time_factor_while_driving"] = {"median": round(float(np.median(rtf)), 2),
                                                       "min": round(float(np.min(rtf)), 2),
                                                       "windows": len(rtf)}
        out["plant_cpu_real_time_factor_while_driving"] = round(float(np.median(cpu_rtf)), 2)
        out["plant_stepping_core_share_while_driving"] = round(float(np.median(share)), 4)
        out["skipped_s"] = float(state["diag"][-1]["skipped_s"]) if state["diag"] else None
        out["driving_wall_s"] = round(driving_wall, 2)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20, help="commands per stack (default 20)")
    args = parser.parse_args(argv)
    # A private domain, loopback only, so the bench hears neither another run nor a user's stack.
    os.environ["ROS_DOMAIN_ID"] = str(1 + (os.getpid() + random.randrange(1000)) % 101)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    fake = _measure("fake", args.trials)
    sim = _measure("sim", args.trials)
    ratio = (sim["cmd_vel_to_ground_truth_motion"]["p50_ms"] / fake["cmd_vel_to_joint_states"]["p50_ms"])
    figures = {
        "speed_m_s": SPEED,
        "ground_truth_hz": GROUND_TRUTH_HZ,
        "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()],
        "fake": fake,
        "sim": sim,
        "sim_ground_truth_p50_over_fake_joint_states_p50": round(ratio, 2),
        "sim_joint_states_p50_over_fake_joint_states_p50": round(
            sim["cmd_vel_to_joint_states"]["p50_ms"] / fake["cmd_vel_to_joint_states"]["p50_ms"], 2),
    }
    publish(RESULTS, figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
