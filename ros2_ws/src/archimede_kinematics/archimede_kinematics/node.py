"""The kinematics node: wires topics, parameters and a timer to the pure-Python drive loop.

Everything that decides anything lives in `controller` (commands, timeout, modes, limits) and
`odometry`; this module converts messages and keeps time.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import TransformStamped, TwistStamped
from geometry_msgs.msg import Twist as TwistMsg
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

from archimede_description import DRIVE_JOINTS, STEER_JOINTS, load_rover, topics
from archimede_description.names import FRAME_BASE, FRAME_ODOM
from archimede_description.parameters import ParameterError
from archimede_description.ros_parameters import declare
from archimede_description.ros_shell import run_node
from archimede_kinematics.controller import CommandError, ControllerConfig, ControlOutput, DriveController
from archimede_kinematics.model import Twist, model_from_rover
from archimede_kinematics.modes import parse_mode
from archimede_kinematics.odometry import WheelOdometry, planar_to_6x6
from archimede_kinematics.parameters import KINEMATICS_PARAMETERS
from archimede_msgs.msg import DriveCommand, KinematicsStatus, WheelCommands
from archimede_msgs.srv import SetMode


class KinematicsNode(Node):
    def __init__(self):
        super().__init__("kinematics")
        params = declare(self, KINEMATICS_PARAMETERS, self._on_parameter)
        config = ControllerConfig(
            cmd_timeout=params["cmd_timeout"], hold_angle=params["steer_hold_angle"],
            mode_change_speed=params["mode_change_speed"], mode_change_ramp=params["mode_change_ramp"],
            command_range=params["command_range"])
        rate_hz = params["rate_hz"]
        self._publish_tf = params["publish_tf"]
        # Timeouts and steering rates run on /clock in a simulated stack (use_sim_time), else on a
        # steady clock: a wall-clock jump must not stop or release the rover.
        sim_time = self.get_parameter("use_sim_time").value
        self._timing = self.get_clock() if sim_time else Clock(clock_type=ClockType.STEADY_TIME)
        self.model = model_from_rover(load_rover(params["description"] or None))
        self.ctl = DriveController(self.model, parse_mode(params["mode"]), config)
        self.wheel_odom = WheelOdometry(self.model, params["odom_velocity_std"])
        self.odom = self.wheel_odom.pose

        self.pub_wheels = self.create_publisher(WheelCommands, topics.WHEEL_COMMANDS, 10)
        self.pub_status = self.create_publisher(KinematicsStatus, topics.KINEMATICS_STATUS, 10)
        self.pub_odom = self.create_publisher(Odometry, topics.ODOM, 10)
        self.pub_tf = self.create_publisher(TFMessage, topics.TF, 10)
        if params["use_stamped"]:
            self.create_subscription(TwistStamped, topics.CMD_VEL, lambda m: self._on_twist(m.twist), 10)
        else:
            self.create_subscription(TwistMsg, topics.CMD_VEL, self._on_twist, 10)
        self.create_subscription(DriveCommand, topics.DRIVE_COMMAND, self._on_drive_command, 10)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_states, 10)
        self.create_service(SetMode, topics.SET_MODE, self._on_set_mode)
        self.create_timer(1.0 / rate_hz, self._publish)
        self.get_logger().info(f"kinematics up: mode {self.ctl.mode.name}, {rate_hz:g} Hz, "
                               f"timeout {config.cmd_timeout:g} s, rover {self.model.wheels}"
                               f"{', on /clock' if sim_time else ''}")

    def _now(self) -> float:
        return self._timing.now().nanoseconds * 1e-9

    def _reject(self, source: str, exc: CommandError) -> None:
        self.get_logger().error(f"rejected {source}: {exc.field}: {exc.reason}; stopping",
                                throttle_duration_sec=1.0)

    def _on_twist(self, msg: TwistMsg) -> None:
        try:
            self.ctl.command(Twist(msg.linear.x, msg.linear.y, msg.angular.z), self._now())
        except CommandError as exc:
            self._reject(topics.CMD_VEL, exc)
        self._publish()  # react now; the timer keeps the fixed rate

    def _on_drive_command(self, msg: DriveCommand) -> None:
        t = msg.twist
        try:
            self.ctl.drive_command(msg.mode, Twist(t.linear.x, t.linear.y, t.angular.z), self._now())
        except CommandError as exc:
            self._reject(topics.DRIVE_COMMAND, exc)
        self._publish()

    def _on_set_mode(self, request: SetMode.Request, response: SetMode.Response) -> SetMode.Response:
        ok, message = self.ctl.request_mode(request.mode, self._now())
        response.success, response.mode, response.message = ok, int(self.ctl.mode), message
        if ok:
            self.get_logger().info(f"set_mode {request.mode}: {message}")
            self.set_parameters([Parameter("mode", value=self.ctl.mode.name)])
        else:
            self.get_logger().warning(f"set_mode {request.mode}: {message}")
        return response

    def _on_parameter(self, name: str, value) -> None:
        """A run-time change of a dynamic parameter (the table refuses the others)."""
        if name == "mode":
            ok, message = self.ctl.request_mode(parse_mode(value), self._now())
            if not ok:
                raise ParameterError(message)

    def _publish(self) -> None:
        out = self.ctl.tick(self._now())
        stamp = self.get_clock().now().to_msg()
        wheels = WheelCommands()
        wheels.header.stamp, wheels.header.frame_id = stamp, FRAME_BASE
        wheels.steer_angle = [float(a) for a in out.steer]
        wheels.wheel_rate = [float(r) for r in out.rate]
        self.pub_wheels.publish(wheels)
        self.pub_status.publish(self._status(out, stamp))

    @staticmethod
    def _status(out: ControlOutput, stamp) -> KinematicsStatus:
        s = KinematicsStatus()
        s.header.stamp, s.header.frame_id = stamp, FRAME_BASE
        s.mode, s.feasible, s.modified = int(out.mode), out.feasible, out.modified
        s.limiting_wheel, s.limit, s.reason = out.limiting_wheel or "", int(out.limit), out.reason
        icr = out.solution.icr
        s.icr_at_infinity = icr is None
        s.icr = [float(icr[0]), float(icr[1])] if icr is not None else [0.0, 0.0]
        s.realised.linear.x, s.realised.linear.y = out.realised.vx, out.realised.vy
        s.realised.angular.z = out.realised.wz
        return s

    def _on_joint_states(self, msg: JointState) -> None:
        index = {name: k for k, name in enumerate(msg.name)}
        try:
            steer = [msg.position[index[j]] for j in STEER_JOINTS]
            rate = [msg.velocity[index[j]] for j in DRIVE_JOINTS]
            travel = [msg.position[index[j]] for j in DRIVE_JOINTS]
        except (KeyError, IndexError):
            # The driver leaves out the joints it could not read: odometry integrates only complete,
            # fresh samples (the next one covers the gap), never a repeated value as a new one.
            self.get_logger().debug(f"{topics.JOINT_STATES} without all of {STEER_JOINTS} positions and "
                                    f"{DRIVE_JOINTS} velocities: not used for odometry")
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if stamp == 0.0:
            stamp = self._now()
        try:
            fit = self.wheel_odom.update(steer, rate, stamp, travel)
        except ValueError as exc:
            self.get_logger().warning(f"{topics.JOINT_STATES}: {exc}: ignored", throttle_duration_sec=5.0)
            return
        self._publish_odom(msg.header.stamp if msg.header.stamp.sec or msg.header.stamp.nanosec
                           else self.get_clock().now().to_msg(), fit)

    def _publish_odom(self, stamp, fit) -> None:
        o = Odometry()
        o.header.stamp, o.header.frame_id, o.child_frame_id = stamp, FRAME_ODOM, FRAME_BASE
        o.pose.pose.position.x, o.pose.pose.position.y = self.odom.x, self.odom.y
        o.pose.pose.orientation.z = math.sin(self.odom.yaw / 2.0)
        o.pose.pose.orientation.w = math.cos(self.odom.yaw / 2.0)
        o.pose.covariance = planar_to_6x6(self.odom.covariance)
        o.twist.twist.linear.x, o.twist.twist.linear.y = fit.twist.vx, fit.twist.vy
        o.twist.twist.angular.z = fit.twist.wz
        o.twist.covariance = planar_to_6x6(fit.covariance)
        self.pub_odom.publish(o)
        if self._publish_tf:
            tf = TransformStamped()
            tf.header = o.header
            tf.child_frame_id = FRAME_BASE
            tf.transform.translation.x, tf.transform.translation.y = self.odom.x, self.odom.y
            tf.transform.rotation = o.pose.pose.orientation
            self.pub_tf.publish(TFMessage(transforms=[tf]))


def main(argv: list[str] | None = None) -> int:
    return run_node(KinematicsNode, "kinematics_node", argv)


if __name__ == "__main__":
    sys.exit(main())
