"""`bag info`: what a recording holds (topics, types, counts, time span), like `ros2 bag info`.

A finished file is described from its summary without reading the messages; an unfinished one
is scanned up to where it breaks, and the report says so.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from .bagfile import UNREADABLE, BagError, WholeReads, is_complete, require_mcap


@dataclass
class TopicInfo:
    name: str
    type_name: str
    message_count: int
    serialization_format: str


@dataclass
class BagInfo:
    path: Path
    size_bytes: int
    profile: str
    library: str
    complete: bool
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    chunk_count: int = 0
    topics: list[TopicInfo] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        return 0.0 if self.start_ns is None or self.end_ns is None else (self.end_ns - self.start_ns) / 1e9


def bag_info(path: Path | str) -> BagInfo:
    path = require_mcap(path)
    size = path.stat().st_size
    try:
        if is_complete(path):
            return _from_summary(path, size)
        return _by_scan(path, size)
    except UNREADABLE as exc:
        raise BagError(path, f"unreadable: {exc}") from None


def _from_summary(path: Path, size: int) -> BagInfo:
    with path.open("rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        return _by_scan(path, size)
    stats = summary.statistics
    topics = [TopicInfo(c.topic, _type_of(summary.schemas.get(c.schema_id)),
                        stats.channel_message_counts.get(c.id, 0), c.message_encoding)
              for c in summary.channels.values()]
    return BagInfo(path, size, header.profile, header.library, True, stats.message_count,
                   stats.message_start_time if stats.message_count else None,
                   stats.message_end_time if stats.message_count else None, stats.chunk_count, topics)


def _by_scan(path: Path, size: int) -> BagInfo:
    info = BagInfo(path, size, "", "", complete=False)
    counts: dict[int, int] = {}
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}

    def visit(record) -> None:
        if isinstance(record, Header):
            info.profile, info.library = record.profile, record.library
        elif isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            info.message_count += 1
            t = record.log_time
            info.start_ns = t if info.start_ns is None else min(info.start_ns, t)
            info.end_ns = t if info.end_ns is None else max(info.end_ns, t)
        elif isinstance(record, Footer):
            info.complete = True

    with path.open("rb") as f:
        try:
            for record in StreamReader(WholeReads(f), emit_chunks=True).records:
                if isinstance(record, Chunk):
                    info.chunk_count += 1
                    for inner in breakup_chunk(record):
                        visit(inner)
                else:
                    visit(record)
        except EndOfFile:
            pass
    info.topics = [TopicInfo(c.topic, _type_of(schemas.get(c.schema_id)), counts.get(c.id, 0),
                             c.message_encoding) for c in channels.values()]
    return info


def _type_of(schema: Schema | None) -> str:
    return schema.name if schema is not None else "(no schema)"


def _stamp(ns: int) -> str:
    when = dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC)
    return f"{when:%b %d %Y %H:%M:%S}.{(ns // 1_000_000) % 1000:03d} UTC ({ns / 1e9:.9f})"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    raise AssertionError("unreachable")


def format_info(info: BagInfo) -> str:
    lines = [
        f"Files:             {info.path.name}",
        f"Bag size:          {_size(info.size_bytes)}",
        "Storage id:        mcap",
        f"Profile:           {info.profile or '(none)'}",
        f"Duration:          {info.duration_s:.9f}s",
    ]
    if info.start_ns is not None and info.end_ns is not None:
        lines += [f"Start:             {_stamp(info.start_ns)}", f"End:               {_stamp(info.end_ns)}"]
    lines += [f"Messages:          {info.message_count}", f"Chunks:            {info.chunk_count}"]
    if not info.complete:
        lines.append("State:             TRUNCATED (no footer; counts are what could be read; "
                     "`archimede bag recover` rewrites it)")
    width = max((len(t.name) for t in info.topics), default=0)
    for i, t in enumerate(sorted(info.topics, key=lambda t: t.name)):
        label = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{label}Topic: {t.name:<{width}} | Type: {t.type_name} | Count: {t.message_count} | "
                     f"Serialization Format: {t.serialization_format}")
    if not info.topics:
        lines.append("Topic information: (none)")
    return "\n".join(lines)
