"""The closed loop in real processes: /cmd_vel -> kinematics -> driver -> pty -> sim serve -> back.

The sim profile's driver and kinematics (their parameters from archimede_bringup.stack) run on a
`sim serve` process over a real pseudo-terminal and real DDS; the test only talks ROS topics and
judges the simulated rover by its ground truth.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest

from archimede_bringup.launcher import ros_value
from archimede_bringup.stack import PROFILES
from archimede_description import load_rover

pytestmark = pytest.mark.dds

ROVER = load_rover()
SPEED = 0.2  # m/s forward
DRIVE_S = 3.0
TURN_RATE = 0.3  # rad/s, in place
TURN_S = 3.0
ODOM_TOLERANCE = (0.05, 0.01)  # kinematics odometry against ground truth: 5 % of the distance + 1 cm
LANDING_S = 0.5  # s to wait after a drive for messages still in flight
STEADY_MARGIN_S = 0.1  # s before the commands end: the rover is still at speed


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(2)  # SIGINT, as the launcher stops its children
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.stdout.read() if proc.stdout else ""


def _node_command(spec, link) -> list[str]:
    module = {"driver_node": "archimede_driver.node", "kinematics_node": "archimede_kinematics.node"}
    params = dict(spec.parameters)
    if "port" in params:
        params["port"] = str(link)
        params["reply_margin"] = 0.1  # a loaded test machine answers late (as in test_drv_node_dds)
    cmd = [sys.executable, "-m", module[spec.executable], "--ros-args", "-r", f"__node:={spec.name}"]
    for key, value in params.items():
        cmd += ["-p", f"{key}:={ros_value(value)}"]
    return cmd


@pytest.fixture(scope="module")
def loop(ros_env, tmp_path_factory):
    link = tmp_path_factory.mktemp("loop") / "simbus"
    sim_spec, driver_spec, kinematics_spec = PROFILES["sim"]
    sim = subprocess.Popen([sys.executable, "-m", "archimede_sim.cli", "serve", "--link", str(link),
                            "--rate", "100"], env=ros_env, stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True)
    procs = {"sim": sim}
    end = time.monotonic() + 60
    while not link.exists() and time.monotonic() < end and sim.poll() is None:
        time.sleep(0.05)
    assert link.exists(), _stop(sim)
    for spec in (driver_spec, kinematics_spec):
        procs[spec.name] = subprocess.Popen(_node_command(spec, link), env=ros_env, stdout=subprocess.PIPE,
                                            stderr=subprocess.STDOUT, text=True)
    yield procs
    for name in ("kinematics", "driver", "sim"):
        _stop(procs[name])


@pytest.fixture(scope="module")
def peer(loop, spin_until):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu, JointState

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("loop_test_peer", context=ctx)
    got = {"truth": [], "odom": [], "joints": [], "imu": [], "sim_diag": [], "watchdog_trips": {}}
    node.create_subscription(Odometry, "/ground_truth/odom", got["truth"].append, 50)
    node.create_subscription(Odometry, "/odom", got["odom"].append, 50)
    node.create_subscription(JointState, "/joint_states", got["joints"].append, 50)
    node.create_subscription(Imu, "/imu", got["imu"].append, 50)

    def on_diag(msg):
        for s in msg.status:
            values = {kv.key: kv.value for kv in s.values}
            if s.name == "sim: plant":
                got["sim_diag"].append(values | {"level": s.level})
            elif "watchdog_trips" in values:  # the driver's per-motor status
                got["watchdog_trips"][s.name] = int(values["watchdog_trips"])

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    pub = node.create_publisher(Twist, "/cmd_vel", 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    class Peer:
        def spin_until(self, predicate, timeout, every=None):
            return spin_until(executor, predicate, timeout, every, loop["sim"])

        def drive(self, vx, wz, seconds):
            """Publish the twist at 20 Hz for `seconds` (the command's length, not an assertion)."""
            msg = Twist()
            msg.linear.x, msg.angular.z = float(vx), float(wz)
            end = time.monotonic() + seconds
            self.spin_until(lambda: time.monotonic() >= end, seconds + 1.0, every=lambda: pub.publish(msg))

        def settle(self):
            """Wait (no command) until the ground truth says the rover stands still."""
            def still():
                t = got["truth"][-1].twist.twist
                return abs(t.linear.x) < 0.005 and abs(t.angular.z) < 0.005
            assert self.spin_until(still, 10), "the rover did not come to rest"

    p = Peer()
    p.got = got
    ready = lambda: got["truth"] and got["joints"] and got["odom"]  # noqa: E731
    assert p.spin_until(ready, 40), "no ground truth, /joint_states or /odom from the loop"
    yield p
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _yaw(pose) -> float:
    from archimede_bringup.drive import yaw_of

    q = pose.orientation
    return yaw_of(q.x, q.y, q.z, q.w)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _at(messages, stamp: float, within: float = 0.3):
    """The message stamped nearest to `stamp` (every stamp here is wall time), for values that hold
    steady around it (rates at cruise); a loaded 2-core machine delays a publisher by 0.1 s at times."""
    nearest = min(messages, key=lambda m: abs(_stamp(m) - stamp))
    assert abs(_stamp(nearest) - stamp) < within, f"no sample within {within} s of {stamp:.3f}"
    return nearest


def _dense_instant(streams, latest: float, earliest: float, near: float = 0.02) -> float:
    """The latest wall time <= `latest` at which every stream has samples within `near` s on both
    sides: a publisher on a loaded 2-core machine sometimes pauses for a few tenths of a second, and
    interpolating across such a pause while the rover changes speed would misplace it."""
    stamps = [np.sort([_stamp(m) for m in stream]) for stream in streams]
    t = latest
    while t >= earliest:
        if all(np.any((s >= t - near) & (s <= t)) and np.any((s >= t) & (s <= t + near)) for s in stamps):
            return t
        t -= 0.005
    raise AssertionError(f"no instant in [{earliest:.3f}, {latest:.3f}] with every stream sampled around it")


def _pose_at(messages, stamp: float) -> tuple[float, float, float]:
    """(x, y, yaw) of an Odometry stream at wall time `stamp`, interpolated between the samples around
    it, so two streams from different processes compare at the same instant whatever gaps either has."""
    t = np.array([_stamp(m) for m in messages])
    assert t[0] <= stamp <= t[-1], f"{stamp:.3f} is outside the stream's [{t[0]:.3f}, {t[-1]:.3f}]"
    x = [m.pose.pose.position.x for m in messages]
    y = [m.pose.pose.position.y for m in messages]
    yaw = np.unwrap([_yaw(m.pose.pose) for m in messages])
    return float(np.interp(stamp, t, x)), float(np.interp(stamp, t, y)), float(np.interp(stamp, t, yaw))


def _drive_window(peer, vx, wz, seconds):
    """Drive, then let in-flight messages land; returns the wall times the commands started and ended."""
    start = time.time()
    peer.drive(vx, wz, seconds)
    end = time.time()
    peer.spin_until(lambda: False, LANDING_S)
    return start, end


def test_at_rest_the_imu_reads_gravity_up(peer):
    assert peer.spin_until(lambda: len(peer.got["imu"]) > 5, 5)
    imu = peer.got["imu"][-1]
    a = imu.linear_acceleration
    assert a.z == pytest.approx(ROVER.ground.gravity, rel=0.02) and math.hypot(a.x, a.y) < 0.05
    q = imu.orientation
    assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, abs_tol=1e-9)
    assert imu.header.frame_id == "base_link" and imu.linear_acceleration_covariance[0] > 0.0


