"""Writing recordings: MCAP files with rosbag2's conventions, crash-bounded, split by size or time.

Used by the recorder (archimede_bringup.recording) and by whatever else writes the stack's
recordings (the re-simulation, the blind drive cases: archimede_fidelity); `library` names the
writer in each file's header.

The raw `mcap` writer is used, not mcap-ros2-support's, because the messages arrive already
serialized (no Python encoding cost) and because only the raw writer lets each channel carry the
`offered_qos_profiles` the ros2 profile requires. Chunks are closed here, not by the library, so
that each closed chunk is also flushed and fsynced: a killed recorder loses at most the open one.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

DEFAULT_CHUNK_BYTES = 256 * 1024
MIN_SPLIT_BYTES = 1024  # rosbag2's MCAP plugin refuses smaller splits too
MESSAGE_RECORD_OVERHEAD = 31  # opcode, length, channel id, sequence, log and publish time
LIBRARY = f"archimede_bringup.recording; {LIBRARY_IDENTIFIER}"  # the recorder's header


def library(writer: str) -> str:
    """The header's library field for a writer of this format other than the recorder."""
    return f"{writer}; {LIBRARY_IDENTIFIER}"
ROSBAG2_METADATA_VERSION = 9  # Jazzy


@dataclass(frozen=True)
class Topic:
    """What a channel needs: its type, the full schema text, and what the publishers offered."""

    name: str
    type_name: str
    schema_data: bytes
    offered_qos_profiles: str | None  # None only when copying a file that lacked it
    type_hash: str = ""
    schema_encoding: str = SchemaEncoding.ROS2


@dataclass(frozen=True)
class SplitPolicy:
    """Start a new file when the current one reaches either bound (None = unbounded)."""

    max_bytes: int | None = None
    max_duration_ns: int | None = None

    def __post_init__(self) -> None:
        if self.max_bytes is not None and self.max_bytes < MIN_SPLIT_BYTES:
            raise ValueError(f"split size {self.max_bytes} B is below the minimum of {MIN_SPLIT_BYTES} B")
        if self.max_duration_ns is not None and self.max_duration_ns <= 0:
            raise ValueError(f"split duration must be positive, got {self.max_duration_ns} ns")

    @property
    def active(self) -> bool:
        return self.max_bytes is not None or self.max_duration_ns is not None

    def due(self, size_bytes: int, duration_ns: int) -> bool:
        return ((self.max_bytes is not None and size_bytes >= self.max_bytes)
                or (self.max_duration_ns is not None and duration_ns >= self.max_duration_ns))


@dataclass
class _TopicCount:
    topic: Topic
    channel_id: int
    count: int = 0


@dataclass
class McapFile:
    """One MCAP file being written; `finish()` adds the rosbag2 metadata record and the summary."""

    path: Path
    chunk_bytes: int = DEFAULT_CHUNK_BYTES
    compression: CompressionType = CompressionType.ZSTD
    library: str = LIBRARY
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    _topics: dict[str, _TopicCount] = field(default_factory=dict)
    _schemas: dict[tuple[str, bytes], int] = field(default_factory=dict)
    _pending_bytes: int = 0

    def __post_init__(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = self.path.open("xb")  # never overwrite a recording
        # The library never closes a chunk itself (huge limit): `_close_chunk` does, and syncs.
        self._writer = Writer(self._stream, chunk_size=2**62, compression=self.compression)
        self._writer.start(profile=Profile.ROS2, library=self.library)
        self._stream.flush()

    def add_topic(self, topic: Topic) -> None:
        if topic.name in self._topics:
            return
        key = (topic.type_name, topic.schema_data)
        if not topic.type_name:
            self._schemas[key] = 0  # a copied channel whose schema was lost: no schema, not a fake one
        elif key not in self._schemas:
            self._schemas[key] = self._writer.register_schema(topic.type_name, topic.schema_encoding,
                                                              topic.schema_data)
        metadata = {}
        if topic.offered_qos_profiles is not None:
            metadata["offered_qos_profiles"] = topic.offered_qos_profiles
        if topic.type_hash:
            metadata["topic_type_hash"] = topic.type_hash
        channel_id = self._writer.register_channel(topic.name, MessageEncoding.CDR, self._schemas[key],
                                                   metadata)
        self._topics[topic.name] = _TopicCount(topic, channel_id)

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(self, topic_name: str, data: bytes, log_time: int, publish_time: int) -> None:
        entry = self._topics[topic_name]
        self._writer.add_message(entry.channel_id, log_time, data, publish_time)
        entry.count += 1
        self.message_count += 1
        self.start_ns = log_time if self.start_ns is None else min(self.start_ns, log_time)
        self.end_ns = log_time if self.end_ns is None else max(self.end_ns, log_time)
        self._pending_bytes += len(data) + MESSAGE_RECORD_OVERHEAD
        if self._pending_bytes >= self.chunk_bytes:
            self.sync()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        self._writer.add_attachment(create_time, log_time, name, media_type, data)

    @property
    def size_bytes(self) -> int:
        """Bytes on disk plus those waiting in the open chunk (uncompressed)."""
        return self._stream.tell() + self._pending_bytes

    def sync(self) -> None:
        """Close the open chunk and push it to the disk, so a crash cannot lose it."""
        if self._pending_bytes == 0:
            return
        self._writer.flush()
        os.fsync(self._stream.fileno())
        self._pending_bytes = 0

    def finish(self) -> None:
        self._writer.add_metadata("rosbag2", {"serialized_metadata": self._rosbag2_metadata()})
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        self._stream.close()
        self._pending_bytes = 0

    def _rosbag2_metadata(self) -> str:
        """rosbag2's BagMetadata, as its MCAP plugin stores it, so `ros2 bag info` has it at hand."""
        start = self.start_ns or 0
        duration = (self.end_ns - start) if self.end_ns is not None else 0
        topics = [{
            "topic_metadata": {
                "name": e.topic.name,
                "type": e.topic.type_name,
                "serialization_format": MessageEncoding.CDR,
                "offered_qos_profiles": e.topic.offered_qos_profiles or "",
                "type_description_hash": e.topic.type_hash,
            },
            "message_count": e.count,
        } for e in self._topics.values()]
        info = {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self.message_count}],
            "custom_data": {},
            "ros_distro": "jazzy",
        }
        return yaml.safe_dump(info, sort_keys=False)


