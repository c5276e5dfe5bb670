"""DDS peer for the foundation test: publishes one of each custom message and calls SetMode."""

import json
import sys
import time

import rclpy
from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from archimede_msgs.msg import DriveCommand, KinematicsStatus, WheelCommands
from archimede_msgs.srv import SetMode


def main() -> int:
    rclpy.init()
    node = Node("msgs_talker")
    pubs = {
        "drive": node.create_publisher(DriveCommand, "/drive_command", 10),
        "wheels": node.create_publisher(WheelCommands, "/wheel_commands", 10),
        "status": node.create_publisher(KinematicsStatus, "/kinematics/status", 10),
        "tf": node.create_publisher(TFMessage, "/tf", 10),
    }
    drive = DriveCommand(mode=DriveCommand.SYMMETRIC_ACKERMANN)
    drive.header.frame_id = "base_link"
    drive.twist.linear.x, drive.twist.linear.y, drive.twist.angular.z = 0.25, -0.125, 0.5
    wheels = WheelCommands(steer_angle=[0.1, -0.2, 0.3, -0.4], wheel_rate=[1.5, 2.5, -3.5, 4.5])
    status = KinematicsStatus(mode=DriveCommand.GENERAL_ACKERMANN, feasible=False, modified=True,
                              limiting_wheel="rl", limit=KinematicsStatus.LIMIT_STEER_UPPER,
                              icr=[-0.36, 1.25])
    tf = TransformStamped()
    tf.header.frame_id, tf.child_frame_id = "odom", "base_link"
    tf.transform.translation.x = 1.75
    messages = {"drive": drive, "wheels": wheels, "status": status, "tf": TFMessage(transforms=[tf])}

    client = node.create_client(SetMode, "/kinematics/set_mode")
    deadline = time.monotonic() + float(sys.argv[1] if len(sys.argv) > 1 else 30)
    replies = []
    future = None
    while time.monotonic() < deadline and len(replies) < 1:
        for name, pub in pubs.items():
            pub.publish(messages[name])
        if future is None and client.service_is_ready():
            future = client.call_async(SetMode.Request(mode=DriveCommand.LATERAL))
        if future is not None and future.done():
            r = future.result()
            replies.append({"success": r.success, "mode": r.mode, "message": r.message})
        rclpy.spin_once(node, timeout_sec=0.1)
    # Keep publishing a little longer so a late subscriber still gets everything.
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        for name, pub in pubs.items():
            pub.publish(messages[name])
        rclpy.spin_once(node, timeout_sec=0.1)
    print(json.dumps({"replies": replies}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if replies else 1


if __name__ == "__main__":
    sys.exit(main())