def test_driving_forward_moves_the_simulated_rover_by_v_t_and_odometry_agrees(peer):
    got = peer.got
    start, end = _drive_window(peer, SPEED, 0.0, DRIVE_S)
    streams = (got["truth"], got["odom"])
    t0 = _dense_instant(streams, start, start - 1.0)  # at rest before the commands
    t1 = _dense_instant(streams, end - STEADY_MARGIN_S, end - 1.0)  # at cruise, before they end
    (x0, y0, yaw0), (x1, y1, yaw1) = _pose_at(got["truth"], t0), _pose_at(got["truth"], t1)
    dx, dy = x1 - x0, y1 - y0
    # Wheels spin up in a fraction of a second: most of v t, never more than it.
    driven = t1 - start  # at rest before the commands, so the pose at t0 is the pose at start
    assert 0.75 * SPEED * driven < dx < 1.05 * SPEED * driven, f"moved {dx:.3f} m in {driven:.2f} s"
    assert abs(dy) < 0.05 * dx and abs(yaw1 - yaw0) < 0.05
    # At cruise (the last second of the drive), as medians: a 2-core machine that holds the driver
    # back past the bus watchdog (100 ms) makes the motors stop for a moment, as real ones would.
    cruise = [m for m in got["joints"] if t1 - 1.0 <= _stamp(m) <= t1]
    names = cruise[0].name
    for w in ("fl", "fr", "rl", "rr"):
        k = list(names).index(f"wheel_{w}")
        rate = float(np.median([m.velocity[k] for m in cruise]))
        assert rate == pytest.approx(SPEED / ROVER.geometry.wheel_radius, rel=0.05)
    speed = np.median([m.twist.twist.linear.x for m in got["truth"] if t1 - 1.0 <= _stamp(m) <= t1])
    assert speed == pytest.approx(SPEED, rel=0.1)
    odom_dx = _pose_at(got["odom"], t1)[0] - _pose_at(got["odom"], t0)[0]
    rel, absolute = ODOM_TOLERANCE
    assert abs(odom_dx - dx) <= rel * dx + absolute, (
        f"odometry {odom_dx:.3f} m, ground truth {dx:.3f} m between the same instants; watchdog trips "
        f"{got['watchdog_trips']}" )
    peer.settle()


