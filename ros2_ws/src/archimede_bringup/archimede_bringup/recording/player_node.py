"""The player: publishes a recording's raw bytes on its topics, at the recorded pace scaled by a rate.

Publishers use the QoS the recorded publishers offered (so latched topics are transient_local
again). Timing is kept against a monotonic clock from the start of each pass, so a slow publish
delays one message, not every later one.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from archimede_description import topics
from archimede_description.bag.qos import for_playback

from .bagfile import BagError
from .message_types import TypeNotFound, import_message_type
from .reader import PlaybackClock, RecordedTopic, iter_recording, read_recording_topics, recording_time_range
from .ros_qos import to_rclpy

CLOCK_TOPIC = topics.CLOCK
MAX_SLEEP_NS = 50_000_000  # re-check the stop flag this often while waiting
ACK_TIMEOUT_NS = 2_000_000_000  # at most this long for reliable subscribers to acknowledge at the end


@dataclass(frozen=True)
class PlayOptions:
    rate: float = 1.0
    loop: bool = False
    topics: tuple[str, ...] = ()  # empty = all
    start_offset_s: float = 0.0
    clock_hz: float | None = None
    remap: dict[str, str] = field(default_factory=dict)
    delay_s: float = 0.0
    wait_for_subscribers_s: float = 0.0


class Player:
    def __init__(self, node: Node, paths: list[Path], options: PlayOptions,
                 say: Callable[[str], None] = print):
        self._node = node
        self._paths = paths
        self._options = options
        self._say = say
        self._first, self._last = recording_time_range(paths)
        span_s = (self._last - self._first) / 1e9
        if options.start_offset_s > span_s:
            raise BagError(paths[0], f"--start-offset {options.start_offset_s} s is past the end of the "
                                     f"recording ({span_s:.3f} s long)")
        recorded = read_recording_topics(paths)
        wanted = set(options.topics) or set(recorded)
        if options.clock_hz is not None:
            wanted.discard(CLOCK_TOPIC)  # the player's own clock replaces a recorded one
        for name in sorted(set(options.topics) - set(recorded)):
            node.get_logger().warning(f"{name} is not in the recording")
        self._publishers = {}
        for name in sorted(wanted & set(recorded)):
            self._advertise(recorded[name])
        self._clock_pub = None
        if options.clock_hz is not None:
            self._clock_pub = node.create_publisher(
                Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.published = 0
        self._next_tick = 0

    def _advertise(self, topic: RecordedTopic) -> None:
        try:
            msg_type = import_message_type(topic.type_name)
        except TypeNotFound as exc:
            self._node.get_logger().warning(f"not replaying {topic.name}: {exc}")
            return
        qos, warning = for_playback(list(topic.offers))
        if warning:
            self._node.get_logger().warning(f"{topic.name}: {warning}")
        target = self._options.remap.get(topic.name, topic.name)
        self._publishers[topic.name] = self._node.create_publisher(msg_type, target, to_rclpy(qos))
        self._say(f"replaying {topic.name}{' as ' + target if target != topic.name else ''} "
                  f"[{topic.type_name}] {qos.reliability}/{qos.durability}")

    def run(self, stopped: Callable[[], bool]) -> int:
        """Play until the end (or forever with loop) or until `stopped()`; returns messages published."""
        self._wait_for_subscribers(stopped)
        if self._options.delay_s > 0:
            self._sleep_until(time.monotonic_ns() + round(self._options.delay_s * 1e9), None, stopped)
        start = self._first + round(self._options.start_offset_s * 1e9)
        if not self._publishers:
            self._node.get_logger().warning("nothing to replay: no selected topic can be published here")
            return 0
        try:
            while not stopped():
                clock = PlaybackClock(start, time.monotonic_ns(), self._options.rate)
                self._next_tick = clock.wall_start_ns
                for message in iter_recording(self._paths, topics=sorted(self._publishers), start_ns=start):
                    if not self._sleep_until(clock.wall_for(message.log_time), clock, stopped):
                        return self.published
                    self._publishers[message.topic].publish(message.data)
                    self.published += 1
                if not self._options.loop:
                    break
            return self.published
        finally:
            self._flush()

    def _flush(self) -> None:
        """Let reliable subscribers acknowledge what was sent before the node goes away.

        Exiting right after the last publish can drop the last messages on their way (rosbag2's
        --wait-for-all-acked); the wait is bounded so a vanished subscriber cannot hang the player.
        """
        for publisher in self._publishers.values():
            publisher.wait_for_all_acked(Duration(nanoseconds=ACK_TIMEOUT_NS))

    def _wait_for_subscribers(self, stopped: Callable[[], bool]) -> None:
        deadline = time.monotonic() + self._options.wait_for_subscribers_s
        while time.monotonic() < deadline and not stopped():
            if all(p.get_subscription_count() > 0 for p in self._publishers.values()):
                return
            time.sleep(0.05)

    def _sleep_until(self, wall_ns: int, clock: PlaybackClock | None, stopped: Callable[[], bool]) -> bool:
        """Wait for `wall_ns`, publishing /clock ticks on the way; False if stopped meanwhile."""
        period = None if self._clock_pub is None or clock is None else round(1e9 / self._options.clock_hz)
        while True:
            if stopped():
                return False
            now = time.monotonic_ns()
            if period is not None:
                self._tick(clock, now, period)
            if now >= wall_ns:
                return True
            wake = wall_ns if period is None else min(wall_ns, self._next_tick)
            time.sleep(max(0, min(wake - now, MAX_SLEEP_NS)) / 1e9)

    def _tick(self, clock: PlaybackClock, now: int, period: int) -> None:
        if now < self._next_tick:
            return
        self._clock_pub.publish(Clock(clock=_time(min(clock.bag_at(now), self._last))))
        self._next_tick += period
        if self._next_tick <= now:  # fell behind (a long publish): skip the missed ticks
            self._next_tick = now + period


def _time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
