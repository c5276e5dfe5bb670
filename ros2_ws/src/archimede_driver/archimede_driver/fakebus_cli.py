"""`archimede fakebus`: serve eight fake motors (each its role's model) on a pty until interrupted.

The motors' free shafts step in this process; the bus's protocol side answers from a process of
its own (`bus_host`), so replies keep the motors' timing however busy the machine is. With
`--control SOCKET`, faults can be injected from outside over a Unix datagram socket, one JSON
object per datagram (`fault_control`), e.g. {"fault": "drop", "count": 3, "id": 4}.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from archimede_description import DescriptionError, load_rover
from archimede_description.arguments import integer
from archimede_driver import control_table as ct
from archimede_driver.bus_host import BusHost, default_link
from archimede_driver.fakebus_server import engine_chunk
from archimede_driver.fault_control import parse_ids
from archimede_driver.motor_engine import FreeShaftEngine
from archimede_driver.motor_model import motor_limits
from archimede_driver.scheduling import FIRMWARE_PRIORITY, MAX_PRIORITY, RESPONDER_PRIORITY


def _baud(text: str) -> int:
    if not text.isdigit() or len(text) > 8 or int(text) not in ct.BAUD_RATES.values():
        raise argparse.ArgumentTypeError(
            f"must be one of the XM430's baud rates {sorted(ct.BAUD_RATES.values())}, got {text!r}")
    return int(text)


def main(argv: list[str] | None = None) -> int:
    try:
        rover = load_rover()
    except DescriptionError as err:
        print(f"archimede fakebus: {err}", file=sys.stderr)
        return 2
    parser = argparse.ArgumentParser(prog="archimede fakebus", description=__doc__.splitlines()[0])
    parser.add_argument("--link", help="path to make a symlink to the pseudo-terminal "
                                       "(default: one of this process's own, printed at start)")
    parser.add_argument("--baud", type=_baud, default=rover.motors.baudrate, help="bus baud rate (bit/s)")
    parser.add_argument("--ids", type=parse_ids, default=parse_ids("1-8"), help="motor ids, e.g. 1-8")
    parser.add_argument("--control", help="Unix datagram socket path for fault injection")
    parser.add_argument("--priority", type=integer("--priority", low=0, high=MAX_PRIORITY),
                        default=RESPONDER_PRIORITY,
                        help=f"SCHED_FIFO priority of the responder, 0 for normal scheduling (default "
                             f"{RESPONDER_PRIORITY}; refused without privileges, then normal)")
    args = parser.parse_args(argv)
    try:  # each motor as its role's model
        limits = motor_limits(rover, args.ids)
    except ValueError as err:
        print(f"archimede fakebus: --ids: {err}", file=sys.stderr)
        return 2
    engine = FreeShaftEngine(limits, len(args.ids))
    host = BusHost(engine, args.ids, args.baud, args.link or default_link("fakebus"),
                   chunk=engine_chunk(engine.physics_step), control=args.control, priority=args.priority,
                   engine_priority=FIRMWARE_PRIORITY if args.priority else 0, engine_nice=0)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        host.start()
    except RuntimeError as err:
        print(f"archimede fakebus: {err}", file=sys.stderr)
        return 2
    try:
        while not stop.wait(0.2):
            if not host.alive:
                print("archimede fakebus: the responder process died", file=sys.stderr)
                return 1
    finally:
        host.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
