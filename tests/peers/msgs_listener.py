"""DDS peer for the foundation test: receives the custom messages and serves SetMode.

Prints one JSON line per first message of each topic and per service call, then exits once it
has seen everything (or after its deadline, non-zero).
"""

import json
import sys
import time

import rclpy
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from archimede_msgs.msg import DriveCommand, KinematicsStatus, WheelCommands
from archimede_msgs.srv import SetMode


def main() -> int:
    rclpy.init()
    node = Node("msgs_listener")
    seen: dict[str, dict] = {}

    def keep(name, to_dict):
        def callback(msg):
            if name not in seen:
                seen[name] = to_dict(msg)
                print(json.dumps({name: seen[name]}), flush=True)
        return callback

    node.create_subscription(DriveCommand, "/drive_command", keep("drive", lambda m: {
        "mode": m.mode, "vx": m.twist.linear.x, "vy": m.twist.linear.y, "wz": m.twist.angular.z,
        "frame": m.header.frame_id}), 10)
    node.create_subscription(WheelCommands, "/wheel_commands", keep("wheels", lambda m: {
        "steer": list(m.steer_angle), "rate": list(m.wheel_rate)}), 10)
    node.create_subscription(KinematicsStatus, "/kinematics/status", keep("status", lambda m: {
        "mode": m.mode, "feasible": m.feasible, "modified": m.modified, "wheel": m.limiting_wheel,
        "limit": m.limit, "icr": list(m.icr)}), 10)
    node.create_subscription(TFMessage, "/tf", keep("tf", lambda m: {
        "parent": m.transforms[0].header.frame_id, "child": m.transforms[0].child_frame_id,
        "x": m.transforms[0].transform.translation.x}), 10)

    def set_mode(request, response):
        response.success = request.mode != DriveCommand.LATERAL
        response.mode = request.mode if response.success else DriveCommand.CAR_LIKE
        response.message = "ok" if response.success else "refused by test peer"
        seen.setdefault("service", {"mode": request.mode})
        print(json.dumps({"service": {"mode": request.mode}}), flush=True)
        return response

    node.create_service(SetMode, "/kinematics/set_mode", set_mode)
    print(json.dumps({"ready": True}), flush=True)
    deadline = time.monotonic() + float(sys.argv[1] if len(sys.argv) > 1 else 30)
    while len(seen) < 5 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    # Linger briefly so the service response reaches the caller.
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if len(seen) == 5 else 1


if __name__ == "__main__":
    sys.exit(main())
