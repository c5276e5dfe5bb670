"""The node configured for TwistStamped, and driven by DriveCommand, over real DDS."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.dds


def test_stamped_twist_and_drive_command_move_the_rover(ros_env, spin_until):
    import rclpy
    from geometry_msgs.msg import TwistStamped

    from archimede_description import topics
    from archimede_msgs.msg import DriveCommand, KinematicsStatus, WheelCommands

    proc = subprocess.Popen([sys.executable, "-m", "archimede_kinematics.node", "--ros-args",
                             "-p", "use_stamped:=true", "-p", "mode:=PARALLEL"],
                            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("kin_stamped_peer", context=ctx)
    wheels, status = [], []
    node.create_subscription(WheelCommands, topics.WHEEL_COMMANDS, wheels.append, 50)
    node.create_subscription(KinematicsStatus, topics.KINEMATICS_STATUS, status.append, 50)
    cmd = node.create_publisher(TwistStamped, topics.CMD_VEL, 10)
    drive = node.create_publisher(DriveCommand, topics.DRIVE_COMMAND, 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    def until(predicate, timeout, every):
        # Both topics: the status subscription may be matched a little after the wheel commands'.
        ready = lambda: bool(wheels) and bool(status) and predicate()  # noqa: E731
        return spin_until(executor, ready, timeout, every, proc)

    def stamped():
        msg = TwistStamped()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.twist.linear.x = 0.1
        cmd.publish(msg)

    def sideways(mode):
        def send():
            msg = DriveCommand()
            msg.mode = mode
            msg.twist.linear.y = 0.1
            drive.publish(msg)
        return send

    try:
        assert until(lambda: all(r > 0.5 for r in wheels[-1].wheel_rate), 30, stamped)
        assert status[-1].mode == DriveCommand.PARALLEL
        # Stop, then ask for LATERAL through a DriveCommand: the mode changes and the wheels turn across.
        assert until(lambda: all(r == 0.0 for r in wheels[-1].wheel_rate), 10, lambda: None)
        def across():
            return (status[-1].mode == DriveCommand.LATERAL
                    and all(abs(abs(a) - math.pi / 2) < 1e-6 for a in wheels[-1].steer_angle)
                    and all(abs(r) > 0.5 for r in wheels[-1].wheel_rate))

        assert until(across, 20, sideways(DriveCommand.LATERAL))
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        proc.terminate()
        proc.wait(timeout=10)
