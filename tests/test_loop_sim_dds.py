"""The closed loop as users run it, on a busy machine: `archimede up sim` with two CPU-bound processes
beside it, driven over /cmd_vel, judged by the simulator's ground truth.

The stack is the shipped `sim` profile started by the real launcher (nothing overridden): the
simulator and the bus's responder, the driver and the kinematics in their own processes, real
Dynamixel bytes on a pseudo-terminal, real DDS, everything on the simulator's /clock. The test only
talks ROS topics. All times compared are simulated time (the stamps and /clock): on a loaded
machine the stack may run slower than real time, which is what simulated time is for. This is a
test of behaviour under load, not of time: nothing here asserts how fast anything ran.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from archimede_description import load_rover

pytestmark = pytest.mark.dds

ROVER = load_rover()
SPEED = 0.2  # m/s forward
DRIVE_S = 3.0  # s of commands, simulated time
TURN_RATE = 0.3  # rad/s
ODOM_TOLERANCE = (0.05, 0.01)  # kinematics odometry against ground truth: 5 % of the distance + 1 cm
YAW_TOLERANCE = 0.02  # odometry's turn within 2 % of the ground truth's
STOP_WITHIN_S = 0.5  # wheels below STOPPED_RATE this long after the last command, at the wheel
STOPPED_RATE = 0.05  # rad/s
HOGS = 2


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _yaw(pose) -> float:
    from archimede_bringup.drive import yaw_of

    q = pose.orientation
    return yaw_of(q.x, q.y, q.z, q.w)


@pytest.fixture(scope="module")
def hogs():
    """Two CPU-bound processes beside the stack for the whole module, as on a busy 2-core machine:
    other programs, in sessions of their own (a kernel that shares CPU time between sessions would
    otherwise take their share from this test's own peer rather than from the stack)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
             for _ in range(HOGS)]
    yield procs
    for p in procs:
        p.kill()
        p.wait()


@pytest.fixture(scope="module")
def stack(ros_env, hogs):
    proc = subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", "up", "sim"], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    state = {"proc": proc, "output": None}
    yield state
    if state["output"] is None:
        state["output"] = _stop(proc)


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C, as a user stops `archimede up`
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    return proc.stdout.read()


