"""ROS topics as Foxglove WebSocket channels, without rclpy: CDR bytes in, the same bytes out.

Each topic becomes one channel with message encoding `cdr` and its `ros2msg` schema text (built
like the recorder builds it, every nested definition included), so the Foxglove app decodes the
bytes exactly as it decodes a rosbag2 MCAP file: nothing is deserialized in Python. Latched
topics (transient local: /robot_description, /tf_static) keep their last message and send it
again when a client subscribes, as a late ROS subscriber would get it.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import foxglove
from foxglove.websocket import ServerListener

from archimede_bringup.recording.topics import is_hidden
from archimede_description.bag.schema import SchemaNotFound, ros2msg_text

SERVER_NAME = "archimede"
DEFAULT_PORT = 8765
DEFAULT_ADDRESS = "127.0.0.1"


@dataclass
class Served:
    topic: str
    type_name: str
    channel: object  # foxglove.Channel
    latched: bool
    last: bytes | None = None
    count: int = 0


@dataclass
class ChannelTable:
    """The channels being served, and the re-sends owed to newly subscribed clients."""

    channels: dict[str, Served] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)  # topic -> why
    _resend: set[str] = field(default_factory=set)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def wants(self, topic: str, types: list[str]) -> bool:
        return topic not in self.channels and topic not in self.skipped and not is_hidden(topic) \
            and bool(types)

    def add(self, topic: str, types: list[str], latched: bool, make_channel=None) -> Served | None:
        """Open a channel for a topic; records why not (several types, no schema) and returns None."""
        if len(types) != 1:
            self.skipped[topic] = f"it carries several types ({', '.join(types)})"
            return None
        type_name = types[0]
        try:
            schema = ros2msg_text(type_name)
        except SchemaNotFound as exc:
            self.skipped[topic] = f"its type {type_name} has no schema here: {exc}"
            return None
        make = make_channel or _foxglove_channel
        served = Served(topic, type_name, make(topic, type_name, schema), latched)
        self.channels[topic] = served
        return served

    def forward(self, topic: str, data: bytes, log_time_ns: int) -> None:
        served = self.channels[topic]
        served.count += 1
        if served.latched:
            served.last = data
        served.channel.log(data, log_time=log_time_ns)

    def subscribed(self, topic: str) -> None:
        """A client subscribed (called from the server's thread): owe it the latched message."""
        with self._lock:
            self._resend.add(topic)

    def resend_latched(self, log_time_ns: int) -> list[str]:
        with self._lock:
            owed, self._resend = self._resend, set()
        sent = []
        for topic in sorted(owed):
            served = self.channels.get(topic)
            if served is not None and served.latched and served.last is not None:
                served.channel.log(served.last, log_time=log_time_ns)
                sent.append(topic)
        return sent


def _foxglove_channel(topic: str, type_name: str, schema: str):
    return foxglove.Channel(topic, schema=foxglove.Schema(name=type_name, encoding="ros2msg",
                                                          data=schema.encode()),
                            message_encoding="cdr")


class Listener(ServerListener):
    """The server's callbacks: a subscription to a latched channel asks for its last message."""

    def __init__(self, table: ChannelTable):
        self.table = table

    def on_subscribe(self, client, channel) -> None:
        self.table.subscribed(channel.topic)


def start_server(table: ChannelTable, address: str, port: int):
    """The Foxglove WebSocket server (foxglove-sdk), serving every channel the table opens."""
    return foxglove.start_server(name=SERVER_NAME, host=address, port=port, server_listener=Listener(table))
