"""The robot state node: /robot_description, /tf for every link, and what the view plots.

Publishes, from the rover description and the live topics (view.state decides):
- /robot_description (std_msgs/String, latched) and /tf_static (base_link -> chassis);
- /tf: every joint's parent -> child transform at `rate_hz`; when a simulator runs, the same tree
  again under the prefix `ground_truth/`, placed at the simulator's pose of base_link, so the
  view shows the estimated rover and the true one side by side;
- /view/joint_states: every joint of the model in one fixed order (model.movable()), for plots;
- /view/attitude (geometry_msgs/Vector3Stamped): roll, pitch, yaw [rad] of the true chassis
  (/ground_truth/odom) or, without a simulator, of /imu;
- /view/odom_path and /view/ground_truth_path (nav_msgs/Path) at 2 Hz.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped, TransformStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from archimede_bringup.view.parameters import ROBOT_STATE_PARAMETERS
from archimede_bringup.view.state import (
    GROUND_TRUTH_PREFIX,
    TOPICS,
    JointBoard,
    PathTrail,
    fixed_poses,
    roll_pitch_yaw,
)
from archimede_description import load_rover, topics
from archimede_description.frames import quaternion
from archimede_description.names import FRAME_BASE, FRAME_ODOM
from archimede_description.robot import robot_model
from archimede_description.ros_parameters import declare
from archimede_description.ros_shell import run_node

PATH_PERIOD_S = 0.5
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def _transform(stamp, parent: str, child: str, pose) -> TransformStamped:
    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = pose.translation
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = quaternion(pose.rotation)
    return t


class RobotStateNode(Node):
    def __init__(self):
        super().__init__("robot_state")
        params = declare(self, ROBOT_STATE_PARAMETERS)
        rate, length, description = params["rate_hz"], params["path_length"], params["description"]
        self.model = robot_model(load_rover(description or None))
        self.board = JointBoard(self.model)
        self.paths = {"odom": PathTrail(length), "ground_truth": PathTrail(length)}
        self.truth_pose = None  # base_link in odom from the simulator, as a TransformStamped
        self.attitude_from_truth = False

        pub = self.create_publisher
        self.pub_description = pub(String, TOPICS["description"], LATCHED)
        self.pub_static = pub(TFMessage, TOPICS["tf_static"], LATCHED)
        self.pub_tf = pub(TFMessage, TOPICS["tf"], 10)
        self.pub_joints = pub(JointState, TOPICS["joints"], 10)
        self.pub_attitude = pub(Vector3Stamped, TOPICS["attitude"], 10)
        self.pub_paths = {"odom": pub(Path, TOPICS["odom_path"], 1),
                          "ground_truth": pub(Path, TOPICS["ground_truth_path"], 1)}
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_motors, 10)
        self.create_subscription(JointState, topics.GROUND_TRUTH_JOINT_STATES, self._on_passive, 10)
        self.create_subscription(Odometry, topics.ODOM, self._on_odom, 10)
        self.create_subscription(Odometry, topics.GROUND_TRUTH_ODOM, self._on_truth, 10)
        self.create_subscription(Imu, topics.IMU, self._on_imu, 10)
        self.pub_description.publish(String(data=self.model.urdf()))
        self._publish_static()
        self.create_timer(1.0 / float(rate), self._tick)
        self.create_timer(PATH_PERIOD_S, self._publish_paths)
        self.create_timer(5.0, self._say_missing)
        self._missing_said: tuple[str, ...] = ()
        self.get_logger().info(f"robot state up: {len(self.model.links)} links, "
                               f"{len(self.board.order)} joints, {float(rate):g} Hz")

    def _publish_static(self) -> None:
        stamp = self.get_clock().now().to_msg()
        fixed = fixed_poses(self.model)
        transforms = [_transform(stamp, p, c, pose) for p, c, pose in fixed]
        transforms += [_transform(stamp, GROUND_TRUTH_PREFIX + p, GROUND_TRUTH_PREFIX + c, pose)
                       for p, c, pose in fixed]
        self.pub_static.publish(TFMessage(transforms=transforms))

    def _on_motors(self, msg: JointState) -> None:
        self.board.motors(msg.name, msg.position, msg.velocity)

    def _on_passive(self, msg: JointState) -> None:
        self.board.passive(msg.name, msg.position, msg.velocity)

    def _on_odom(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self.paths["odom"].add((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))

    def _on_truth(self, msg: Odometry) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self.paths["ground_truth"].add((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
        t = TransformStamped()
        t.header.frame_id, t.child_frame_id = FRAME_ODOM, GROUND_TRUTH_PREFIX + FRAME_BASE
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = p.x, p.y, p.z
        t.transform.rotation = q
        self.truth_pose = t
        self.attitude_from_truth = True
        self._publish_attitude(msg.header.stamp, q)

    def _on_imu(self, msg: Imu) -> None:
        if not self.attitude_from_truth:
            self._publish_attitude(msg.header.stamp, msg.orientation)

    def _publish_attitude(self, stamp, q) -> None:
        out = Vector3Stamped()
        out.header.stamp, out.header.frame_id = stamp, FRAME_BASE
        out.vector.x, out.vector.y, out.vector.z = roll_pitch_yaw(q.x, q.y, q.z, q.w)
        self.pub_attitude.publish(out)

    def _tick(self) -> None:
        stamp = self.get_clock().now().to_msg()
        poses = self.board.poses()
        transforms = [_transform(stamp, p, c, pose) for p, c, pose in poses]
        if self.truth_pose is not None:
            self.truth_pose.header.stamp = stamp
            transforms.append(self.truth_pose)
            transforms += [_transform(stamp, GROUND_TRUTH_PREFIX + p, GROUND_TRUTH_PREFIX + c, pose)
                           for p, c, pose in poses]
        self.pub_tf.publish(TFMessage(transforms=transforms))
        joints = JointState()
        joints.header.stamp = stamp
        joints.name = list(self.board.order)
        joints.position = [self.board.position[n] for n in self.board.order]
        joints.velocity = [self.board.velocity[n] for n in self.board.order]
        self.pub_joints.publish(joints)

    def _publish_paths(self) -> None:
        stamp = self.get_clock().now().to_msg()
        for name, trail in self.paths.items():
            if not trail.changed:
                continue
            trail.changed = False
            path = Path()
            path.header.stamp, path.header.frame_id = stamp, FRAME_ODOM
            for x, y, z, (qx, qy, qz, qw) in trail.poses:
                pose = PoseStamped()
                pose.header.frame_id = FRAME_ODOM
                pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
                o = pose.pose.orientation
                o.x, o.y, o.z, o.w = qx, qy, qz, qw
                path.poses.append(pose)
            self.pub_paths[name].publish(path)

    def _say_missing(self) -> None:
        missing = tuple(self.board.missing())
        if missing != self._missing_said:
            self._missing_said = missing
            if missing:
                self.get_logger().info(f"no reading yet for {len(missing)} joint(s), drawn at 0: "
                                       f"{', '.join(missing)}")
        if self.board.refused:
            self.get_logger().warning(f"{self.board.refused} joint state sample(s) refused "
                                      "(non-finite values or arrays of different lengths)")
            self.board.refused = 0


def main(argv: list[str] | None = None) -> int:
    return run_node(RobotStateNode, "robot_state", argv)


if __name__ == "__main__":
    sys.exit(main())
