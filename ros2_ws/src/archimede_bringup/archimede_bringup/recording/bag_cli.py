"""`archimede bag`: inspect (info), validate (check) or repair (recover) an MCAP recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from archimede_description.outputs import output_file

from .bagfile import BagError
from .check import check, errors
from .info import bag_info, format_info
from .recover import recover


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede bag", description=__doc__.split(":", 1)[1].strip())
    sub = p.add_subparsers(dest="verb", required=True)
    info = sub.add_parser("info", help="topics, types, message counts and time span")
    info.add_argument("file", type=Path)
    chk = sub.add_parser("check", help="validate against the MCAP ros2 profile and rosbag2's needs")
    chk.add_argument("file", type=Path)
    rec = sub.add_parser("recover", help="rewrite a truncated or damaged file as a valid one")
    rec.add_argument("file", type=Path)
    rec.add_argument("-o", "--output", type=output_file("-o/--output", ".mcap"), required=True,
                     help="new .mcap file to write")
    return p


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"info": _info, "check": _check, "recover": _recover}[args.verb](args)
    except BagError as exc:
        print(f"archimede bag {args.verb}: {exc}", file=sys.stderr)
        return 1


def _info(args) -> int:
    print(format_info(bag_info(args.file)))
    return 0


def _check(args) -> int:
    findings = check(args.file)
    for finding in findings:
        print(finding)
    bad = errors(findings)
    print(f"{args.file}: {len(bad)} errors, {len(findings) - len(bad)} warnings"
          + ("" if bad else " - OK"))
    return 1 if bad else 0


def _recover(args) -> int:
    result = recover(args.file, args.output)
    lost = []
    if result.damaged_chunks:
        lost.append(f"{result.damaged_chunks} damaged chunks dropped")
    if result.orphan_messages:
        lost.append(f"{result.orphan_messages} messages on channels whose definition was lost")
    state = "complete" if result.input_complete else f"truncated: {result.stopped_because}"
    print(f"saved {result.messages} messages from {result.chunks} complete chunks of {args.file} ({state})"
          f"{'; ' + '; '.join(lost) if lost else ''} -> {args.output}")
    return 0 if result.lossless else 3
