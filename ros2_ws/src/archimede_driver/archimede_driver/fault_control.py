"""Faults injected into a running fake bus from outside: one JSON object per Unix datagram.

e.g. {"fault": "drop", "count": 3, "id": 4}, {"fault": "corrupt"}, {"fault": "delay", "seconds": 0.05},
{"fault": "hardware_error", "id": 2, "bits": 32}, {"fault": "unplug"}, {"fault": "replug"},
{"fault": "clear"}. Served by the bus's responder (the process holding the control tables).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import threading

from archimede_description.arguments import parse_integer
from archimede_description.inputs import parse_json, shown
from archimede_driver.protocol import HardwareError


def parse_ids(text: str) -> list[int]:
    """'1-8' or '1,2,5-6' -> ids; a malformed list is an error naming the bad part."""
    ids: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        try:  # each end checked before the range is built: "1-99999999999999999999" is refused, not listed
            first, last = (parse_integer("id", end.strip(), 0, 252) for end in (lo, hi or lo))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"bad id range {shown(part)} (use ids in 0..252, e.g. 1-8 or "
                                             "1,3,5-6)") from None
        ids += list(range(first, last + 1))
    if not ids or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"ids must be distinct numbers in 0..252, got {shown(text)}")
    return ids


def _field(order: dict, key: str, default, low, high, kind=int):
    """order[key] (or default) as a number of `kind` in [low, high]; ValueError names the key."""
    value = order.get(key, default)
    number = isinstance(value, int) if kind is int else isinstance(value, int | float)
    if isinstance(value, bool) or not number:
        what = "a whole number" if kind is int else "a number"
        raise ValueError(f"{key} must be {what}, got {shown(value)}")
    if not low <= value <= high:
        raise ValueError(f"{key} must be in {low}..{high}, got {shown(value)}")
    return kind(value)


def apply_fault(server, order: dict) -> str:
    """Carry out one order on a FakeBusServer; a bad order is a ValueError naming what is wrong."""
    if not isinstance(order, dict):
        raise ValueError(f"a control message must be a JSON object, got {shown(order)}")
    kind = order.get("fault")
    faults = server.bus.faults
    motor_id = None if order.get("id") is None else _field(order, "id", None, 0, 252)
    count = _field(order, "count", 1, 1, 1_000_000)
    if kind == "drop":
        faults.drop(count, motor_id)
    elif kind == "corrupt":
        faults.corrupt(count, motor_id)
    elif kind == "delay":
        faults.delay(_field(order, "seconds", None, 0.0, 10.0, float), count, motor_id)
    elif kind == "hardware_error":
        if motor_id is None:
            raise ValueError("hardware_error needs an id")
        bits = _field(order, "bits", int(HardwareError.OVERLOAD), 0, 255)
        server.bus.raise_hardware_error(motor_id, HardwareError(bits))
    elif kind == "unplug":
        server.unplug()
    elif kind == "replug":
        server.replug()
    elif kind == "clear":
        faults.clear()
    else:
        raise ValueError(f"unknown fault {shown(kind)}")
    return f"applied {kind}"


def serve_control(server, path: str, stop: threading.Event) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(0.2)
    while not stop.is_set():
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        try:
            print(apply_fault(server, parse_json(data.decode("utf-8"))), flush=True)
        except ValueError as err:  # bad JSON, not UTF-8, nested too deeply, a bad field: all named
            print(f"fakebus: ignored control message {shown(data)}: {err}", flush=True)
    sock.close()
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)
