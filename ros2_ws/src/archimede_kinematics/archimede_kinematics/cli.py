"""`archimede kinematics`: solve or plot the inverse kinematics of a driving mode.

`solve --batch` reads JSON lines so that thousands of commands cost one process start. A command
beyond `--command-range` times the rover's top speed is refused naming the field and the bound,
as the kinematics node refuses it (its `command_range` parameter, the same default): such a
number is a units mistake, not a request. Every bad batch line gets its own error record and
the batch goes on.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from archimede_description.arguments import finite_number, integer, positive_number
from archimede_description.inputs import InputFileError, parse_json, shown
from archimede_description.outputs import output_file, replace_atomically
from archimede_kinematics.controller import CommandError, ControllerConfig, check_twist
from archimede_kinematics.ik import InverseKinematics
from archimede_kinematics.model import KinematicModel, Twist, model_from_rover
from archimede_kinematics.modes import Mode, parse_mode
from archimede_kinematics.report import solution_json

MAX_LINE_BYTES = 64 * 1024  # a batch line is one small JSON object; a longer one is refused, not parsed
BATCH_KEYS = ("mode", "vx", "vy", "wz")
_FIELDS = {"linear.x": "vx", "linear.y": "vy", "angular.z": "wz"}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede kinematics", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="action", required=True)
    for name, text in (("solve", "print the solution as one JSON object"),
                       ("plot", "draw the rover, wheels, velocities and ICR to a PNG")):
        s = sub.add_parser(name, help=text, description=text)
        s.add_argument("--mode", default="GENERAL_ACKERMANN",
                       help="driving mode name or number: " + ", ".join(m.name for m in Mode))
        s.add_argument("--vx", type=finite_number("--vx"), default=0.0, help="forward velocity [m/s]")
        s.add_argument("--vy", type=finite_number("--vy"), default=0.0, help="leftward velocity [m/s]")
        s.add_argument("--wz", type=finite_number("--wz"), default=0.0,
                       help="yaw rate [rad/s], counter-clockwise")
        s.add_argument("--command-range", type=positive_number("--command-range", high=1e6),
                       default=ControllerConfig.command_range,
                       help="refuse a twist beyond this many times the top speed, as the node's parameter "
                            "of that name does (default %(default)s)")
        s.add_argument("--description", help="rover description YAML (default: the installed one)")
    sub.choices["solve"].add_argument(
        "--batch", action="store_true",
        help='read {"mode": ..., "vx": ..., "vy": ..., "wz": ...} per line on stdin, '
             'write one result per line')
    plot = sub.choices["plot"]
    plot.add_argument("--out", type=output_file("--out", ".png"), default="kinematics.png",
                      help="PNG file to write")
    plot.add_argument("--all-modes", action="store_true", help="one panel per mode for the same twist")
    plot.add_argument("--dpi", type=integer("--dpi", low=10, high=600), default=80,
                      help="resolution of the PNG (10 to 600)")
    return p


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {shown(value)}")
    try:
        number = float(value)
    except OverflowError:  # a JSON integer of hundreds of digits
        raise ValueError(f"{name}: {shown(value)} is out of range (beyond any float)") from None
    if not math.isfinite(number):
        raise ValueError(f"{name} is {number}: the twist must be finite")
    return number


def _twist(model: KinematicModel, command_range: float, names: dict[str, str], vx, vy, wz) -> Twist:
    """The command as a Twist, refused like the node refuses it; errors use the caller's names."""
    twist = Twist(_number(names["vx"], vx), _number(names["vy"], vy), _number(names["wz"], wz))
    try:
        check_twist(twist, model, command_range)
    except CommandError as exc:
        raise ValueError(f"{names[_FIELDS[exc.field]]}: {exc.reason} (--command-range {command_range:g} "
                         "times the top speed)") from None
    return twist


