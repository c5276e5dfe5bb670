"""The recorder node: discovers topics, subscribes to their raw bytes, hands them to the writer.

Subscriptions are `raw=True`, so messages are never deserialized in Python: the CDR bytes from
DDS go to the file as they are. The node only wires the graph to the core (selection, QoS
adaptation, schema text, writer).

Whatever topics are chosen, it also listens to the simulator's latched set-up (topics.SIM_SCENARIO:
terrain, start, rover description, fitted model) and writes it into the file's metadata
(archimede_sim.plant.scenario_record), so a recording of the simulated stack says what it was made on
and `archimede resim` can run it again there.

A topic that only has subscribers so far (the kinematics' /cmd_vel before a teleop starts) is
subscribed to at once, with a QoS every publisher those subscribers can hear also matches: waiting
for the publisher to be discovered lost a drive's first commands. Its channel is written when its
first message arrives, with the offers of the publishers then known, as for any other topic. If
those publishers keep a history for late joiners (transient local) that the early subscription
could not take, the topic is subscribed to again as they offer, and what was already written is
not written twice.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from archimede_description import topics
from archimede_description.bag.qos import adapt_to_offers, for_listeners, history_upgrade, to_yaml
from archimede_description.bag.schema import SchemaNotFound, ros2msg_text
from archimede_description.bag.writer import RecordingWriter, Topic

from .message_types import TypeNotFound, import_message_type
from .ros_qos import from_rclpy, to_rclpy
from .topics import TopicSelection

DISCOVERY_PERIOD_S = 0.25
SYNC_PERIOD_S = 1.0  # bounds what a crash can lose for slow topics, whose chunks fill slowly
QUEUE_DEPTH = 1000  # deep enough to ride out Python pauses at kHz rates
DRAIN_LIMIT = 500  # messages taken per callback before timers get their turn again


class Recorder:
    """Keeps the subscriptions in step with the graph and feeds every message to the writer."""

    def __init__(self, node: Node, writer: RecordingWriter, selection: TopicSelection,
                 say: Callable[[str], None] = print):
        self._node = node
        self._writer = writer
        self._selection = selection
        self._say = say
        self._subscriptions: dict[str, object] = {}
        self._skipped: set[str] = set()
        self._unregistered: dict[str, tuple[str, bytes, str]] = {}  # heard ahead: (type, schema, hash)
        self._ahead: dict[str, tuple[object, object]] = {}  # subscribed ahead: (message type, its QoS)
        self._written: dict[str, set[int]] = {}  # source stamps written, while ahead or just upgraded
        self._sim_time = bool(node.get_parameter("use_sim_time").value)
        self._clock = node.get_clock()
        self.dropped_before_clock = 0
        self.scenario_recorded = False
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._scenario = node.create_subscription(String, topics.SIM_SCENARIO, self._on_scenario, latched)
        self.discover()
        # Steady clock: with use_sim_time the node's clock stands still until /clock arrives, and
        # discovery must not wait for that.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        node.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        node.create_timer(SYNC_PERIOD_S, writer.sync, clock=steady)

    @property
    def topics(self) -> list[str]:
        return sorted(self._subscriptions)

    def discover(self) -> None:
        for name in list(self._ahead):
            self._upgrade(name)
        for name, types in self._node.get_topic_names_and_types():
            if name in self._subscriptions or name in self._skipped or not self._selection.wants(name):
                continue
            if len(types) != 1:
                self._skip(name, f"it carries several types ({', '.join(types)})")
                continue
            publishers = self._node.get_publishers_info_by_topic(name)
            if publishers:
                self._subscribe(name, types[0], publishers, ahead=False)
            elif listeners := self._listeners(name):
                self._subscribe(name, types[0], listeners, ahead=True)

    def _listeners(self, name: str) -> list:
        """The topic's subscribers other than this node's own (its set-up subscription)."""
        me = (self._node.get_name(), self._node.get_namespace())
        return [s for s in self._node.get_subscriptions_info_by_topic(name)
                if (s.node_name, s.node_namespace) != me]

    def _subscribe(self, name: str, type_name: str, endpoints: list, ahead: bool) -> None:
        """Subscribe to `name`; `endpoints` are its publishers, or its subscribers when `ahead`."""
        try:
            msg_type = import_message_type(type_name)
            schema = ros2msg_text(type_name)
        except (TypeNotFound, SchemaNotFound) as exc:
            self._skip(name, f"its type {type_name} is not available here: {exc}")
            return
        profiles = [from_rclpy(e.qos_profile) for e in endpoints]
        if ahead:
            qos = for_listeners(profiles, QUEUE_DEPTH)
            self._unregistered[name] = (type_name, schema.encode(), str(endpoints[0].topic_type_hash))
            self._ahead[name] = (msg_type, qos)
            self._written[name] = set()
        else:
            qos, warning = adapt_to_offers(profiles, QUEUE_DEPTH)
            if warning:
                self._node.get_logger().warning(f"{name}: {warning}")
            self._writer.add_topic(Topic(name, type_name, schema.encode(), to_yaml(profiles),
                                         str(endpoints[0].topic_type_hash)))
        self._subscriptions[name] = self._node.create_subscription(
            msg_type, name, partial(self._on_message, name), to_rclpy(qos), raw=True)
        before = " (no publisher yet)" if ahead else ""
        self._say(f"recording {name} [{type_name}] {qos.reliability}/{qos.durability}{before}")

    def _upgrade(self, name: str) -> None:
        """A topic subscribed to ahead, once its publishers are known: subscribed again to take the
        history they keep (history_upgrade), the old subscription dropped after the new one exists
        (what it had not yet handed over comes again in that history)."""
        publishers = self._node.get_publishers_info_by_topic(name)
        if not publishers:
            return
        msg_type, current = self._ahead.pop(name)
        qos = history_upgrade(current, [from_rclpy(p.qos_profile) for p in publishers], QUEUE_DEPTH)
        if qos is None:
            self._written.pop(name, None)
            return
        old = self._subscriptions[name]
        self._subscriptions[name] = self._node.create_subscription(
            msg_type, name, partial(self._on_message, name), to_rclpy(qos), raw=True)
        self._node.destroy_subscription(old)
        self._say(f"recording {name} again {qos.reliability}/{qos.durability}: its publishers keep a "
                  "history for late joiners")

    def _register(self, name: str) -> None:
        """The channel of a topic subscribed to ahead, once a message proves a publisher exists."""
        type_name, schema, type_hash = self._unregistered.pop(name)
        publishers = self._node.get_publishers_info_by_topic(name)
        offers = [from_rclpy(p.qos_profile) for p in publishers]
        self._writer.add_topic(Topic(name, type_name, schema, to_yaml(offers),
                                     str(publishers[0].topic_type_hash) if publishers else type_hash))

    def _on_scenario(self, msg: String) -> None:
        from archimede_sim.plant import scenario_record

        if self.scenario_recorded:
            return
        try:
            record = scenario_record.metadata(msg.data)
        except (ValueError, KeyError, TypeError, RecursionError) as exc:
            self._node.get_logger().warning(f"{topics.SIM_SCENARIO}: not a simulator set-up ({exc}); "
                                            "not written into the metadata")
            return
        self._writer.add_metadata(scenario_record.METADATA_NAME, record)
        self.scenario_recorded = True
        self._say(f"the simulator's set-up (terrain {record['terrain']}) is in the recording's metadata")

    def _skip(self, name: str, why: str) -> None:
        self._skipped.add(name)
        self._node.get_logger().warning(f"not recording {name}: {why}")

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if topic in self._unregistered:
            self._register(topic)
        self._store(topic, data, info)
        # The executor hands over one message per wake-up, and that overhead (not writing) caps a
        # Python recorder at a few kHz; so take what DDS already holds for this topic right away.
        subscription = self._subscriptions[topic]
        for _ in range(DRAIN_LIMIT):
            with subscription.handle:
                taken = subscription.handle.take_message(subscription.msg_type, True)
            if taken is None:
                return
            self._store(topic, *taken)

    def _store(self, topic: str, data: bytes, info: dict) -> None:
        written = self._written.get(topic)
        if written is not None and (stamp := info.get("source_timestamp")):
            if stamp in written:
                return  # heard early, and again in the history of the upgraded subscription
            if topic in self._ahead:
                written.add(stamp)
            elif not written or stamp > max(written):
                del self._written[topic]  # past the history: nothing more can come twice
        if self._sim_time:
            log_time = self._clock.now().nanoseconds
            if log_time == 0:
                self.dropped_before_clock += 1  # like rosbag2: nothing is stamped before the first /clock
                return
        else:
            # The middleware's reception stamp (system clock, like the node's): exact even for
            # messages taken in a batch.
            log_time = info.get("received_timestamp") or self._clock.now().nanoseconds
        self._writer.write(topic, data, log_time, info.get("source_timestamp") or log_time)
