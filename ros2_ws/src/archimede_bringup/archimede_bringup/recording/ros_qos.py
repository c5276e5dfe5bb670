"""Conversion between the core's `Qos` and rclpy's `QoSProfile`; the only QoS code importing rclpy."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from archimede_description.bag.qos import INFINITE_NS, Qos


def _ns(duration: Duration) -> int:
    return min(int(duration.nanoseconds), INFINITE_NS)


def from_rclpy(profile: QoSProfile) -> Qos:
    return Qos(
        history=profile.history.name.lower(),
        depth=int(profile.depth),
        reliability=profile.reliability.name.lower(),
        durability=profile.durability.name.lower(),
        deadline_ns=_ns(profile.deadline),
        lifespan_ns=_ns(profile.lifespan),
        liveliness=profile.liveliness.name.lower(),
        liveliness_lease_duration_ns=_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def to_rclpy(qos: Qos) -> QoSProfile:
    history = HistoryPolicy[qos.history.upper()]
    if history in (HistoryPolicy.UNKNOWN, HistoryPolicy.SYSTEM_DEFAULT):
        history = HistoryPolicy.KEEP_LAST
    profile = QoSProfile(
        history=history,
        depth=max(qos.depth, 1),
        reliability=ReliabilityPolicy[qos.reliability.upper()],
        durability=DurabilityPolicy[qos.durability.upper()],
        liveliness=LivelinessPolicy[qos.liveliness.upper()],
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )
    # Infinite stays at rclpy's default (0 = unspecified), which every RMW treats as infinite.
    if qos.deadline_ns < INFINITE_NS:
        profile.deadline = Duration(nanoseconds=qos.deadline_ns)
    if qos.lifespan_ns < INFINITE_NS:
        profile.lifespan = Duration(nanoseconds=qos.lifespan_ns)
    if qos.liveliness_lease_duration_ns < INFINITE_NS:
        profile.liveliness_lease_duration = Duration(nanoseconds=qos.liveliness_lease_duration_ns)
    return profile
