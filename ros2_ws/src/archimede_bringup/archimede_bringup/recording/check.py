"""`bag check`: does a file follow the MCAP ros2 profile and what rosbag2 needs to play it?

Each finding says what `ros2 bag play` or a decoder would do with the flaw, because "spec
violation" alone does not tell a user whether their recording is usable.
"""

from __future__ import annotations

import re
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, MessageIndex, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding

from archimede_description.bag.qos import QosYamlError, from_yaml

from .bagfile import DAMAGED_CHUNK, MCAP0_MAGIC, UNREADABLE, WholeReads, require_mcap

ERROR, WARNING = "error", "warning"
_RESOURCE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/(msg|srv|action)/[A-Za-z][A-Za-z0-9_]*$")
_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


@dataclass(frozen=True)
class Finding:
    level: str
    where: str
    text: str

    def __str__(self) -> str:
        return f"{self.level}: {self.where}: {self.text}"


class _Checker:
    def __init__(self) -> None:
        self.findings: list[Finding] = []
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.bad_cdr: set[int] = set()
        self.message_count = 0
        self.chunk_count = 0
        self.loose_messages = 0
        self.open_chunk: tuple[int, dict[int, int]] | None = None  # (ordinal, messages per channel)
        self.indexed: dict[int, int] = {}

    def add(self, level: str, where: str, text: str) -> None:
        self.findings.append(Finding(level, where, text))

    def header(self, record: Header) -> None:
        if record.profile != Profile.ROS2:
            self.add(ERROR, "header", f"profile is {record.profile!r}, the ros2 profile requires 'ros2'")

    def schema(self, record: Schema) -> None:
        where = f"schema {record.id} ({record.name})"
        if record.id in self.schemas:
            return
        self.schemas[record.id] = record
        if not _RESOURCE_NAME.match(record.name):
            self.add(ERROR, where, "name is not pkg/msg/Type: ros2 bag play cannot create a publisher for it")
        if record.encoding not in (SchemaEncoding.ROS2, SchemaEncoding.ROS2IDL):
            self.add(ERROR, where, f"encoding {record.encoding!r} is neither ros2msg nor ros2idl")
        if not record.data.strip():
            self.add(ERROR, where, "empty definition: Foxglove and mcap decoders cannot decode its messages")

    def channel(self, record: Channel) -> None:
        if record.id in self.channels:
            return
        self.channels[record.id] = record
        where = f"channel {record.id} ({record.topic})"
        if record.schema_id == 0:
            self.add(ERROR, where, "has no schema: ros2 bag play fails with 'Could not find schema'")
        elif record.schema_id not in self.schemas:
            self.add(ERROR, where, f"refers to schema {record.schema_id}, which comes later or never")
        if record.message_encoding != MessageEncoding.CDR:
            self.add(ERROR, where,
                     f"message encoding {record.message_encoding!r}, the ros2 profile requires cdr")
        qos = record.metadata.get("offered_qos_profiles")
        if qos is None:
            self.add(ERROR, where, "no offered_qos_profiles metadata: rosbag2 replays it with default QoS, "
                                   "so latched topics come back volatile")
        else:
            try:
                from_yaml(qos)
            except QosYamlError as exc:
                self.add(ERROR, where, f"offered_qos_profiles is not a QoS list: {exc}")

    def message(self, record: Message, in_chunk: bool) -> None:
        self.message_count += 1
        if record.channel_id not in self.channels:
            self.add(ERROR, f"message {self.message_count}", f"on unknown channel {record.channel_id}")
            return
        if not in_chunk:
            self.loose_messages += 1
        head = record.data[:4]
        if record.channel_id not in self.bad_cdr and (len(head) < 4 or head[0] != 0 or head[1] > 0x0B):
            self.bad_cdr.add(record.channel_id)
            topic = self.channels[record.channel_id].topic
            self.add(ERROR, f"channel {record.channel_id} ({topic})",
                     f"message data does not start with a CDR encapsulation header (got {head.hex()})")

    def chunk(self, record: Chunk) -> None:
        self.close_chunk()
        self.chunk_count += 1
        per_channel: dict[int, int] = {}
        try:
            inner = breakup_chunk(record, validate_crc=True)
        except DAMAGED_CHUNK as exc:
            what = "CRC mismatch" if isinstance(exc, CRCValidationError) else f"cannot unpack ({exc})"
            self.add(ERROR, f"chunk {self.chunk_count}", f"{what}: its content is damaged")
            return
        for r in inner:
            if isinstance(r, Schema):
                self.schema(r)
            elif isinstance(r, Channel):
                self.channel(r)
            elif isinstance(r, Message):
                self.message(r, in_chunk=True)
                per_channel[r.channel_id] = per_channel.get(r.channel_id, 0) + 1
        self.open_chunk = (self.chunk_count, per_channel)
        self.indexed = {}

    def message_index(self, record: MessageIndex) -> None:
        self.indexed[record.channel_id] = len(record.records)

    def close_chunk(self) -> None:
        if self.open_chunk is None:
            return
        ordinal, per_channel = self.open_chunk
        for channel_id, count in sorted(per_channel.items()):
            if channel_id not in self.indexed:
                self.add(ERROR, f"chunk {ordinal}", f"no message index for channel {channel_id}: "
                                                    "ros2 bag play falls back to file order")
            elif self.indexed[channel_id] != count:
                self.add(ERROR, f"chunk {ordinal}", f"message index for channel {channel_id} lists "
                                                    f"{self.indexed[channel_id]} of {count} messages")
        self.open_chunk = None


