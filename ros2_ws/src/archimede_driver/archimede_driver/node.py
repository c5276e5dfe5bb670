"""The driver's ROS 2 shell: parameters, /wheel_commands in, /joint_states and /diagnostics out.

All behaviour lives in `WheelDriver`; this file only wires it to topics and a timer.
"""

from __future__ import annotations

import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState

from archimede_description import load_rover
from archimede_driver.client import DEFAULT_MARGIN
from archimede_driver.wheel_driver import CommandError, DriverConfig, WheelDriver
from archimede_msgs.msg import WheelCommands

DIAGNOSTICS_PERIOD = 1.0  # s


class DriverNode(Node):
    def __init__(self) -> None:
        super().__init__("driver")
        rover = load_rover()
        port = self.declare_parameter("port", "/dev/ttyACM0").value
        baud = self.declare_parameter("baudrate", rover.motors.baudrate).value
        rate = self.declare_parameter("rate_hz", 100.0).value
        policy = self.declare_parameter("hardware_error_policy", "reboot").value
        fast = self.declare_parameter("fast_sync_read", True).value
        margin = self.declare_parameter("reply_margin", DEFAULT_MARGIN).value
        self.config = DriverConfig(
            margin=float(margin),
            port=port,
            baudrate=int(baud),
            rate_hz=float(rate),
            hardware_error_policy=policy,
            fast_read=bool(fast),
        )
        self.driver = WheelDriver(rover, self.config)
        self.joint_pub = self.create_publisher(JointState, "/joint_states", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(WheelCommands, "/wheel_commands", self._on_command, 10)
        self.create_timer(1.0 / self.config.rate_hz, self._cycle)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._last_message = ""

    def _on_command(self, msg: WheelCommands) -> None:
        try:
            self.driver.set_command(list(msg.steer_angle), list(msg.wheel_rate), time.monotonic())
        except CommandError as err:
            self.get_logger().error(f"refused wheel command: {err}", throttle_duration_sec=1.0)

    def _cycle(self) -> None:
        sample = self.driver.step(time.monotonic())
        if self.driver.message != self._last_message:
            self._last_message = self.driver.message
            if self.driver.connected:
                self.get_logger().info(self.driver.message)
            else:
                self.get_logger().warning(self.driver.message)
        if sample is None:
            return
        msg = JointState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.name = list(sample.names)
        msg.position, msg.velocity, msg.effort = sample.position, sample.velocity, sample.effort
        self.joint_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        st = self.driver.status()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        bus = DiagnosticStatus(name="driver: bus", hardware_id=st.port, message=st.message)
        bus.level = DiagnosticStatus.OK if st.connected else DiagnosticStatus.ERROR
        bus.values = [
            KeyValue(key="cycles", value=str(st.cycles)),
            KeyValue(key="reconnect_attempts", value=str(st.reconnect_attempts)),
            KeyValue(key="corrupt_packets", value=str(st.corrupt_packets)),
            KeyValue(key="watchdog_trips", value=str(st.watchdog_trips)),
        ]
        array.status.append(bus)
        for joint in self.driver.joints:
            h = st.health[joint.name]
            s = DiagnosticStatus(name=f"driver: {joint.name}", hardware_id=f"dynamixel id {joint.motor_id}")
            if not st.connected or not h.responding:
                s.level, s.message = DiagnosticStatus.ERROR, h.problem or "not responding"
            elif h.safe:
                s.level, s.message = (
                    DiagnosticStatus.ERROR,
                    f"torque off after hardware error {h.hardware_error:#04x}",
                )
            elif h.hardware_error:
                s.level, s.message = DiagnosticStatus.WARN, f"hardware error {h.hardware_error:#04x}"
            else:
                s.level, s.message = DiagnosticStatus.OK, "ok"
            s.values = [
                KeyValue(key="temperature_degC", value=f"{h.temperature:.0f}"),
                KeyValue(key="voltage_V", value=f"{h.voltage:.1f}"),
                KeyValue(key="hardware_error", value=str(h.hardware_error)),
                KeyValue(key="timeouts", value=str(st.timeouts.get(joint.name, 0))),
                KeyValue(key="status_errors", value=str(st.status_errors.get(joint.name, 0))),
                KeyValue(key="reboots", value=str(h.reboots)),
            ]
            array.status.append(s)
        self.diag_pub.publish(array)

    def destroy_node(self) -> None:
        self.driver.shutdown()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    rclpy.init(args=argv)
    node = DriverNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
