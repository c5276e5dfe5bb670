"""`archimede drive` (teleoperation over /cmd_vel) and the demo's commands that run beside a step."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from archimede_bringup import demo
from archimede_bringup.drive import Pose2D, build_parser, displacement, report, yaw_of


def test_yaw_and_displacement_wrap_the_heading():
    half = math.pi / 4
    assert yaw_of(0.0, 0.0, math.sin(half), math.cos(half)) == pytest.approx(math.pi / 2)
    d = displacement(Pose2D(1.0, 1.0, 3.0), Pose2D(4.0, 5.0, -3.0))
    assert d["distance"] == pytest.approx(5.0)
    assert d["yaw_change"] == pytest.approx(2 * math.pi - 6.0)  # +0.28 rad through pi, not -6 rad


def test_report_compares_odometry_with_ground_truth_only_when_both_exist():
    odom = (Pose2D(0, 0, 0), Pose2D(0.6, 0.0, 0.1))
    truth = (Pose2D(0, 0, 0), Pose2D(0.5, 0.0, 0.1))
    both = report({"vx": 0.2}, odom, truth)
    assert both["odom_over_ground_truth_distance"] == pytest.approx(1.2)
    alone = report({"vx": 0.2}, odom, None)
    assert alone["ground_truth"] is None and "odom_over_ground_truth_distance" not in alone


@pytest.mark.parametrize("argv, named", [
    (["--vx", "nan", "--duration", "1"], "--vx must be finite"),
    (["--vx", "0.1", "--duration", "-1"], "--duration must be positive"),
    (["--vx", "0.1"], "--duration"),
])
def test_bad_arguments_are_named(capsys, argv, named):
    with pytest.raises(SystemExit):
        build_parser().parse_args(argv)
    assert named in capsys.readouterr().err


def _drive(ros_env, *argv):
    return subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", "drive", *argv], env=ros_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_without_a_subscriber_it_says_so_and_fails(ros_env):
    proc = _drive(ros_env, "--vx", "0.1", "--duration", "1", "--wait", "1")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert "nothing subscribes to /cmd_vel" in err


def test_ground_truth_needs_report(ros_env):
    proc = _drive(ros_env, "--vx", "0.1", "--duration", "1", "--ground-truth")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and "--ground-truth needs --report" in err


def test_commands_arrive_at_the_rate_then_a_zero_twist(ros_env, spin_until):
    import rclpy
    from geometry_msgs.msg import Twist

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("drive_test_peer", context=ctx)
    got: list = []
    node.create_subscription(Twist, "/cmd_vel", got.append, 100)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        proc = _drive(ros_env, "--vx", "0.25", "--wz", "-0.1", "--duration", "1.5", "--rate", "20",
                      "--wait", "20")
        assert spin_until(executor, lambda: proc.poll() is not None, 60.0)
        spin_until(executor, lambda: False, 0.3)
        assert proc.returncode == 0, proc.stderr.read()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    moving = [m for m in got if m.linear.x != 0.0]
    assert all(m.linear.x == 0.25 and m.angular.z == -0.1 for m in moving)
    assert 0.8 * 1.5 * 20 <= len(moving) <= 1.5 * 20 + 2  # the rate, for the duration (DDS may drop none)
    assert got[-1].linear.x == 0.0 and got[-1].angular.z == 0.0  # and it leaves the rover stopped


def test_a_command_beside_a_step_runs_while_it_runs_and_is_stopped_after(tmp_path, monkeypatch):
    """The demo keeps `up kinematics` running beside a step that needs it (drive fails without it),
    then stops it with SIGINT: the step passes and the stack's own log shows the clean stop."""
    step = demo.Step("beside", "drive with the kinematics up",
                     ("drive", "--vx", "0.1", "--duration", "1", "--wait", "30"),
                     beside=(("up", "kinematics"),))
    code, _ = demo.run_step(step, tmp_path)
    log = (tmp_path / "beside" / "log.txt").read_text()
    assert code == 0, log
    assert "[beside:up]" in log and "stopping all: received SIGINT" in log
    assert "kinematics exited with code 0" in log
