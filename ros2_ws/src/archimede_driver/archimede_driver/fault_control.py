"""Faults injected into a running fake bus from outside: one JSON object per Unix datagram.

e.g. {"fault": "drop", "count": 3, "id": 4}, {"fault": "corrupt"}, {"fault": "delay", "seconds": 0.05},
{"fault": "hardware_error", "id": 2, "bits": 32}, {"fault": "unplug"}, {"fault": "replug"},
{"fault": "clear"}. Served by the bus's responder (the process holding the control tables).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import threading

from archimede_driver.protocol import HardwareError


def parse_ids(text: str) -> list[int]:
    """'1-8' or '1,2,5-6' -> ids; a malformed list is an error naming the bad part."""
    ids: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        if not (lo.strip().isdigit() and (not hi or hi.strip().isdigit())) or len(part) > 16:
            raise argparse.ArgumentTypeError(f"bad id range {part!r} (use e.g. 1-8 or 1,3,5-6)")
        first, last = int(lo), int(hi or lo)
        if not 0 <= first <= last <= 252:
            raise argparse.ArgumentTypeError(f"ids must be numbers in 0..252, got {part!r}")
        ids += list(range(first, last + 1))
    if not ids or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"ids must be distinct numbers in 0..252, got {text!r}")
    return ids


def apply_fault(server, order: dict) -> str:
    """Carry out one order on a FakeBusServer; a bad order is a ValueError naming what is wrong."""
    if not isinstance(order, dict):
        raise ValueError("a control message must be a JSON object")
    kind = order.get("fault")
    faults = server.bus.faults
    motor_id = order.get("id")
    if motor_id is not None and (not isinstance(motor_id, int) or isinstance(motor_id, bool)):
        raise ValueError(f"id must be an integer, got {motor_id!r}")
    count = order.get("count", 1)
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= 1_000_000:
        raise ValueError(f"count must be an integer in 1..1000000, got {count!r}")
    if kind == "drop":
        faults.drop(count, motor_id)
    elif kind == "corrupt":
        faults.corrupt(count, motor_id)
    elif kind == "delay":
        seconds = order.get("seconds")
        if not isinstance(seconds, int | float) or isinstance(seconds, bool) or not 0.0 <= seconds <= 10.0:
            raise ValueError(f"seconds must be a number in [0, 10], got {seconds!r}")
        faults.delay(float(seconds), count, motor_id)
    elif kind == "hardware_error":
        bits = order.get("bits", int(HardwareError.OVERLOAD))
        if not isinstance(bits, int) or isinstance(bits, bool) or not 0 < bits < 256:
            raise ValueError(f"bits must be an integer in 1..255, got {bits!r}")
        if motor_id is None:
            raise ValueError("hardware_error needs an id")
        server.bus.raise_hardware_error(motor_id, HardwareError(bits))
    elif kind == "unplug":
        server.unplug()
    elif kind == "replug":
        server.replug()
    elif kind == "clear":
        faults.clear()
    else:
        raise ValueError(f"unknown fault {kind!r}")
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
            print(apply_fault(server, json.loads(data)), flush=True)
        except (ValueError, KeyError, TypeError, RecursionError) as err:
            print(f"fakebus: ignored control message {data[:80]!r}: {err}", flush=True)
    sock.close()
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)
