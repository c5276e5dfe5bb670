"""The view node: every live topic to Foxglove over a WebSocket (foxglove_bridge is not on PyPI).

Discovers topics as the recorder does, subscribes to their raw CDR bytes with QoS matched to the
publishers, and logs them on a foxglove-sdk channel each (view.channels). Open Foxglove, connect
to ws://ADDRESS:PORT and import the layout archimede_bringup/config/foxglove-layout.json.
"""

from __future__ import annotations

import sys
import time
from functools import partial

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from archimede_bringup.recording.message_types import TypeNotFound, import_message_type
from archimede_bringup.recording.ros_qos import from_rclpy, to_rclpy
from archimede_bringup.view.channels import ChannelTable, start_server
from archimede_bringup.view.parameters import VIEW_PARAMETERS
from archimede_description.bag.qos import adapt_to_offers
from archimede_description.ros_parameters import declare
from archimede_description.ros_shell import run_node

DISCOVERY_PERIOD_S = 0.5
RESEND_PERIOD_S = 0.1
QUEUE_DEPTH = 50


class ViewNode(Node):
    def __init__(self):
        super().__init__("view")
        params = declare(self, VIEW_PARAMETERS)
        address, port = params["address"], params["port"]
        if not address:
            raise ValueError("address must be a host address, got ''")
        self.table = ChannelTable()
        try:
            self.server = start_server(self.table, address, port)
        except Exception as exc:
            raise OSError(f"cannot serve on {address}:{port}: {exc}") from None
        self._raw_subscriptions: dict[str, object] = {}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        self.create_timer(RESEND_PERIOD_S, self._resend, clock=steady)
        # The port actually bound (port 0 picks a free one): tests and scripts read this line.
        self.get_logger().info(f"Foxglove WebSocket server on ws://{address}:{self.server.port}")
        self.discover()

    def discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if not self.table.wants(name, types):
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue  # nobody publishes yet; look again later
            offers = [from_rclpy(p.qos_profile) for p in publishers]
            qos, _warning = adapt_to_offers(offers, QUEUE_DEPTH)
            try:
                msg_type = import_message_type(types[0]) if len(types) == 1 else None
            except TypeNotFound as exc:
                self.table.skipped[name] = f"its type is not available here: {exc}"
                self.get_logger().warning(f"not serving {name}: {self.table.skipped[name]}")
                continue
            served = self.table.add(name, types, latched=qos.durability == "transient_local")
            if served is None:
                self.get_logger().warning(f"not serving {name}: {self.table.skipped[name]}")
                continue
            self._raw_subscriptions[name] = self.create_subscription(
                msg_type, name, partial(self._on_message, name), to_rclpy(qos), raw=True)
            self.get_logger().info(f"serving {name} [{types[0]}]")

    def _on_message(self, topic: str, data: bytes) -> None:
        self.table.forward(topic, data, time.time_ns())

    def _resend(self) -> None:
        self.table.resend_latched(time.time_ns())

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(argv: list[str] | None = None) -> int:
    return run_node(ViewNode, "view", argv)


if __name__ == "__main__":
    sys.exit(main())
