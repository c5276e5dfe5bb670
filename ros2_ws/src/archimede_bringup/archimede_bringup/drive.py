"""`archimede drive`: teleoperate over topics for a set time, and say where the rover went.

Publishes geometry_msgs/Twist on /cmd_vel at --rate for --duration, then a zero twist, after
waiting up to --wait s for a subscriber (the kinematics node), so no command goes into the void.
With --report it also waits for the driver (/joint_states), follows the kinematics' /odom and,
when a simulator runs, its /ground_truth/odom, and prints (and with --out writes) where each was
when driving started and after the rover stopped: odometry against ground truth is the closed
loop's end-to-end check. Both odometries start at the origin facing +x (docs/sim-closed-loop.md),
so their displacements compare directly.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

from archimede_description import topics
from archimede_description.arguments import finite_number, positive_number
from archimede_description.outputs import output_file, replace_atomically

ODOM_TOPIC, JOINT_STATES_TOPIC = topics.ODOM, topics.JOINT_STATES
GROUND_TRUTH_TOPIC, CMD_VEL_TOPIC = topics.GROUND_TRUTH_ODOM, topics.CMD_VEL
SETTLE_S = 1.0  # s after the zero twist before the end poses are taken: the rover stops
# s the /cmd_vel subscriber count must hold still before the first command (at most GRAPH_LIMIT_S):
# a recorder that subscribes to a topic once it sees its publisher (`record -a`, every 0.25 s) would
# otherwise miss the first half second of commands, and a re-simulation of it would drive that short.
# (0.75 s still lost 0.18 s of commands in a loaded run: DDS discovery is the slow part.)
GRAPH_QUIET_S = 1.5
GRAPH_LIMIT_S = 4.0
PRIME_TIMEOUT_S = 2.0  # s: how long the first zero command may wait for its acknowledgements


@dataclass(frozen=True)
class Pose2D:
    x: float    # m
    y: float    # m
    yaw: float  # rad


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading of a quaternion (rotation about z of its Z-Y-X decomposition)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def displacement(start: Pose2D, end: Pose2D) -> dict[str, float]:
    """Travel from start to end: straight-line distance [m] and heading change [rad] in (-pi, pi]."""
    turn = math.remainder(end.yaw - start.yaw, 2.0 * math.pi)
    return {"dx": end.x - start.x, "dy": end.y - start.y,
            "distance": math.hypot(end.x - start.x, end.y - start.y), "yaw_change": turn}


def report(commanded: dict, odom: tuple[Pose2D, Pose2D] | None,
           truth: tuple[Pose2D, Pose2D] | None) -> dict:
    """The summary: what was commanded, what odometry and ground truth (if any) saw, and their ratio."""
    out: dict = {"commanded": commanded, "odom": None, "ground_truth": None}
    if odom is not None:
        out["odom"] = {"start": vars(odom[0]), "end": vars(odom[1]), **displacement(*odom)}
    if truth is not None:
        out["ground_truth"] = {"start": vars(truth[0]), "end": vars(truth[1]), **displacement(*truth)}
    if odom is not None and truth is not None and out["ground_truth"]["distance"] > 0.0:
        out["odom_over_ground_truth_distance"] = out["odom"]["distance"] / out["ground_truth"]["distance"]
    return out


MOVED_SHARE = 0.5  # of the commanded motion, over the commands' simulated time: the rover drove
ODOM_AGREEMENT = (0.1, 0.02)  # odometry within 10 % of the ground truth's travel plus 2 cm (or rad)


def verdict(commanded: dict, summary: dict, sim_seconds: float) -> list[str]:
    """What the ground truth says did not happen (empty: the drive did what was commanded, and
    odometry saw it): at least MOVED_SHARE of the commanded distance and turn over the commands'
    simulated duration, and odometry within ODOM_AGREEMENT of it."""
    truth, odom = summary["ground_truth"], summary["odom"]
    problems = []
    distance = math.hypot(commanded["vx"], commanded["vy"]) * sim_seconds
    turn = abs(commanded["wz"]) * sim_seconds
    if distance > 0.01 and truth["distance"] < MOVED_SHARE * distance:
        problems.append(f"the rover moved {truth['distance']:.3f} m of the {distance:.3f} m commanded")
    if turn > 0.05 and abs(truth["yaw_change"]) < MOVED_SHARE * turn:
        problems.append(f"the rover turned {truth['yaw_change']:.3f} rad of the {turn:.3f} rad commanded")
    rel, absolute = ODOM_AGREEMENT
    if abs(odom["distance"] - truth["distance"]) > rel * truth["distance"] + absolute:
        problems.append(f"odometry says {odom['distance']:.3f} m, the ground truth {truth['distance']:.3f} m")
    if abs(odom["yaw_change"] - truth["yaw_change"]) > rel * abs(truth["yaw_change"]) + absolute:
        problems.append(f"odometry says {odom['yaw_change']:.3f} rad, the ground truth "
                        f"{truth['yaw_change']:.3f} rad")
    return problems


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede drive", description=__doc__.split("\n\n")[0])
    p.add_argument("--vx", type=finite_number("--vx"), default=0.0, help="forward speed [m/s]")
    p.add_argument("--vy", type=finite_number("--vy"), default=0.0, help="leftward speed [m/s]")
    p.add_argument("--wz", type=finite_number("--wz"), default=0.0,
                   help="turn rate, counter-clockwise [rad/s]")
    p.add_argument("--duration", type=positive_number("--duration", high=86400.0, unit="s"), required=True,
                   help="seconds to drive")
    # At least 1 Hz: slower commands let the kinematics' command timeout stop the rover between them.
    p.add_argument("--rate", type=finite_number("--rate", low=1.0, high=1000.0, unit="Hz"), default=20.0,
                   help="command rate [Hz]")
    p.add_argument("--wait", type=positive_number("--wait", high=3600.0, unit="s"), default=10.0,
                   help="seconds to wait for a /cmd_vel subscriber (and, with --report, for /odom)")
    p.add_argument("--report", action="store_true", help="report odometry and ground truth travel")
    p.add_argument("--ground-truth", action="store_true",
                   help=f"with --report, wait for {GROUND_TRUTH_TOPIC} (a simulator), and fail (exit 1) "
                        "unless the rover did what was commanded and odometry agrees")
    p.add_argument("--out", type=output_file("--out"), help="also write the report as JSON here")
    return p


class _Follower:
    """The latest pose on an Odometry topic."""

    def __init__(self, node, topic: str):
        from nav_msgs.msg import Odometry

        self.latest: Pose2D | None = None
        self.stamp = 0.0  # of the latest, on the publisher's clock (simulated time in a simulation)
        node.create_subscription(Odometry, topic, self._on, 10)

    def _on(self, msg) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self.latest = Pose2D(p.x, p.y, yaw_of(q.x, q.y, q.z, q.w))
        self.stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _spin_for(executor, seconds: float, until=lambda: False) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if until():
            return True
        executor.spin_once(timeout_sec=0.02)
    return until()


def _graph_settled(executor, pub, quiet_s: float = GRAPH_QUIET_S, limit_s: float = GRAPH_LIMIT_S) -> None:
    """Until nothing new has subscribed to `pub` for quiet_s (or limit_s has passed)."""
    count, since = pub.get_subscription_count(), time.monotonic()
    end = since + limit_s
    while time.monotonic() < end and time.monotonic() - since < quiet_s:
        executor.spin_once(timeout_sec=0.02)
        if pub.get_subscription_count() != count:
            count, since = pub.get_subscription_count(), time.monotonic()


def _primed(pub) -> None:
    """One zero command (a stop, nothing to a rover at rest), then until every reliable subscriber
    has acknowledged it (at most PRIME_TIMEOUT_S): a reader the publisher already counts may not
    have matched it back yet, and a volatile topic's first command then reached the kinematics but
    not a recorder (one of 60 lost in a loaded CI run)."""
    from geometry_msgs.msg import Twist
    from rclpy.duration import Duration

    pub.publish(Twist())
    pub.wait_for_all_acked(Duration(seconds=PRIME_TIMEOUT_S))


def run(args) -> int:
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node("archimede_drive")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        pub = node.create_publisher(Twist, CMD_VEL_TOPIC, 10)
        odom = _Follower(node, ODOM_TOPIC) if args.report else None
        truth = _Follower(node, GROUND_TRUTH_TOPIC) if args.report else None
        if not _spin_for(executor, args.wait, lambda: pub.get_subscription_count() > 0):
            print(f"archimede drive: nothing subscribes to {CMD_VEL_TOPIC} after {args.wait:g} s "
                  "(is the stack up? ./archimede up ...)", file=sys.stderr)
            return 1
        _graph_settled(executor, pub)
        _primed(pub)
        if odom is not None:
            from sensor_msgs.msg import JointState

            joints = []
            node.create_subscription(JointState, JOINT_STATES_TOPIC, joints.append, 10)
            for what, ready in ((f"joint states on {JOINT_STATES_TOPIC} (is a driver up?)", lambda: joints),
                                (f"odometry on {ODOM_TOPIC}", lambda: odom.latest is not None)):
                if not _spin_for(executor, args.wait, ready):
                    print(f"archimede drive: no {what} after {args.wait:g} s", file=sys.stderr)
                    return 1
            if args.ground_truth:
                if not _spin_for(executor, args.wait, lambda: truth.latest is not None):
                    print(f"archimede drive: no ground truth on {GROUND_TRUTH_TOPIC} after {args.wait:g} s "
                          "(is a simulator up? ./archimede up sim)", file=sys.stderr)
                    return 1
            else:  # take it if a simulator is already talking
                _spin_for(executor, 0.5, lambda: truth.latest is not None)
        starts = (odom.latest, truth.latest) if odom is not None else (None, None)
        truth_t0 = truth.stamp if truth is not None else 0.0
        command = Twist()
        command.linear.x, command.linear.y, command.angular.z = args.vx, args.vy, args.wz
        period = 1.0 / args.rate
        t0 = time.monotonic()
        sent = 0
        while time.monotonic() - t0 < args.duration:
            pub.publish(command)
            sent += 1
            _spin_for(executor, max(0.0, t0 + sent * period - time.monotonic()))
        for _ in range(3):
            pub.publish(Twist())
            _spin_for(executor, period)
        print(f"sent {sent} commands in {time.monotonic() - t0:.2f} s, then zero", flush=True)
        if odom is None:
            return 0
        sim_seconds = truth.stamp - truth_t0  # the commands' duration on the simulator's clock
        _spin_for(executor, SETTLE_S)
        commanded = {"vx": args.vx, "vy": args.vy, "wz": args.wz, "duration": args.duration}
        if args.ground_truth:
            commanded["sim_duration"] = sim_seconds
        odom_pair = (starts[0], odom.latest)
        truth_pair = (starts[1], truth.latest) if starts[1] is not None and truth.latest is not None else None
        summary = report(commanded, odom_pair, truth_pair)
        text = json.dumps(summary, indent=2)
        print(text)
        if args.out is not None:
            try:
                replace_atomically(args.out, lambda tmp: tmp.write_text(text + "\n"))
            except OSError as exc:
                print(f"archimede drive: --out {args.out}: cannot write: {exc.strerror or exc}",
                      file=sys.stderr)
                return 1
        if args.ground_truth:
            problems = verdict(commanded, summary, sim_seconds) if truth_pair else ["no ground truth"]
            for problem in problems:
                print(f"archimede drive: {problem}", file=sys.stderr)
            return 1 if problems else 0
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def main(argv: list[str]) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.ground_truth and not args.report:
        parser.error("--ground-truth needs --report")
    try:
        return run(args)
    except KeyboardInterrupt:
        return 130


__all__ = ["Pose2D", "displacement", "main", "report", "verdict", "yaw_of"]
