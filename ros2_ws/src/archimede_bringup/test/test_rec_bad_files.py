"""A damaged MCAP file of any kind ends in one line naming the file, never a traceback.

A valid recording is cut short or has bytes overwritten anywhere (header, chunks, summary,
footer) and goes through `bag info`, `bag check`, `bag recover` and replay's completeness check.
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

from builtin_interfaces.msg import Duration
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message

from archimede_bringup.recording import bag_cli
from archimede_bringup.recording.bagfile import BagError, require_complete
from archimede_description.bag.qos import Qos, to_yaml
from archimede_description.bag.schema import ros2msg_text
from archimede_description.bag.writer import RecordingWriter, SplitPolicy, Topic


def _valid_recording() -> bytes:
    """A few small chunks of one topic, written by the recorder's own writer."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "valid.mcap"
        writer = RecordingWriter(path, SplitPolicy(), chunk_bytes=256)
        name = "builtin_interfaces/msg/Duration"
        schema = ros2msg_text(name).encode()
        writer.add_topic(Topic("/wait", name, schema, to_yaml([Qos()]), "RIHS01_" + "0" * 64))
        for i in range(40):
            message = serialize_message(Duration(sec=i, nanosec=i))
            writer.write("/wait", message, 1_000_000_000 + i * 1_000_000)
        writer.close()
        return path.read_bytes()


VALID = _valid_recording()


def _run(main, argv) -> tuple[object, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cut=st.integers(0, len(VALID)),
       flips=st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.binary(min_size=1, max_size=8)),
                      max_size=4))
def test_a_cut_or_overwritten_recording_is_reported_in_one_line(cut, flips):
    data = bytearray(VALID[:cut] if not flips else VALID)
    for at, patch in flips:
        data[at:at + len(patch)] = patch
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "damaged.mcap"
        path.write_bytes(bytes(data))
        for verb in ("info", "check", "recover"):
            out = ["-o", str(Path(folder) / f"out-{verb}.mcap")] if verb == "recover" else []
            code, err = _run(bag_cli.main, [verb, str(path), *out])
            assert code in (0, 1, 3), (verb, code, err)
            assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, (verb, err)
        try:  # what replay checks before it plays: complete, or a BagError naming the file
            require_complete(path)
        except BagError as exc:
            assert str(path) in str(exc) and "\n" not in str(exc)
