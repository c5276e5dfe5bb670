"""The simulator's ROS 2 shell: ground truth and the IMU out, nothing in.

Runs in the `sim serve` process next to the fake bus; it only reads `SimPlant.ground_truth`
(replaced whole by the bus thread after every step) and publishes it, stamped with the wall time
the state was brought up to date:
the loop runs in real time behind a serial line, so there is no /clock. It does not publish
/tf odom -> base_link; the kinematics' odometry owns that transform.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import Imu

from archimede_description.names import FRAME_BASE, FRAME_ODOM
from archimede_sim.plant import OdomFrame, SimPlant

DIAGNOSTICS_PERIOD = 0.5  # s
# The sim is exact; these say how far a consumer should trust the sampled values (1 ms hold, 2 ms
# finite-difference acceleration), not a sensor's noise.
POSE_VARIANCE = 1e-8  # m^2, rad^2
TWIST_VARIANCE = 1e-6  # (m/s)^2, (rad/s)^2
ORIENTATION_VARIANCE = 1e-8  # rad^2
ANGULAR_VELOCITY_VARIANCE = 1e-6  # (rad/s)^2
ACCELERATION_VARIANCE = 1e-2  # (m/s^2)^2


def _diagonal(value: float) -> list[float]:
    return [value if i % 7 == 0 else 0.0 for i in range(36)]


def _diagonal3(value: float) -> list[float]:
    return [value if i % 4 == 0 else 0.0 for i in range(9)]


class GroundTruthNode(Node):
    """Publishes /ground_truth/odom, /imu and the plant's health on /diagnostics."""

    def __init__(self, plant: SimPlant, bus, rate_hz: float = 50.0):
        super().__init__("sim")
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        self.plant, self.bus = plant, bus
        self.frame = OdomFrame(plant)
        self.odom_pub = self.create_publisher(Odometry, "/ground_truth/odom", 10)
        self.imu_pub = self.create_publisher(Imu, "/imu", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0 / rate_hz, self._publish)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._last_diag = (0.0, 0.0, 0.0, time.monotonic())  # sim time, stepping wall and CPU s, clock

    def _publish(self) -> None:
        gt = self.plant.ground_truth
        pose = self.frame.base_link(gt)
        # Stamped when the state was brought up to date, not when published: a bus thread held back
        # by a loaded machine leaves the snapshot older than the timer's tick.
        stamp = Time(nanoseconds=int(gt.wall_time * 1e9)).to_msg()
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, FRAME_ODOM, FRAME_BASE
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        p.x, p.y, p.z = pose.position
        q.x, q.y, q.z, q.w = pose.quaternion
        lin, ang = odom.twist.twist.linear, odom.twist.twist.angular
        lin.x, lin.y, lin.z = pose.linear_velocity
        ang.x, ang.y, ang.z = pose.angular_velocity
        odom.pose.covariance = _diagonal(POSE_VARIANCE)
        odom.twist.covariance = _diagonal(TWIST_VARIANCE)
        self.odom_pub.publish(odom)

        imu = Imu()
        imu.header.stamp, imu.header.frame_id = stamp, FRAME_BASE
        o = imu.orientation
        o.x, o.y, o.z, o.w = pose.quaternion
        w, a = imu.angular_velocity, imu.linear_acceleration
        w.x, w.y, w.z = gt.angular_velocity
        a.x, a.y, a.z = self.frame.specific_force(gt)
        imu.orientation_covariance = _diagonal3(ORIENTATION_VARIANCE)
        imu.angular_velocity_covariance = _diagonal3(ANGULAR_VELOCITY_VARIANCE)
        imu.linear_acceleration_covariance = _diagonal3(ACCELERATION_VARIANCE)
        self.imu_pub.publish(imu)

    def _publish_diagnostics(self) -> None:
        plant = self.plant
        sample = (plant.sim_time, plant.wall_stepping_s, plant.cpu_stepping_s, time.monotonic())
        d_sim, d_wall, d_cpu, d_now = (a - b for a, b in zip(sample, self._last_diag, strict=True))
        self._last_diag = sample
        sim_t = sample[0]
        torque_on = sum(1 for d in self.bus.devices if d.torque_on)
        status = DiagnosticStatus(name="sim: plant", hardware_id="archimede_sim")
        if plant.skipped_s > 0.0 or plant.torque_mismatches:
            status.level = DiagnosticStatus.WARN
            status.message = (f"behind real time: {plant.skipped_s:.3f} s not simulated"
                              if plant.skipped_s > 0.0 else "bus torque differs from the held duty law")
        else:
            status.level, status.message = DiagnosticStatus.OK, "in real time"
        values = {
            "sim_time_s": f"{sim_t:.6f}",
            # Sim seconds per wall second spent stepping the model, and that stepping's share of a core.
            "real_time_factor": f"{d_sim / d_wall:.3f}" if d_wall > 0.0 else "inf",
            "stepping_core_share": f"{d_wall / d_now:.4f}" if d_now > 0.0 else "0",
            # The same per CPU second of the stepping thread: without the waits for the GIL.
            "cpu_real_time_factor": f"{d_sim / d_cpu:.3f}" if d_cpu > 0.0 else "inf",
            "skipped_s": f"{plant.skipped_s:.6f}",
            "torque_mismatches": str(plant.torque_mismatches),
            "motors_torque_on": str(torque_on),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)
