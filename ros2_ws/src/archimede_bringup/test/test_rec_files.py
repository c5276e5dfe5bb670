"""Writing, checking, describing and recovering MCAP files, read back by independent readers."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from archimede_bringup.recording import bag_cli, replay_cli
from archimede_bringup.recording.bagfile import BagError
from archimede_bringup.recording.check import check, errors
from archimede_bringup.recording.info import bag_info
from archimede_bringup.recording.reader import (
    PlaybackClock,
    iter_messages,
    iter_recording,
    read_recording_topics,
    read_topics,
)
from archimede_bringup.recording.recover import recover
from archimede_description.bag.qos import Qos, to_yaml
from archimede_description.bag.schema import ros2msg_text
from archimede_description.bag.writer import RecordingWriter, SplitPolicy, Topic

LATCHED = Qos(history="unknown", depth=0, durability="transient_local")


PLAIN = Qos()


def _topic(name: str, type_name: str, offers=(PLAIN,)) -> Topic:
    schema = ros2msg_text(type_name).encode()
    return Topic(name, type_name, schema, to_yaml(list(offers)), "RIHS01_" + "0" * 64)


def _odom(i: int) -> bytes:
    m = Odometry()
    m.header.stamp.sec, m.header.frame_id, m.child_frame_id = i, "odom", "base_link"
    m.pose.pose.position.x = 0.5 * i
    m.pose.covariance = np.arange(36, dtype=float) + i  # numpy array, as rclpy holds it
    return serialize_message(m)


def _write(path, n=200, chunk_bytes=4096, split=None):
    w = RecordingWriter(path, split or SplitPolicy(), chunk_bytes=chunk_bytes)
    w.add_topic(_topic("/odom", "nav_msgs/msg/Odometry"))
    w.add_topic(_topic("/diag", "diagnostic_msgs/msg/DiagnosticStatus", [LATCHED]))
    w.add_topic(_topic("/wait", "builtin_interfaces/msg/Duration"))
    for i in range(n):
        w.write("/odom", _odom(i), 1_000_000_000 + i * 10_000_000, 5 + i)
    status = DiagnosticStatus(level=b"\x02", name="motor", message="hot")  # byte field: length-1 bytes
    w.write("/diag", serialize_message(status), 1_000_000_000)
    w.write("/wait", serialize_message(Duration(sec=-3, nanosec=250)), 1_000_000_001)
    return w.close()


def _decoded(path):
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.publish_time, d) for _s, c, m, d in
                make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]


def test_written_file_decodes_with_mcap_ros2_and_carries_rosbag2_metadata(tmp_path):
    (path,) = _write(tmp_path / "run.mcap")
    got = _decoded(path)
    odom = [d for t, *_rest, d in got if t == "/odom"]
    assert [o.pose.pose.position.x for o in odom] == [0.5 * i for i in range(200)]
    assert list(odom[7].pose.covariance) == list(np.arange(36, dtype=float) + 7)
    (diag,) = [d for t, *_r, d in got if t == "/diag"]
    assert (diag.level, diag.name, diag.message) == (2, "motor", "hot")
    (wait,) = [d for t, *_r, d in got if t == "/wait"]
    assert (wait.sec, wait.nanosec) == (-3, 250)  # signed: Duration's own text is in the schema
    assert [p for t, _l, p, _d in got if t == "/odom"][:3] == [5, 6, 7]
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        (meta,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert summary.statistics.message_count == 202 and len(summary.chunk_indexes) > 5
    assert "offered_qos_profiles" in meta.metadata["serialized_metadata"]
    topics = read_topics(path)
    assert topics["/diag"].offers == (LATCHED,) and topics["/odom"].message_count == 200
    assert check(path) == []


def test_closed_chunks_reach_the_file_before_close(tmp_path):
    """What a SIGKILL would leave: everything up to the last closed chunk is readable."""
    path = tmp_path / "open.mcap"
    w = RecordingWriter(path, chunk_bytes=2048)
    w.add_topic(_topic("/odom", "nav_msgs/msg/Odometry"))
    for i in range(100):
        w.write("/odom", _odom(i), 1000 + i)
    w.sync()
    with open(path, "rb") as f:
        seen = []
        with pytest.raises(EndOfFile):
            for _s, _c, m in NonSeekingReader(f).iter_messages(log_time_order=False):
                seen.append(m.log_time)
    assert seen == [1000 + i for i in range(100)]
    w.close()


@pytest.mark.parametrize("policy", [SplitPolicy(max_bytes=6_000), SplitPolicy(max_duration_ns=400_000_000)])
def test_split_files_each_stand_alone_and_together_hold_everything(tmp_path, policy):
    files = _write(tmp_path / "run.mcap", n=300, chunk_bytes=2048, split=policy)
    assert len(files) >= 3 and files[0].name == "run_0.mcap"
    times = []
    for f in files:
        assert errors(check(f)) == []
        assert set(read_topics(f)) == {"/odom", "/diag", "/wait"}
        times += [m.log_time for m in iter_messages(f, topics=["/odom"])]
    assert times == [1_000_000_000 + i * 10_000_000 for i in range(300)]
    # Played as one recording: merged in time order, counts summed.
    merged = list(iter_recording(files))
    assert [m.log_time for m in merged] == sorted(m.log_time for m in merged) and len(merged) == 302
    assert read_recording_topics(files)["/odom"].message_count == 300
    if policy.max_duration_ns:
        for f in files[:-1]:
            info = bag_info(f)
            assert info.end_ns - info.start_ns < policy.max_duration_ns


def test_check_flags_a_file_written_without_offered_qos_profiles(tmp_path, capsys):
    path = tmp_path / "plain.mcap"
    with open(path, "wb") as f, Ros2Writer(f) as w:
        name = "builtin_interfaces/msg/Duration"
        schema = w.register_msgdef(name, ros2msg_text(name))
        w.write_message("/wait", schema, {"sec": 1, "nanosec": 2}, log_time=10)
    bad = errors(check(path))
    assert len(bad) == 1 and "offered_qos_profiles" in bad[0].text and "/wait" in bad[0].where
    assert bag_cli.main(["check", str(path)]) == 1
    assert "offered_qos_profiles" in capsys.readouterr().out


def test_check_flags_profile_schema_encoding_and_crc(tmp_path):
    path = tmp_path / "bad.mcap"
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start(profile="", library="test")
        sid = w.register_schema("Thing", "jsonschema", b"{}")
        c1 = w.register_channel("/a", "json", sid, {"offered_qos_profiles": "[]"})
        c2 = w.register_channel("/b", "cdr", 0, {"offered_qos_profiles": "- nope"})
        w.add_message(c1, 1, b"{}" * 100, 1)
        w.add_message(c2, 2, b"\x00\x01\x00\x00" + b"x" * 100, 2)
        w.finish()
    texts = " | ".join(str(f) for f in errors(check(path)))
    for fragment in ["profile is ''", "name is not pkg/msg/Type", "encoding 'jsonschema'", "encoding 'json'",
                     "has no schema", "offered_qos_profiles is not a QoS list", "CDR encapsulation"]:
        assert fragment in texts
    data = bytearray(path.read_bytes())
    at = data.index(b"x" * 50)  # inside the (uncompressed) chunk
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    assert any("CRC mismatch" in f.text for f in errors(check(path)))


def test_truncated_file_is_reported_and_recovered_up_to_the_last_whole_chunk(tmp_path, capsys):
    (path,) = _write(tmp_path / "run.mcap", n=400, chunk_bytes=4096)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert any("truncated" in f.text for f in errors(check(cut)))
    info = bag_info(cut)
    assert not info.complete and 0 < info.message_count < 402
    assert replay_cli.main([str(cut)]) == 1
    assert "truncated" in capsys.readouterr().err
    out = tmp_path / "fixed.mcap"
    assert bag_cli.main(["recover", str(cut), "-o", str(out)]) == 3  # lossy, like `mcap recover`
    said = capsys.readouterr().out
    result_count = int(said.split()[1])
    assert result_count == info.message_count
    assert errors(check(out)) == []
    times = [m.log_time for m in iter_messages(out, topics=["/odom"])]
    assert times == [1_000_000_000 + i * 10_000_000 for i in range(len(times))]  # a prefix, no holes
    with pytest.raises(BagError, match="already exists"):
        recover(cut, out)


def test_recover_drops_a_damaged_chunk_and_keeps_the_others(tmp_path):
    (path,) = _write(tmp_path / "run.mcap", n=400, chunk_bytes=4096)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    data = bytearray(path.read_bytes())
    middle = chunks[len(chunks) // 2]
    data[middle.chunk_start_offset + middle.chunk_length - 20] ^= 0xFF  # inside the compressed records
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    result = recover(damaged, tmp_path / "out.mcap")
    assert result.damaged_chunks == 1 and result.chunks == len(chunks) - 1 and result.input_complete
    assert 0 < 402 - result.messages < 402 // 2


@pytest.mark.parametrize("content, fragment", [(None, "no such file"), (b"", "empty"),
                                               (b"PK\x03\x04 zip", "not an MCAP file")])
def test_bad_input_gives_one_clear_line_naming_the_file(tmp_path, capsys, content, fragment):
    path = tmp_path / "x.mcap"
    if content is not None:
        path.write_bytes(content)
    for verb in (["info"], ["check"], ["recover"]):
        argv = [*verb, str(path)] + (["-o", str(tmp_path / "o.mcap")] if verb == ["recover"] else [])
        assert bag_cli.main(argv) == 1
        err = capsys.readouterr().err
        assert str(path) in err and fragment in err and "Traceback" not in err
    assert replay_cli.main([str(path)]) == 1
    assert fragment in capsys.readouterr().err


def test_info_lists_topics_types_and_counts(tmp_path, capsys):
    (path,) = _write(tmp_path / "run.mcap", n=50)
    assert bag_cli.main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Messages:          52" in out
    assert "Topic: /odom | Type: nav_msgs/msg/Odometry | Count: 50" in out
    assert "Duration:          0.490000000s" in out


def test_playback_clock_scales_gaps_by_the_rate():
    clock = PlaybackClock(bag_start_ns=10_000, wall_start_ns=500, rate=2.0)
    assert clock.wall_for(10_000) == 500 and clock.wall_for(12_000) == 1_500
    assert clock.bag_at(clock.wall_for(16_000)) == 16_000
    with pytest.raises(ValueError, match="positive"):
        PlaybackClock(0, 0, rate=0.0)