class RecordingWriter:
    """A recording: one file, or numbered files (`<stem>_<i>.mcap`) when a split policy is set.

    Every split file carries every topic seen so far, and every metadata record and attachment
    added so far (`add_metadata`, `add_attachment`: what the recording was made in), so each one
    is readable alone.
    """

    def __init__(self, path: Path | str, split: SplitPolicy = SplitPolicy(),
                 chunk_bytes: int = DEFAULT_CHUNK_BYTES, compression: CompressionType = CompressionType.ZSTD,
                 library: str = LIBRARY):
        self._base = Path(path)
        if self._base.suffix != ".mcap":
            raise ValueError(f"{self._base}: a recording's name must end in .mcap")
        self._split = split
        self._chunk_bytes = chunk_bytes
        self._compression = compression
        self._library = library
        self._topics: dict[str, Topic] = {}
        self._metadata: dict[str, dict[str, str]] = {}
        self._attachments: dict[str, tuple[int, str, bytes]] = {}
        self.files: list[Path] = []
        self.message_count = 0
        self._closed = False
        self._file = self._open_next()

    def _open_next(self) -> McapFile:
        if self._split.active:
            path = self._base.with_name(f"{self._base.stem}_{len(self.files)}.mcap")
        else:
            path = self._base
        self.files.append(path)
        file = McapFile(path, self._chunk_bytes, self._compression, self._library)
        for topic in self._topics.values():
            file.add_topic(topic)
        for name, data in self._metadata.items():
            file.add_metadata(name, data)
        for name, (stamp, media_type, data) in self._attachments.items():
            file.add_attachment(stamp, stamp, name, media_type, data)
        return file

    def add_topic(self, topic: Topic) -> None:
        self._topics.setdefault(topic.name, topic)
        self._file.add_topic(topic)

    def write(self, topic_name: str, data: bytes, log_time: int, publish_time: int | None = None) -> None:
        if topic_name not in self._topics:
            raise KeyError(f"topic {topic_name} was not added to the recording")
        file = self._file
        if file.message_count and self._split.due(file.size_bytes, log_time - (file.start_ns or log_time)):
            file.finish()
            self._file = file = self._open_next()
        file.write(topic_name, data, log_time, log_time if publish_time is None else publish_time)
        self.message_count += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (string keys and values) in this file and every split after it; a
        name given again is not written twice."""
        if name not in self._metadata:
            self._metadata[name] = dict(data)
            self._file.add_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes, stamp: int = 0) -> None:
        """An attachment (a file the recording was made with) in this file and every split after it."""
        if name not in self._attachments:
            self._attachments[name] = (stamp, media_type, bytes(data))
            self._file.add_attachment(stamp, stamp, name, media_type, data)

    def sync(self) -> None:
        self._file.sync()

    def close(self) -> list[Path]:
        if not self._closed:
            self._file.finish()
            self._closed = True
        return list(self.files)