def _lines(stream):
    """(line number, bytes or None for a line over MAX_LINE_BYTES) of a text or binary stream."""
    raw = getattr(stream, "buffer", None)
    number = 0
    while True:
        if raw is None:  # a text stream (tests hand in a StringIO)
            line = stream.readline(MAX_LINE_BYTES + 1)
            chunk = line.encode("utf-8", "surrogateescape")
        else:
            chunk = raw.readline(MAX_LINE_BYTES + 1)
        if not chunk:
            return
        number += 1
        if len(chunk) > MAX_LINE_BYTES and not chunk.endswith(b"\n"):
            while chunk and not chunk.endswith(b"\n"):  # skip the rest of the line, in bounded pieces
                chunk = raw.readline(MAX_LINE_BYTES) if raw is not None else stream.readline(MAX_LINE_BYTES)
            yield number, None
        else:
            yield number, chunk


JSON_WHITESPACE = " \t\r\n"  # RFC 8259's whitespace: what a blank batch line may hold


def _batch_item(ik: InverseKinematics, default_mode: Mode, command_range: float, line: bytes | None) -> dict:
    if line is None:
        raise ValueError(f"longer than {MAX_LINE_BYTES} bytes")
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 text (byte 0x{line[exc.start]:02x} at column {exc.start + 1})") from None
    if not text.strip(JSON_WHITESPACE):  # a blank line; str.strip() would also eat \x1c-\x1f
        return {}
    try:
        item = parse_json(text)
    except InputFileError as exc:
        raise ValueError(str(exc)) from None
    if not isinstance(item, dict):
        kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(type(item),
                                                                                              "a number")
        raise ValueError(f"each line must be a JSON object, got {kind}")
    unknown = [k for k in item if k not in BATCH_KEYS]
    if unknown:
        raise ValueError(f"unknown key {shown(unknown[0])} (expected {', '.join(BATCH_KEYS)})")
    mode = parse_mode(item.get("mode", default_mode))
    twist = _twist(ik.model, command_range, {"vx": "vx", "vy": "vy", "wz": "wz"},
                   item.get("vx", 0.0), item.get("vy", 0.0), item.get("wz", 0.0))
    return solution_json(ik.model, ik.solve(mode, twist))


def _batch(ik: InverseKinematics, default_mode: Mode, lines, out,
           command_range: float = ControllerConfig.command_range) -> int:
    failures = 0
    for lineno, line in _lines(lines):
        try:
            result = _batch_item(ik, default_mode, command_range, line)
        except ValueError as exc:  # every bad input ends here, named; json.JSONDecodeError is one too
            failures += 1
            result = {"error": f"line {lineno}: {exc}"}
        if result:
            out.write(json.dumps(result) + "\n")
    return 1 if failures else 0


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # argparse has printed the message naming the option
        return int(exc.code or 0)
    from archimede_description import DescriptionError, load_rover

    try:
        rover = load_rover(args.description)
    except DescriptionError as exc:
        print(f"archimede kinematics: {exc}", file=sys.stderr)
        return 2
    model = model_from_rover(rover)
    ik = InverseKinematics(model)
    try:
        mode = parse_mode(args.mode)
        if args.action == "solve" and args.batch:
            return _batch(ik, mode, sys.stdin, sys.stdout, args.command_range)
        twist = _twist(model, args.command_range, {"vx": "--vx", "vy": "--vy", "wz": "--wz"},
                       args.vx, args.vy, args.wz)
    except ValueError as exc:
        print(f"archimede kinematics: {exc}", file=sys.stderr)
        return 2
    if args.action == "solve":
        print(json.dumps(solution_json(model, ik.solve(mode, twist))))
        return 0
    from archimede_kinematics.plot import save_figure

    modes = list(Mode) if args.all_modes else [mode]
    solutions = [ik.solve(m, twist) for m in modes]
    try:
        replace_atomically(args.out, lambda tmp: save_figure(tmp, model, solutions,
                                                             rover.geometry.wheel_width, args.dpi))
    except OSError as exc:
        print(f"archimede kinematics: --out {args.out}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(args.out)
    return 0
