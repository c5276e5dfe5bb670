"""`archimede driver`: talk to motors on a serial port (a real OpenCR or the fake bus).

    archimede driver --port /dev/ttyACM0 scan [--ids 1-8]
    archimede driver --port /dev/ttyACM0 ping 3
    archimede driver --port /dev/ttyACM0 read 3 present_position
    archimede driver --port /dev/ttyACM0 write 3 led 1
Register values are shown raw and, where the register has a unit, in SI.
"""

from __future__ import annotations

import argparse
import sys

from archimede_description import DescriptionError, load_rover
from archimede_description.arguments import integer, positive_number
from archimede_driver import control_table as ct
from archimede_driver.client import CommunicationError, DynamixelClient
from archimede_driver.fault_control import parse_ids
from archimede_driver.protocol import ProtocolError


def _show(register: ct.Register, raw: int) -> str:
    if register.scale is None:
        return f"{register.name} = {raw}"
    return f"{register.name} = {raw} ({register.to_si(raw):.6g} {register.si_unit})".rstrip()


MOTOR_ID = integer("id", low=0, high=252)  # 253-255 are reserved or broadcast in Protocol 2.0


def build_parser(baudrate: int) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="archimede driver", description=__doc__.splitlines()[0])
    parser.add_argument("--port", default="/dev/ttyACM0")
    parser.add_argument("--baud", type=integer("--baud", low=1, high=10_500_000), default=baudrate)
    parser.add_argument("--timeout", type=positive_number("--timeout", high=60.0, unit="s"), default=0.1,
                        help="s to wait for a reply beyond its wire time")
    sub = parser.add_subparsers(dest="command", required=True)
    scan = sub.add_parser("scan", help="ping a range of ids")
    scan.add_argument("--ids", type=parse_ids, default=parse_ids("1-8"))
    ping = sub.add_parser("ping")
    ping.add_argument("id", type=MOTOR_ID)
    read = sub.add_parser("read", help="read a register by name")
    read.add_argument("id", type=MOTOR_ID)
    read.add_argument("register", choices=sorted(ct.REGISTERS))
    write = sub.add_parser("write", help="write a register by name (raw value)")
    write.add_argument("id", type=MOTOR_ID)
    write.add_argument("register", choices=sorted(ct.REGISTERS))
    write.add_argument("value", type=integer("value"))
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        rover = load_rover()
    except DescriptionError as err:
        print(f"archimede driver: {err}", file=sys.stderr)
        return 2
    parser = build_parser(rover.motors.baudrate)
    try:
        args = parser.parse_args(argv)
        if args.command == "write":  # refused before the port is opened
            register = ct.reg(args.register)
            if not register.minimum <= args.value <= register.maximum:
                parser.error(f"value: {register.name} takes {register.minimum}..{register.maximum}, "
                             f"got {args.value}")
    except SystemExit as exc:  # argparse has printed the message naming the argument
        return int(exc.code or 0)
    try:
        client = DynamixelClient(args.port, args.baud, margin=args.timeout)
    except CommunicationError as err:
        print(f"archimede driver: {err}", file=sys.stderr)
        return 2
    try:
        if args.command == "scan":
            found = client.scan(args.ids)
            for motor_id, (model, firmware) in found.items():
                print(f"id {motor_id}: model {model}, firmware {firmware}")
            print(f"{len(found)} of {len(args.ids)} ids answered")
            return 0 if found else 1
        if args.command == "ping":
            model, firmware = client.ping(args.id)
            print(f"id {args.id}: model {model}, firmware {firmware}")
            return 0
        register = ct.reg(args.register)
        if args.command == "read":
            raw = register.decode(client.read(args.id, register.address, register.size))
            print(_show(register, raw))
            return 0
        client.write(args.id, register.address, register.encode(args.value))
        print(f"wrote {_show(register, args.value)}")
        return 0
    except ProtocolError as err:
        print(f"archimede driver: {err}", file=sys.stderr)
        return 1
    finally:
        client.close()


if __name__ == "__main__":
    raise SystemExit(main())
