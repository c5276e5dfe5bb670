"""The driver's ROS 2 shell: parameters, /wheel_commands in, /joint_states and /diagnostics out.

All behaviour lives in `WheelDriver`; this file only wires it to topics and a timer. Time: with
use_sim_time (the simulated stack) the cycle and the command timeout run on /clock, else on a
steady clock (a wall-clock jump must not stop or release the rover); stamps are the node's clock.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from archimede_description import load_rover, topics
from archimede_description.ros_parameters import declare
from archimede_description.ros_shell import run_node
from archimede_driver.parameters import driver_parameters
from archimede_driver.scheduling import request_fifo
from archimede_driver.wheel_driver import BusStatus, CommandError, DriverConfig, WheelDriver
from archimede_msgs.msg import WheelCommands

DIAGNOSTICS_PERIOD = 1.0  # s


def motor_level(status: BusStatus, name: str) -> tuple[int, str]:
    """A motor's diagnostic level and message."""
    h = status.health[name]
    if not status.connected or not h.responding:
        return DiagnosticStatus.ERROR, h.problem or "not responding"
    if h.safe:
        return DiagnosticStatus.ERROR, f"torque off after hardware error {h.hardware_error:#04x}"
    if h.hardware_error:
        return DiagnosticStatus.WARN, f"hardware error {h.hardware_error:#04x}"
    return DiagnosticStatus.OK, "ok"


def bus_level(status: BusStatus, motor_levels: list[int]) -> int:
    """The bus is as well as its motors: ERROR when none can move the rover, WARN when some cannot."""
    if not status.connected or all(level == DiagnosticStatus.ERROR for level in motor_levels):
        return DiagnosticStatus.ERROR
    return max(motor_levels, default=DiagnosticStatus.OK)


class DriverNode(Node):
    def __init__(self) -> None:
        super().__init__("driver")
        rover = load_rover()
        params = declare(self, driver_parameters(rover))
        self.config = DriverConfig(
            port=params["port"], baudrate=params["baudrate"], rate_hz=params["rate_hz"],
            hardware_error_policy=params["hardware_error_policy"], fast_read=params["fast_sync_read"],
            margin=params["reply_margin"], command_timeout=params["command_timeout"])
        self.driver = WheelDriver(rover, self.config)
        sim_time = self.get_parameter("use_sim_time").value
        self._timing = self.get_clock() if sim_time else Clock(clock_type=ClockType.STEADY_TIME)
        self.joint_pub = self.create_publisher(JointState, topics.JOINT_STATES, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        self.create_subscription(WheelCommands, topics.WHEEL_COMMANDS, self._on_command, 10)
        self.create_timer(1.0 / self.config.rate_hz, self._cycle)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._last_message = ""
        # The executor spins in this thread: the cycle's timer, and with it every bus transaction.
        self.scheduling = request_fifo(params["thread_priority"])
        if self.scheduling.granted or not self.scheduling.asked:
            self.get_logger().info(f"bus cycle at {self.scheduling.detail}")
        else:
            self.get_logger().warning(f"bus cycle at {self.scheduling.detail}")

    def _now(self) -> float:
        return self._timing.now().nanoseconds * 1e-9

    def _on_command(self, msg: WheelCommands) -> None:
        try:
            self.driver.set_command(list(msg.steer_angle), list(msg.wheel_rate), self._now())
        except CommandError as err:
            self.get_logger().error(f"refused wheel command: {err}", throttle_duration_sec=1.0)

    def _cycle(self) -> None:
        now = self._now()
        sample = self.driver.step(now)
        if self.driver.message != self._last_message:
            self._last_message = self.driver.message
            if self.driver.connected:
                self.get_logger().info(self.driver.message)
            else:
                self.get_logger().warning(self.driver.message)
        if sample is None or not any(sample.fresh):
            return
        # Only what this cycle read: a joint whose read failed is left out, never repeated as new.
        fresh = [k for k, ok in enumerate(sample.fresh) if ok]
        msg = JointState()
        # Stamped when the motors took the readings (their own clocks, mapped onto ours), not when
        # they arrived: a loaded host receives them late by a varying amount.
        age = Duration(nanoseconds=int(max(0.0, self._now() - sample.stamp) * 1e9))
        msg.header.stamp = (self.get_clock().now() - age).to_msg()
        msg.name = [sample.names[k] for k in fresh]
        msg.position = [sample.position[k] for k in fresh]
        msg.velocity = [sample.velocity[k] for k in fresh]
        msg.effort = [sample.effort[k] for k in fresh]
        self.joint_pub.publish(msg)

    def _publish_diagnostics(self) -> None:
        st = self.driver.status()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        motors = []
        for joint in self.driver.joints:
            h = st.health[joint.name]
            s = DiagnosticStatus(name=f"driver: {joint.name}", hardware_id=f"dynamixel id {joint.motor_id}")
            s.level, s.message = motor_level(st, joint.name)
            s.values = [
                KeyValue(key="temperature_degC", value=f"{h.temperature:.0f}"),
                KeyValue(key="voltage_V", value=f"{h.voltage:.1f}"),
                KeyValue(key="hardware_error", value=str(h.hardware_error)),
                KeyValue(key="timeouts", value=str(st.timeouts.get(joint.name, 0))),
                KeyValue(key="status_errors", value=str(st.status_errors.get(joint.name, 0))),
                KeyValue(key="stale_reads", value=str(h.stale_reads)),
                KeyValue(key="reboots", value=str(h.reboots)),
            ]
            motors.append(s)
        bus = DiagnosticStatus(name="driver: bus", hardware_id=st.port, message=st.message)
        bus.level = bus_level(st, [m.level for m in motors])
        bus.values = [
            KeyValue(key="cycles", value=str(st.cycles)),
            KeyValue(key="reconnect_attempts", value=str(st.reconnect_attempts)),
            KeyValue(key="corrupt_packets", value=str(st.corrupt_packets)),
            KeyValue(key="watchdog_trips", value=str(st.watchdog_trips)),
            KeyValue(key="late_replies", value=str(st.late_replies)),
            KeyValue(key="reply_margin_ms", value=f"{st.reply_margin * 1e3:.1f}"),
            KeyValue(key="scheduling", value=self.scheduling.detail),
            KeyValue(key="motors_ok", value=str(sum(m.level == DiagnosticStatus.OK for m in motors))),
        ]
        array.status = [bus, *motors]
        self.diag_pub.publish(array)

    def stop(self) -> None:
        """Torque off on every stop (the last thing the node does on the bus)."""
        self.driver.shutdown()


def main(argv: list[str] | None = None) -> int:
    return run_node(DriverNode, "driver_node", argv)


if __name__ == "__main__":
    raise SystemExit(main())