def check(path: Path | str) -> list[Finding]:
    """Every problem found, errors and warnings; an empty list means the file is fine."""
    path = require_mcap(path)
    c = _Checker()
    footer = None
    with path.open("rb") as f:
        try:
            for record in StreamReader(WholeReads(f), emit_chunks=True, validate_crcs=True).records:
                if not isinstance(record, MessageIndex):
                    c.close_chunk()
                if isinstance(record, Header):
                    c.header(record)
                elif isinstance(record, Schema):
                    c.schema(record)
                elif isinstance(record, Channel):
                    c.channel(record)
                elif isinstance(record, Message):
                    c.message(record, in_chunk=False)
                elif isinstance(record, Chunk):
                    c.chunk(record)
                elif isinstance(record, MessageIndex):
                    c.message_index(record)
                elif isinstance(record, Footer):
                    footer = record
        except CRCValidationError as exc:
            c.add(ERROR, "data section", f"CRC mismatch: {exc}")
        except EndOfFile:
            c.open_chunk = None  # its message indexes were cut off with the rest, not left out
            c.add(ERROR, "file", f"truncated after {c.chunk_count} chunks and {c.message_count} messages: "
                                 "no footer or summary (writer killed?); `archimede bag recover` rewrites it")
        except UNREADABLE as exc:
            c.add(ERROR, "file", f"unreadable after {c.message_count} messages: {exc}")
    c.close_chunk()
    if c.loose_messages and c.chunk_count:
        c.add(WARNING, "file", f"{c.loose_messages} messages outside chunks are invisible to the chunk index")
    if c.chunk_count == 0 and c.message_count:
        c.add(WARNING, "file", "unchunked, so there are no message indexes: rosbag2 plays it in file order")
    if footer is not None:
        _check_summary(path, footer, c)
    return c.findings


def _check_summary(path: Path, footer: Footer, c: _Checker) -> None:
    if footer.summary_start == 0:
        c.add(ERROR, "summary", "missing: readers must scan the whole file and rosbag2 has no statistics")
        return
    data = path.read_bytes()
    footer_at = len(data) - len(MCAP0_MAGIC) - _FOOTER_BYTES
    if footer.summary_crc != 0:
        actual = zlib.crc32(data[footer.summary_start:footer_at + _FOOTER_BYTES - 4])
        if actual != footer.summary_crc:
            c.add(ERROR, "summary", f"CRC mismatch (footer says {footer.summary_crc:#010x}, "
                                    f"content gives {actual:#010x})")
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except (McapError, ValueError, struct.error) as exc:
        c.add(ERROR, "summary", f"unreadable: {exc}")
        return
    if summary is None:
        c.add(ERROR, "summary", "unreadable")
        return
    if summary.statistics is None:
        c.add(ERROR, "summary", "no statistics record: rosbag2 reads its counts and duration from it")
    elif summary.statistics.message_count != c.message_count:
        c.add(ERROR, "summary", f"statistics count {summary.statistics.message_count} messages, "
                                f"the file holds {c.message_count}")
    if c.chunk_count and len(summary.chunk_indexes) != c.chunk_count:
        c.add(ERROR, "summary", f"{len(summary.chunk_indexes)} chunk indexes for {c.chunk_count} chunks: "
                                "indexed readers miss the others")


def errors(findings: list[Finding]) -> list[Finding]:
    return [f for f in findings if f.level == ERROR]

