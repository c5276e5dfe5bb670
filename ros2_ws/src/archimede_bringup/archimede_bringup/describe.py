"""`archimede describe`: show or check a rover description file.

`--check FILE` validates a candidate file the way every node will at start-up, so a typo is
found before a launch, not during one.
"""

from __future__ import annotations

import argparse
import json
import sys

from archimede_description import DescriptionError, load_rover
from archimede_description.inputs import shown
from archimede_description.rover import as_plain


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="archimede describe", description=__doc__.split("\n\n")[0])
    parser.add_argument("--file", help="rover description to read (default: the installed one, or "
                                       "$ARCHIMEDE_DESCRIPTION)")
    parser.add_argument("--check", metavar="FILE", help="validate FILE and report the first problem")
    parser.add_argument("--key", help="print only this dotted key, e.g. steering.limits.fl")
    args = parser.parse_args(argv)
    try:
        rover = load_rover(args.check or args.file)
    except DescriptionError as exc:
        print(f"archimede describe: {exc}", file=sys.stderr)
        return 1
    if args.check:
        print(f"{rover.source}: valid")
        return 0
    data = as_plain(rover)
    if args.key:
        for part in args.key.split("."):
            if not isinstance(data, dict) or part not in data:
                print(f"archimede describe: {shown(args.key)}: unknown key", file=sys.stderr)
                return 1
            data = data[part]
    print(json.dumps(data, indent=2))
    return 0
