"""The kinematics node in its own process over real DDS: timeout, rejection, odometry, mode service."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.dds


@pytest.fixture(scope="module")
def node_process(ros_env):
    proc = subprocess.Popen(
        [sys.executable, "-m", "archimede_kinematics.node", "--ros-args", "-p", "cmd_timeout:=0.5",
         "-p", "rate_hz:=50.0", "-p", "mode:=GENERAL_ACKERMANN"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield proc
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def peer(node_process, spin_until):
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from tf2_msgs.msg import TFMessage

    from archimede_description import topics
    from archimede_msgs.msg import KinematicsStatus, WheelCommands
    from archimede_msgs.srv import SetMode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("kin_test_peer", context=ctx)
    got = {"wheels": [], "status": [], "odom": [], "tf": []}
    node.create_subscription(WheelCommands, topics.WHEEL_COMMANDS, got["wheels"].append, 50)
    node.create_subscription(KinematicsStatus, topics.KINEMATICS_STATUS, got["status"].append, 50)
    node.create_subscription(Odometry, topics.ODOM, got["odom"].append, 50)
    node.create_subscription(TFMessage, topics.TF, got["tf"].append, 50)
    pubs = {"cmd": node.create_publisher(Twist, topics.CMD_VEL, 10),
            "joints": node.create_publisher(JointState, topics.JOINT_STATES, 10)}
    client = node.create_client(SetMode, "/kinematics/set_mode")
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)

    class Peer:
        def spin_until(self, predicate, timeout, every=None):
            return spin_until(executor, predicate, timeout, every, node_process)

        def twist(self, vx=0.0, vy=0.0, wz=0.0):
            msg = Twist()
            msg.linear.x, msg.linear.y, msg.angular.z = vx, vy, wz
            pubs["cmd"].publish(msg)

    p = Peer()
    p.got, p.node, p.pubs, p.client, p.executor, p.SetMode, p.JointState = (
        got, node, pubs, client, executor, SetMode, JointState)
    # Every stream the tests index: a subscription can be matched a little after another.
    ready = lambda: len(got["wheels"]) > 3 and got["status"]  # noqa: E731
    assert p.spin_until(ready, 30), "no /wheel_commands or status from the node"
    yield p
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _moving(msg) -> bool:
    return any(abs(r) > 1e-6 for r in msg.wheel_rate)


def test_timeout_stops_the_wheels_and_keeps_the_steering(peer):
    got = peer.got
    assert peer.spin_until(lambda: _moving(got["wheels"][-1]), 20, every=lambda: peer.twist(0.1, 0.03, 0.1))
    # While commands keep coming the rover keeps moving.
    mark = len(got["wheels"])
    peer.spin_until(lambda: len(got["wheels"]) > mark + 25, 10, every=lambda: peer.twist(0.1, 0.03, 0.1))
    assert all(_moving(m) for m in got["wheels"][mark:])
    held = list(got["wheels"][-1].steer_angle)
    assert any(abs(a) > 0.01 for a in held)
    # Commands stop: the node must stop the wheels on its own and keep the steering.
    assert peer.spin_until(lambda: not _moving(got["wheels"][-1]), 10), "never timed out"
    last = got["wheels"][-1]
    assert list(last.steer_angle) == pytest.approx(held, abs=1e-9)
    assert peer.spin_until(lambda: "timeout" in got["status"][-1].reason, 5)


def test_nan_command_is_rejected_with_the_field_named_and_the_rover_stops(peer, node_process):
    got = peer.got
    assert peer.spin_until(lambda: _moving(got["wheels"][-1]), 20, every=lambda: peer.twist(0.1, 0.0, 0.0))
    peer.twist(math.nan, 0.0, 0.0)
    assert peer.spin_until(lambda: "linear.x" in got["status"][-1].reason, 10)
    assert not _moving(got["wheels"][-1])
    # Keeps refusing to move while NaNs keep coming.
    mark = len(got["wheels"])
    peer.spin_until(lambda: len(got["wheels"]) > mark + 10, 5, every=lambda: peer.twist(math.nan, 0.0, 0.0))
    assert not any(_moving(m) for m in got["wheels"][mark:])


def test_joint_states_give_odometry_and_tf(peer):
    from archimede_kinematics.ik import InverseKinematics
    from archimede_kinematics.model import Twist, default_model
    from archimede_kinematics.modes import Mode

    model = default_model()
    sol = InverseKinematics(model).solve(Mode.GENERAL_ACKERMANN, Twist(0.2, 0.0, 0.0))
    got = peer.got
    got["odom"].clear()

    def send():
        msg = peer.JointState()
        msg.header.stamp = peer.node.get_clock().now().to_msg()
        msg.name = [f"steer_{w}" for w in model.wheels] + [f"wheel_{w}" for w in model.wheels]
        msg.position = list(sol.steer) + [0.0] * 4
        msg.velocity = [0.0] * 4 + list(sol.rate)
        peer.pubs["joints"].publish(msg)

    assert peer.spin_until(lambda: len(got["odom"]) > 10 and got["odom"][-1].pose.pose.position.x > 0.01,
                           20, every=send)
    odom = got["odom"][-1]
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    assert odom.twist.twist.linear.x == pytest.approx(0.2, abs=1e-9)
    assert abs(odom.pose.pose.position.y) < 1e-9
    assert got["tf"] and got["tf"][-1].transforms[0].child_frame_id == "base_link"


def test_set_mode_service_refuses_at_speed_and_switches_when_stopped(peer):
    got = peer.got
    assert peer.client.wait_for_service(timeout_sec=10)
    assert peer.spin_until(lambda: _moving(got["wheels"][-1]), 20, every=lambda: peer.twist(0.2, 0.0, 0.0))

    def call(mode):
        future = peer.client.call_async(peer.SetMode.Request(mode=mode))
        assert peer.spin_until(future.done, 10, every=lambda: peer.twist(0.2, 0.0, 0.0) if moving else None)
        return future.result()

    moving = True
    reply = call(4)
    assert not reply.success and "refused" in reply.message and reply.mode == 2
    moving = False
    assert peer.spin_until(lambda: not _moving(got["wheels"][-1]), 10)
    reply = call(4)
    assert reply.success and reply.mode == 4
    assert peer.spin_until(lambda: got["status"][-1].mode == 4, 5)


def test_mode_parameter_changes_the_mode_and_refuses_a_bad_name(peer):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = peer.node.create_client(SetParameters, "/kinematics/set_parameters")
    assert client.wait_for_service(timeout_sec=10)

    def set_mode(name):
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=name)
        future = client.call_async(SetParameters.Request(parameters=[Parameter(name="mode", value=value)]))
        assert peer.spin_until(future.done, 10)
        return future.result().results[0]

    assert peer.spin_until(lambda: not _moving(peer.got["wheels"][-1]), 10)
    assert set_mode("IN_PLACE").successful
    assert peer.spin_until(lambda: peer.got["status"][-1].mode == 5, 5)
    bad = set_mode("drift")
    assert not bad.successful and "unknown mode" in bad.reason
    assert peer.spin_until(lambda: peer.got["status"][-1].mode == 5, 5)


def test_the_rejection_was_logged_naming_the_field(peer, node_process):
    # Last in this module: stops the node to read its log.
    node_process.terminate()
    out, _ = node_process.communicate(timeout=15)
    assert "rejected /cmd_vel: linear.x: nan is not a finite number" in out
