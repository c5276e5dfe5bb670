"""`archimede replay`: publish a recorded MCAP file's messages on their topics, at the recorded pace."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from archimede_description.arguments import non_negative_number, positive_number

from .bagfile import BagError, require_complete
from .topics import absolute

MAX_SECONDS = 1e9  # s: recording times are int64 nanoseconds (292 years); more is a mistake
MAX_WAIT = 86400.0  # s: a day


def _remap(text: str) -> tuple[str, str]:
    old, sep, new = text.partition(":=")
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f"remap {text!r} is not OLD:=NEW")
    return absolute(old), absolute(new)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede replay", description=__doc__.split(":", 1)[1].strip())
    p.add_argument("files", type=Path, nargs="+", metavar="FILE",
                   help="recording (.mcap); several files of a split recording play as one")
    p.add_argument("-r", "--rate", type=positive_number("--rate", high=1000.0), default=1.0,
                   help="playback speed factor (default 1)")
    p.add_argument("-l", "--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="replay only these topics")
    p.add_argument("--start-offset", type=non_negative_number("--start-offset", high=MAX_SECONDS, unit="s"),
                   default=0.0, metavar="S", help="skip the first S seconds of the recording")
    p.add_argument("--clock", type=positive_number("--clock", high=1000.0, unit="Hz"), nargs="?", const=40.0,
                   metavar="HZ", help="publish rosgraph_msgs/Clock on /clock (default 40 Hz) for "
                                      "use_sim_time nodes")
    p.add_argument("-m", "--remap", type=_remap, nargs="+", action="extend", default=[], metavar="OLD:=NEW",
                   help="publish topic OLD under the name NEW")
    p.add_argument("-d", "--delay", type=non_negative_number("--delay", high=MAX_WAIT, unit="s"), default=0.0,
                   metavar="S", help="wait S seconds before playing")
    p.add_argument("--wait-for-subscribers", default=0.0, metavar="S",
                   type=non_negative_number("--wait-for-subscribers", high=MAX_WAIT, unit="s"),
                   help="first wait up to S seconds until every topic has a subscriber")
    return p


def main(argv: list[str]) -> int:
    own, ros_args = (argv[:argv.index("--ros-args")], argv[argv.index("--ros-args"):]) \
        if "--ros-args" in argv else (list(argv), [])
    args = _parser().parse_args(own)
    try:
        for path in args.files:
            require_complete(path)
        return _replay(args, ros_args)
    except BagError as exc:
        print(f"archimede replay: {exc}", file=sys.stderr)
        return 1


def _replay(args, ros_args: list[str]) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .player_node import Player, PlayOptions

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    options = PlayOptions(rate=args.rate, loop=args.loop, topics=tuple(absolute(t) for t in args.topics),
                          start_offset_s=args.start_offset, clock_hz=args.clock, remap=dict(args.remap),
                          delay_s=args.delay, wait_for_subscribers_s=args.wait_for_subscribers)
    rclpy.init(args=["archimede_replay", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("archimede_player")
    try:
        player = Player(node, args.files, options)
        published = player.run(lambda: bool(stop))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"replayed {published} messages from {', '.join(str(p) for p in args.files)}", flush=True)
    return 0