@pytest.fixture(scope="module")
def peer(stack, spin_until):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("loop_test_peer", context=ctx)
    got = {"truth": [], "odom": [], "joints": [], "truth_joints": [], "imu": [], "sim_diag": [],
           "bus_diag": [], "clock": [0.0]}
    node.create_subscription(Odometry, "/ground_truth/odom", got["truth"].append, 100)
    node.create_subscription(Odometry, "/odom", got["odom"].append, 100)
    node.create_subscription(JointState, "/joint_states", got["joints"].append, 100)
    node.create_subscription(JointState, "/ground_truth/joint_states", got["truth_joints"].append, 100)
    node.create_subscription(Imu, "/imu", got["imu"].append, 100)
    # Only the newest /clock matters, and a peer that falls behind (a starved machine) then takes
    # one rather than a queue of stale ones: 200 Hz of clock was the largest share of its work.
    node.create_subscription(Clock, "/clock",
                             lambda m: got["clock"].append(m.clock.sec + 1e-9 * m.clock.nanosec),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def on_diag(msg):
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values} | {"level": s.level, "message": s.message}
            if s.name == "sim: plant":
                got["sim_diag"].append(values)
            elif s.name == "driver: bus":
                got["bus_diag"].append(values)

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    pub = node.create_publisher(Twist, "/cmd_vel", 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    class Peer:
        def spin_until(self, predicate, timeout, every=None):
            return spin_until(executor, predicate, timeout, every, stack["proc"])

        def drive(self, vx, wz, seconds, vy=0.0):
            """Publish the twist at 20 Hz (real time) until `seconds` of simulated time have passed,
            then stop publishing; returns the simulated times of the first and the last command.

            The commands go out from a thread of their own, as a teleop's timer does: this peer also
            takes every stream the stack publishes, and on a starved machine falls behind in them;
            its commands must not wait for that."""
            msg = Twist()
            msg.linear.x, msg.linear.y, msg.angular.z = float(vx), float(vy), float(wz)
            # Take the messages that queued while nobody spun (between tests) first: started from the
            # last /clock heard in the previous test, a loaded machine's gap between tests counted as
            # driving time, and a CI run's drive ended after its first commands, the wheels still.
            self.spin_until(lambda: False, 0.3)
            first = got["clock"][-1]
            done = lambda: got["clock"][-1] - first >= seconds  # noqa: E731
            stop = threading.Event()

            def send():
                pub.publish(msg)
                while not stop.wait(0.05):
                    pub.publish(msg)

            sender = threading.Thread(target=send)
            sender.start()
            try:
                moved = self.spin_until(done, 20 * seconds + 10)
            finally:
                stop.set()
                sender.join()
            assert moved, f"simulated time moved {got['clock'][-1] - first:.3f} s in {20 * seconds + 10:g} s"
            return first, got["clock"][-1]

        def settle(self):
            """Wait (no command) until the ground truth says the rover stands still."""
            def still():
                t = got["truth"][-1].twist.twist
                return abs(t.linear.x) < 0.005 and abs(t.linear.y) < 0.005 and abs(t.angular.z) < 0.005
            assert self.spin_until(still, 30), "the rover did not come to rest"
            self.spin_until(lambda: False, 0.5)

    p = Peer()
    p.got = got
    ready = lambda: got["truth"] and got["joints"] and got["odom"] and got["bus_diag"]  # noqa: E731
    assert p.spin_until(ready, 120), "no ground truth, /joint_states, /odom or driver diagnostics"
    assert p.spin_until(lambda: got["bus_diag"][-1]["motors_ok"] == "8", 30), got["bus_diag"][-1]
    yield p
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _pose_at(messages, stamp: float) -> tuple[float, float, float]:
    """(x, y, yaw) of an Odometry stream at simulated time `stamp`, interpolated between its samples."""
    t = np.array([_stamp(m) for m in messages])
    assert t[0] <= stamp <= t[-1], f"{stamp:.3f} is outside the stream's [{t[0]:.3f}, {t[-1]:.3f}]"
    x = [m.pose.pose.position.x for m in messages]
    y = [m.pose.pose.position.y for m in messages]
    yaw = np.unwrap([_yaw(m.pose.pose) for m in messages])
    return float(np.interp(stamp, t, x)), float(np.interp(stamp, t, y)), float(np.interp(stamp, t, yaw))


def _travel(got, t0: float, t1: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(dx, dy, dyaw) of the ground truth and of the odometry between two simulated instants."""
    out = []
    for stream in (got["truth"], got["odom"]):
        a, b = _pose_at(stream, t0), _pose_at(stream, t1)
        out.append((b[0] - a[0], b[1] - a[1], b[2] - a[2]))
    return out[0], out[1]


def _after_rest(peer, t1: float) -> float:
    """A simulated instant after the rover came to rest (once both streams have samples past it)."""
    peer.settle()
    got = peer.got
    end = lambda: min(_stamp(got["truth"][-1]), _stamp(got["odom"][-1]))  # noqa: E731
    # on a starved machine a stream can still be delivering samples from before t1
    assert peer.spin_until(lambda: end() > t1, 30), f"no samples past {t1:.3f}: {end():.3f}"
    return end()


def test_at_rest_the_imu_reads_gravity_up(peer):
    assert peer.spin_until(lambda: len(peer.got["imu"]) > 5, 10)
    imu = peer.got["imu"][-1]
    a = imu.linear_acceleration
    assert a.z == pytest.approx(ROVER.ground.gravity, rel=0.02) and math.hypot(a.x, a.y) < 0.05
    q = imu.orientation
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, abs_tol=1e-9)
    assert imu.header.frame_id == "base_link" and imu.linear_acceleration_covariance[0] > 0.0


def test_driving_forward_moves_the_rover_by_v_t_and_odometry_agrees(peer):
    got = peer.got
    peer.settle()
    first, last = peer.drive(SPEED, 0.0, DRIVE_S)
    rest = _after_rest(peer, last)
    truth, odom = _travel(got, first - 0.05, rest)
    driven = last - first  # simulated seconds of commands
    # Wheels spin up and brake in a fraction of a second: about v t.
    assert 0.7 * SPEED * driven < truth[0] < 1.1 * SPEED * driven + 0.03, (
        f"moved {truth[0]:.3f} m in {driven:.2f} s")
    assert abs(truth[1]) < 0.05 * truth[0] and abs(truth[2]) < 0.05
    rel, absolute = ODOM_TOLERANCE
    assert abs(odom[0] - truth[0]) <= rel * truth[0] + absolute, f"odometry {odom}, ground truth {truth}"
    # At cruise (the middle of the drive) the wheels turn at v / R.
    cruise = [m for m in got["joints"] if first + 0.4 * driven <= _stamp(m) <= first + 0.9 * driven]
    assert cruise, "no /joint_states at cruise"
    for w in ("fl", "fr", "rl", "rr"):
        rates = [m.velocity[list(m.name).index(f"wheel_{w}")] for m in cruise if f"wheel_{w}" in m.name]
        assert float(np.median(rates)) == pytest.approx(SPEED / ROVER.geometry.wheel_radius, rel=0.05)


def test_joint_states_never_repeat_a_read_as_fresh(peer):
    """While the wheels turn, every published wheel position is a new reading (a failed read is left
    out of the message, not republished), and stamps only move forward."""
    got = peer.got
    n = len(got["joints"])
    first, last = peer.drive(SPEED, 0.0, 1.5)
    # The drive ends on /clock (best effort, the newest first); on a starved machine this peer can
    # still be taking /joint_states from the start of the drive, or from before it: wait for the
    # readings of the whole drive, and judge them by their stamps, not by their order of arrival.
    assert peer.spin_until(lambda: _stamp(got["joints"][-1]) >= last, 30), (
        f"no /joint_states past {last:.3f}: the last is stamped {_stamp(got['joints'][-1]):.3f}")
    stamps = [_stamp(m) for m in got["joints"][n:]]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    moving = [m for m in got["joints"][n:] if first <= _stamp(m) <= last]
    repeats = total = 0
    for a, b in zip(moving, moving[1:], strict=False):
        for k, name in enumerate(b.name):
            if name.startswith("wheel_") and name in a.name and abs(b.velocity[k]) > 1.0:
                total += 1
                repeats += b.position[k] == a.position[list(a.name).index(name)]
    assert total > 50 and repeats <= 0.01 * total, (
        f"{repeats} of {total} wheel positions repeated in {len(moving)} messages stamped "
        f"{first:.3f}..{last:.3f}; last {moving[-1].name if moving else None} "
        f"{moving[-1].velocity if moving else None}")
    peer.settle()


@pytest.mark.parametrize("vx, wz", [(0.0, TURN_RATE), (SPEED, TURN_RATE)], ids=["in-place", "ackermann"])
def test_odometry_yaw_follows_the_ground_truth_within_2_percent(peer, vx, wz):
    got = peer.got
    peer.settle()
    first, last = peer.drive(vx, wz, DRIVE_S)
    rest = _after_rest(peer, last)
    truth, odom = _travel(got, first - 0.05, rest)
    assert truth[2] > 0.3 * wz * (last - first), f"turned {truth[2]:.3f} rad the commanded way"
    if vx == 0.0:
        assert math.hypot(truth[0], truth[1]) < 0.05, "an in-place turn should not travel"
    assert odom[2] == pytest.approx(truth[2], rel=YAW_TOLERANCE), f"odometry {odom}, ground truth {truth}"


def test_the_wheels_stop_within_half_a_second_of_the_last_command(peer):
    got = peer.got
    peer.settle()
    _, last = peer.drive(SPEED, 0.0, 1.5)
    peer.spin_until(lambda: _stamp(got["truth_joints"][-1]) > last + 2 * STOP_WITHIN_S, 30)
    names = list(got["truth_joints"][-1].name)
    wheels = [names.index(f"wheel_{w}") for w in ("fl", "fr", "rl", "rr")]
    after = [m for m in got["truth_joints"] if _stamp(m) >= last]
    moving = [m for m in after if max(abs(m.velocity[k]) for k in wheels) >= STOPPED_RATE]
    stopped_at = _stamp(moving[-1]) if moving else last
    assert stopped_at - last <= STOP_WITHIN_S, (
        f"the wheels turned for {stopped_at - last:.3f} s after the last command")
    peer.settle()


def test_the_health_reports_say_what_happened(peer):
    got = peer.got
    assert peer.spin_until(lambda: len(got["sim_diag"]) >= 2 and len(got["bus_diag"]) >= 2, 10)
    sim, bus = got["sim_diag"][-1], got["bus_diag"][-1]
    assert sim["motors_torque_on"] == "8" and float(sim["sim_time_s"]) > 2 * DRIVE_S
    from diagnostic_msgs.msg import DiagnosticStatus

    assert bus["level"] == DiagnosticStatus.OK and bus["motors_ok"] == "8", bus  # every motor answers
    # Honest pacing: how far simulated time trails real time is reported, whatever it is.
    assert float(sim["behind_real_time_s"]) >= 0.0 and float(sim["real_time_factor"]) > 0.0


def test_stopping_the_stack_turns_every_motor_off_without_a_traceback(stack, peer):
    stack["output"] = out = _stop(stack["proc"])
    assert "Traceback" not in out, out[-3000:]
    assert "0 motors with torque on" in out, out[-3000:]
    assert stack["proc"].returncode == 0, out[-3000:]