def test_an_in_place_rotation_turns_the_ground_truth_yaw_the_commanded_way(peer):
    got = peer.got
    start, end = _drive_window(peer, 0.0, TURN_RATE, TURN_S)
    streams = (got["truth"], got["odom"])
    t0 = _dense_instant(streams, start, start - 1.0)
    t1 = _dense_instant(streams, end - STEADY_MARGIN_S, end - 1.0)
    (x0, y0, yaw0), (x1, y1, yaw1) = _pose_at(got["truth"], t0), _pose_at(got["truth"], t1)
    turned = yaw1 - yaw0
    # The wheels first steer to the in-place angles, then the rover turns at about the commanded rate.
    driven = t1 - start
    assert 0.5 * TURN_RATE * driven < turned < 1.05 * TURN_RATE * driven, f"turned {turned:.3f} rad"
    assert math.hypot(x1 - x0, y1 - y0) < 0.05, "an in-place turn should not travel"
    odom_turned = _pose_at(got["odom"], t1)[2] - _pose_at(got["odom"], t0)[2]
    assert odom_turned == pytest.approx(turned, rel=0.15)
    peer.settle()


def test_stopping_the_driver_turns_every_simulated_motor_off(loop, peer):
    got = peer.got
    assert peer.spin_until(lambda: len(got["sim_diag"]) >= 2, 5)
    assert got["sim_diag"][-1]["motors_torque_on"] == "8"
    assert float(got["sim_diag"][-1]["sim_time_s"]) > DRIVE_S + TURN_S
    _stop(loop["driver"])
    n = len(got["sim_diag"])
    off = lambda: len(got["sim_diag"]) > n and got["sim_diag"][-1]["motors_torque_on"] == "0"  # noqa: E731
    assert peer.spin_until(off, 5), got["sim_diag"][-1]
