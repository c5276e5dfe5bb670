"""`archimede kinematics`: solve or plot the inverse kinematics of a driving mode.

`solve --batch` reads JSON lines so that thousands of commands cost one process start.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from archimede_kinematics.ik import InverseKinematics
from archimede_kinematics.model import Twist, model_from_rover
from archimede_kinematics.modes import Mode, parse_mode
from archimede_kinematics.report import solution_json


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede kinematics", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="action", required=True)
    for name, text in (("solve", "print the solution as one JSON object"),
                       ("plot", "draw the rover, wheels, velocities and ICR to a PNG")):
        s = sub.add_parser(name, help=text, description=text)
        s.add_argument("--mode", default="GENERAL_ACKERMANN",
                       help="driving mode name or number: " + ", ".join(m.name for m in Mode))
        s.add_argument("--vx", type=float, default=0.0, help="forward velocity [m/s]")
        s.add_argument("--vy", type=float, default=0.0, help="leftward velocity [m/s]")
        s.add_argument("--wz", type=float, default=0.0, help="yaw rate [rad/s], counter-clockwise")
        s.add_argument("--description", help="rover description YAML (default: the installed one)")
    sub.choices["solve"].add_argument(
        "--batch", action="store_true",
        help='read {"mode": ..., "vx": ..., "vy": ..., "wz": ...} per line on stdin, '
             'write one result per line')
    plot = sub.choices["plot"]
    plot.add_argument("--out", default="kinematics.png", help="PNG file to write")
    plot.add_argument("--all-modes", action="store_true", help="one panel per mode for the same twist")
    plot.add_argument("--dpi", type=int, default=80, help="resolution of the PNG")
    return p


def _twist(vx, vy, wz) -> Twist:
    for name, value in (("vx", vx), ("vy", vy), ("wz", wz)):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{name} is {value}: the twist must be finite")
    return Twist(float(vx), float(vy), float(wz))


def _batch(ik: InverseKinematics, default_mode: Mode, lines, out) -> int:
    failures = 0
    for lineno, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            item = json.loads(line)
            if not isinstance(item, dict):
                raise ValueError("each line must be a JSON object")
            mode = parse_mode(item.get("mode", default_mode))
            twist = _twist(item.get("vx", 0.0), item.get("vy", 0.0), item.get("wz", 0.0))
            result = solution_json(ik.model, ik.solve(mode, twist))
        except ValueError as exc:  # json.JSONDecodeError is a ValueError too
            failures += 1
            result = {"error": f"line {lineno}: {exc}"}
        out.write(json.dumps(result) + "\n")
    return 1 if failures else 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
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
            return _batch(ik, mode, sys.stdin, sys.stdout)
        twist = _twist(args.vx, args.vy, args.wz)
    except ValueError as exc:
        print(f"archimede kinematics: {exc}", file=sys.stderr)
        return 2
    if args.action == "solve":
        print(json.dumps(solution_json(model, ik.solve(mode, twist))))
        return 0
    from archimede_kinematics.plot import save_figure

    modes = list(Mode) if args.all_modes else [mode]
    save_figure(args.out, model, [ik.solve(m, twist) for m in modes], rover.geometry.wheel_width, args.dpi)
    print(args.out)
    return 0
