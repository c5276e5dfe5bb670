"""`archimede record`: record topics to an MCAP file until Ctrl-C, SIGTERM or --duration."""

from __future__ import annotations

import argparse
import datetime as dt
import glob
import signal
import sys
import time
from pathlib import Path

from archimede_description.arguments import integer, positive_number
from archimede_description.bag.writer import (
    DEFAULT_CHUNK_BYTES,
    MIN_SPLIT_BYTES,
    RecordingWriter,
    SplitPolicy,
)

from .topics import selection

MAX_SECONDS = 1e9  # s: recording times are int64 nanoseconds (292 years); more is a mistake
MAX_FILE_BYTES = 2**62
MAX_CHUNK_BYTES = 1 << 30  # a chunk is held in memory until it is written


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="archimede record", description=__doc__.split(":", 1)[1].strip())
    p.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    p.add_argument("-a", "--all", action="store_true", help="record every topic, also ones appearing later")
    p.add_argument("-o", "--output", type=Path, help="output .mcap file (default: archimede_<date>.mcap)")
    p.add_argument("--exclude", metavar="REGEX", help="skip topics matching this regular expression")
    p.add_argument("--include-hidden-topics", action="store_true", help="with -a, also record hidden topics")
    p.add_argument("--max-duration", type=positive_number("--max-duration", high=MAX_SECONDS, unit="s"),
                   metavar="S", help="split into a new file every S seconds")
    p.add_argument("--max-size", type=integer("--max-size", low=0, high=MAX_FILE_BYTES), metavar="BYTES",
                   help=f"split into a new file at this size (at least {MIN_SPLIT_BYTES})")
    p.add_argument("--duration", type=positive_number("--duration", high=MAX_SECONDS, unit="s"), metavar="S",
                   help="stop after S seconds")
    p.add_argument("--chunk-size", type=integer("--chunk-size", low=1, high=MAX_CHUNK_BYTES),
                   default=DEFAULT_CHUNK_BYTES, metavar="BYTES",
                   help="uncompressed chunk size; a crash loses at most one chunk (default %(default)s)")
    p.add_argument("--use-sim-time", action="store_true", help="stamp messages with /clock time")
    p.add_argument("--node-name", default="archimede_recorder")
    return p


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []


def main(argv: list[str]) -> int:
    own, ros_args = _split_ros_args(list(argv))
    parser = _parser()
    args = parser.parse_args(own)
    try:
        chosen = selection(args.topics, args.all, args.exclude, args.include_hidden_topics)
        split_ns = None if args.max_duration is None else round(args.max_duration * 1e9)
        split = SplitPolicy(args.max_size, split_ns)
    except ValueError as exc:
        parser.error(str(exc))
    output = args.output or Path(f"archimede_{dt.datetime.now():%Y_%m_%d-%H_%M_%S}.mcap")
    if output.suffix != ".mcap":
        parser.error(f"{output}: the output name must end in .mcap")
    if output.is_dir():
        parser.error(f"-o/--output {output}: is a directory, not a file")
    taken = sorted(output.parent.glob(f"{glob.escape(output.stem)}_[0-9]*.mcap")) if split.active else (
        [output] if output.exists() else [])
    if taken:
        print(f"archimede record: {taken[0]}: already exists; not overwriting it", file=sys.stderr)
        return 1
    return _record(args, chosen, split, output, ros_args)


def _record(args, chosen, split, output: Path, ros_args: list[str]) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from .recorder_node import Recorder

    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    try:
        writer = RecordingWriter(output, split, chunk_bytes=args.chunk_size)
    except OSError as exc:
        print(f"archimede record: cannot write {output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    rclpy.init(args=["archimede_record", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(args.node_name, parameter_overrides=[
        Parameter("use_sim_time", value=True)] if args.use_sim_time else [])
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    recorder = None
    try:
        print(f"recording to {writer.files[0]} (Ctrl-C to stop)", flush=True)
        recorder = Recorder(node, writer, chosen)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while not stop and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
    finally:
        files = writer.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    names = ", ".join(str(f) for f in files)
    topics = len(recorder.topics) if recorder else 0
    print(f"wrote {writer.message_count} messages on {topics} topics to {names}", flush=True)
    if recorder and recorder.dropped_before_clock:
        print(f"({recorder.dropped_before_clock} messages arrived before the first /clock and were not kept)")
    return 0
