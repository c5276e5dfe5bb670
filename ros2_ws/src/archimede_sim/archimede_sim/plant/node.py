"""The simulator's ROS 2 shell: the simulated clock, ground truth and the IMU out, nothing in.

Runs in the `sim serve` process next to the engine; it only reads `SimEngine.ground_truth`
(replaced whole by the engine thread after every run) and the runner's pacing, and publishes them.
The stack in simulation runs on simulated time: this node publishes /clock (the engine's clock)
and every other node sets use_sim_time, so when the physics cannot keep real time the whole stack
runs slower instead of the bus answering late. Everything here is stamped with simulated time. It
does not publish /tf odom -> base_link; the kinematics' odometry owns that transform.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String

from archimede_description import topics
from archimede_description.names import FRAME_BASE, FRAME_ODOM
from archimede_sim.plant.engine import JOINT_NAMES, OdomFrame, SimEngine

DIAGNOSTICS_PERIOD = 0.5  # s of wall time
TRUTH_HISTORY_S = 15.0  # s of ground truth kept for late subscribers (transient local); 750
# messages at 50 Hz, within the recorder's 1000-deep queue
SLOW_FACTOR = 0.9  # a real-time factor below this over a diagnostics period is reported (WARN)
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


def _stamp(seconds: float):
    return Time(nanoseconds=int(round(seconds * 1e9))).to_msg()


class GroundTruthNode(Node):
    """Publishes /clock, /ground_truth/odom, /ground_truth/joint_states, /imu and the plant's health,
    and (once, latched) what the run is made on: `scenario`, archimede_sim.plant.scenario_record's JSON."""

    def __init__(self, engine: SimEngine, runner, *, rate_hz: float = 50.0, clock_hz: float = 200.0,
                 scenario: str = ""):
        super().__init__("sim")
        if not (rate_hz > 0.0 and clock_hz > 0.0):
            raise ValueError(f"rates must be positive, got rate_hz={rate_hz!r}, clock_hz={clock_hz!r}")
        self.engine, self.runner = engine, runner
        self.frame = OdomFrame(engine)
        # /clock as rclpy's time source subscribes to it: the latest value is all that matters.
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, QoSProfile(depth=1,
                                               reliability=ReliabilityPolicy.BEST_EFFORT))
        # The truth with its last TRUTH_HISTORY_S kept for late joiners (transient local): a recorder
        # started before `up sim` matches it only once DDS discovery has run, which on a loaded 2-core
        # machine took 2.2 s of simulated time in a CI run, and one started 1 s after `up sim`
        # matched 4.6 s later in another; within that history it still gets the world from time 0
        # (the stamps carry the time). A volatile subscriber matches as before, no backlog.
        truth = QoSProfile(depth=max(10, int(math.ceil(TRUTH_HISTORY_S * rate_hz))),
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.odom_pub = self.create_publisher(Odometry, topics.GROUND_TRUTH_ODOM, truth)
        self.joints_pub = self.create_publisher(JointState, topics.GROUND_TRUTH_JOINT_STATES, truth)
        self.imu_pub = self.create_publisher(Imu, topics.IMU, 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, 10)
        # /clock in steps of simulated time, published by the engine thread as it passes each: the
        # nodes' timers (on /clock) then fire on time; a real-time timer's ticks, late on a busy
        # machine, come in jumps and an rcl timer skips the periods a jump covers.
        self._clock_step, self._next_clock = 1.0 / clock_hz, 0.0
        runner.on_step = self.clock_step
        if scenario:  # latched: a recorder that starts later still gets it
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.scenario_pub = self.create_publisher(String, topics.SIM_SCENARIO, latched)
            self.scenario_pub.publish(String(data=scenario))
        self.create_timer(1.0 / rate_hz, self._publish)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._last_diag = (0.0, 0.0, 0.0, time.monotonic())  # sim time, stepping wall s, fell behind, clock

    def clock_step(self, now: float) -> None:
        """The engine's clock has moved to `now`: publish /clock if it passed the next step."""
        if now < self._next_clock:
            return
        self._next_clock = now - now % self._clock_step + self._clock_step
        msg = Clock()
        msg.clock = _stamp(now)
        self.clock_pub.publish(msg)

    def _publish(self) -> None:
        gt = self.engine.ground_truth
        pose = self.frame.base_link(gt)
        stamp = _stamp(gt.time)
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

        joints = JointState()
        joints.header.stamp = stamp
        joints.name = list(JOINT_NAMES)
        joints.position, joints.velocity = list(gt.joint_position), list(gt.joint_velocity)
        self.joints_pub.publish(joints)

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
        engine, pacing = self.engine, self.runner.pacing
        sample = (engine.time, engine.wall_stepping_s, pacing.fell_behind_s, time.monotonic())
        d_sim, d_step, d_behind, d_wall = (a - b for a, b in zip(sample, self._last_diag, strict=True))
        self._last_diag = sample
        factor = d_sim / d_wall if d_wall > 0.0 else 1.0
        torque_on = engine.torque_on
        status = DiagnosticStatus(name="sim: plant", hardware_id="archimede_sim")
        if factor < SLOW_FACTOR:
            status.level = DiagnosticStatus.WARN
            status.message = (f"slower than real time: {factor:.2f} x over the last {d_wall:.1f} s; "
                              "the stack runs on simulated time")
        else:
            status.level, status.message = DiagnosticStatus.OK, "in real time"
        values = {
            "sim_time_s": f"{engine.time:.6f}",
            # Simulated seconds per wall second, over the last period: 1 when it keeps real time.
            "real_time_factor": f"{factor:.3f}",
            # What the model could do: simulated seconds per wall second spent stepping it.
            "capacity_real_time_factor": f"{d_sim / d_step:.3f}" if d_step > 0.0 else "inf",
            "stepping_core_share": f"{d_step / d_wall:.4f}" if d_wall > 0.0 else "0",
            # Since the start: how far simulated time trails real time (nothing is ever skipped).
            "behind_real_time_s": f"{pacing.lag_s:.6f}",
            "fell_behind_last_period_s": f"{d_behind:.6f}",
            # Real time the physics waited for a driver behind it (lockstep), since the start.
            "held_by_host_s": f"{pacing.held_s:.6f}",
            "motors_torque_on": str(torque_on),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = _stamp(engine.time)
        array.status = [status]
        self.diag_pub.publish(array)
