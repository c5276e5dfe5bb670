"""`archimede view`: serve the running rover to Foxglove: the model, its paths, the plots.

Starts the robot state node (URDF on /robot_description, /tf for every link, the view's plot
topics) and the view node (every topic over a Foxglove WebSocket) as the launcher starts a
profile: `archimede up PROFILE --view` does the same beside the stack. Then open Foxglove,
"Open connection" -> Foxglove WebSocket -> ws://ADDRESS:PORT, and import the layout printed below.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from archimede_bringup import discovery
from archimede_bringup.launcher import Launcher, LaunchError
from archimede_bringup.stack import VIEW
from archimede_bringup.view.channels import DEFAULT_ADDRESS, DEFAULT_PORT
from archimede_description.arguments import integer, positive_number


def layout_path() -> Path:
    """The shipped Foxglove layout: the installed share, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("archimede_bringup")) / "config" / "foxglove-layout.json"
        if share.is_file():
            return share
    except (ImportError, LookupError, ValueError):
        pass
    return Path(__file__).resolve().parents[2] / "config" / "foxglove-layout.json"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede view", description=__doc__.split("\n\n")[0])
    p.add_argument("--port", type=integer("--port", low=0, high=65535), default=DEFAULT_PORT,
                   help=f"WebSocket port (default {DEFAULT_PORT})")
    p.add_argument("--address", default=DEFAULT_ADDRESS,
                   help=f"address to serve on (default {DEFAULT_ADDRESS}; 0.0.0.0 to let other machines in)")
    p.add_argument("--no-state", action="store_true",
                   help="serve only (another robot_state, or robot_state_publisher, already runs)")
    p.add_argument("--duration", type=positive_number("--duration", high=1e7, unit="s"), default=None,
                   help="stop after this many seconds")
    discovery.add_arguments(p)
    return p


def main(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    try:
        settings = discovery.from_arguments(args)
    except discovery.DiscoveryError as exc:
        print(f"archimede view: {exc}", file=sys.stderr)
        return 2
    specs = []
    for spec in VIEW:
        if spec.name == "view":
            spec = replace(spec, parameters={**spec.parameters, "address": args.address, "port": args.port})
        elif args.no_state:
            continue
        specs.append(spec)
    print(f"[view] {settings.describe()}", flush=True)
    print(f"[view] Foxglove: open ws://{args.address}:{args.port}; layout: {layout_path()}", flush=True)
    try:
        return Launcher(tuple(specs)).run(duration=args.duration)
    except LaunchError as exc:
        print(f"archimede view: {exc}", file=sys.stderr)
        return 2
