"""`archimede`: the stack's one command line.

Each subcommand lives in the package that owns it and exposes `main(argv) -> int`; this module
only dispatches, importing the owner lazily so `archimede --help` stays fast and a broken
subsystem cannot break the others' commands.
"""

from __future__ import annotations

import importlib
import sys

from archimede_bringup import discovery
from archimede_bringup.discovery import DDS_COMMANDS

# name -> (module with main(argv) -> int, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "up": ("archimede_bringup.launcher", "start the stack's nodes as processes from a launch description"),
    "demo": ("archimede_bringup.demo", "run what the stack can do end to end, writing plots and JSON"),
    "describe": ("archimede_bringup.describe", "print or check the rover description in use"),
    "drive": ("archimede_bringup.drive", "teleoperate over /cmd_vel for a set time; report where it went"),
    "teleop": ("archimede_bringup.teleop.cli", "drive from the keyboard or a joystick, with a dead-man"),
    "view": ("archimede_bringup.view.cli", "serve the live rover to Foxglove (model, paths, plots)"),
    "record": ("archimede_bringup.recording.record_cli", "record topics to a rosbag2-compatible MCAP file"),
    "replay": ("archimede_bringup.recording.replay_cli", "replay an MCAP recording onto its topics"),
    "bag": ("archimede_bringup.recording.bag_cli", "inspect, check or recover an MCAP recording"),
    "kinematics": ("archimede_kinematics.cli", "solve or plot the inverse kinematics of a driving mode"),
    "fakebus": ("archimede_driver.fakebus_cli", "serve a fake OpenCR Dynamixel bus on a pseudo-terminal"),
    "driver": ("archimede_driver.cli", "talk to motors on a serial port: scan, ping, read, write"),
    "sim": ("archimede_sim.cli", "run the Kane-model simulator: drop, obstacle and sweep studies; "
                                 "`sim fidelity`: the model against a drop or drive recording"),
    "resim": ("archimede_fidelity.resim_cli",
              "re-simulate a recorded drive and compare it, channel by channel"),
}
# `archimede sim fidelity ...` lives in archimede_fidelity (it sits above the simulator, which must
# not import it), so it is routed here rather than by the simulator's own command line.
FIDELITY = ("archimede_fidelity.cli", "where a drop recording and the model differ, and why")


def _usage() -> str:
    width = max(len(n) for n in SUBCOMMANDS)
    lines = ["usage: archimede <command> [options]", "", "The Archimede rover stack.", "", "commands:"]
    lines += [f"  {name:<{width}}  {text}" for name, (_, text) in SUBCOMMANDS.items()]
    lines += ["", "Run 'archimede <command> --help' for a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name == "sim" and rest[:1] == ["fidelity"]:  # the fidelity tool's own package, above the simulator
        name, rest = "fidelity", rest[1:]
    elif name not in SUBCOMMANDS:
        print(f"archimede: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name = FIDELITY[0] if name == "fidelity" else SUBCOMMANDS[name][0]
    if name in DDS_COMMANDS:  # one domain and discovery scope for every process of the stack
        try:
            discovery.apply(discovery.resolve())
        except discovery.DiscoveryError as exc:
            print(f"archimede {name}: {exc}", file=sys.stderr)
            return 2
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"archimede {name}: not available in this build ({module_name} missing)", file=sys.stderr)
            return 2
        raise
    from archimede_description import DescriptionError

    try:
        return int(module.main(rest) or 0)
    except DescriptionError as exc:  # the rover file is read lazily by many commands: one message for all
        print(f"archimede {name}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    try:
        sys.exit(main())
    except BrokenPipeError:  # output piped into `head` and the like
        sys.exit(0)
