"""`archimede fakebus`: serve eight fake XM430-W350s on a pseudo-terminal until interrupted.

With `--control SOCKET`, faults can be injected from outside over a Unix datagram socket, one
JSON object per datagram, e.g. {"fault": "drop", "count": 3, "id": 4}, {"fault": "corrupt"},
{"fault": "delay", "seconds": 0.05}, {"fault": "hardware_error", "id": 2, "bits": 32},
{"fault": "unplug"}, {"fault": "replug"}.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import threading

from archimede_description import load_rover
from archimede_driver.fakebus import FakeBus
from archimede_driver.fakebus_server import FakeBusServer
from archimede_driver.protocol import HardwareError


def parse_ids(text: str) -> list[int]:
    """'1-8' or '1,2,5-6' -> ids; a malformed list is an error naming the bad part."""
    ids: list[int] = []
    for part in text.split(","):
        try:
            lo, _, hi = part.partition("-")
            ids += list(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad id range {part!r} (use e.g. 1-8 or 1,3,5-6)") from None
    if not ids or any(not 0 <= i <= 252 for i in ids) or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"ids must be distinct numbers in 0..252, got {text!r}")
    return ids


def apply_fault(server: FakeBusServer, order: dict) -> str:
    kind = order.get("fault")
    faults = server.bus.faults
    motor_id = order.get("id")
    count = int(order.get("count", 1))
    if kind == "drop":
        faults.drop(count, motor_id)
    elif kind == "corrupt":
        faults.corrupt(count, motor_id)
    elif kind == "delay":
        faults.delay(float(order["seconds"]), count, motor_id)
    elif kind == "hardware_error":
        server.bus.raise_hardware_error(
            int(motor_id), HardwareError(int(order.get("bits", HardwareError.OVERLOAD)))
        )
    elif kind == "unplug":
        server.unplug()
    elif kind == "replug":
        server.replug()
    elif kind == "clear":
        faults.clear()
    else:
        raise ValueError(f"unknown fault {kind!r}")
    return f"applied {kind}"


def _serve_control(server: FakeBusServer, path: str, stop: threading.Event) -> None:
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
        except (ValueError, KeyError, TypeError) as err:
            print(f"fakebus: ignored control message {data!r}: {err}", flush=True)
    sock.close()
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)


def main(argv: list[str] | None = None) -> int:
    rover = load_rover()
    parser = argparse.ArgumentParser(prog="archimede fakebus", description=__doc__.splitlines()[0])
    parser.add_argument("--link", required=True, help="path to make a symlink to the pseudo-terminal")
    parser.add_argument("--baud", type=int, default=rover.motors.baudrate, help="bus baud rate (bit/s)")
    parser.add_argument("--ids", type=parse_ids, default=parse_ids("1-8"), help="motor ids, e.g. 1-8")
    parser.add_argument("--control", help="Unix datagram socket path for fault injection")
    args = parser.parse_args(argv)
    try:
        bus = FakeBus(args.ids, args.baud)
    except ValueError as err:
        parser.error(str(err))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    server = FakeBusServer(bus, link=args.link)
    try:
        server.start()
    except OSError as err:
        parser.error(f"cannot serve on --link {args.link}: {err}")
    with server:
        print(
            f"fakebus: {len(args.ids)} XM430-W350 (ids {args.ids}) at {args.baud} bit/s on {args.link}"
            f" -> {server.device}",
            flush=True,
        )
        control = None
        if args.control:
            control = threading.Thread(target=_serve_control, args=(server, args.control, stop), daemon=True)
            control.start()
        stop.wait()
        if control is not None:
            control.join(timeout=1.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
