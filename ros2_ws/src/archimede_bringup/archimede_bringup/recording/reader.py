"""Reading recordings back for replay: topics with their recorded QoS, messages in log-time order.

Replay needs the file's indexes to read in time order without loading everything, so a file
that was never finished is refused with a pointer to `bag recover` rather than half-played.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from archimede_description.bag.qos import Qos, QosYamlError, from_yaml

from .bagfile import UNREADABLE, BagError, require_complete


@dataclass(frozen=True)
class RecordedTopic:
    name: str
    type_name: str
    offers: tuple[Qos, ...]
    message_count: int


@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    log_time: int
    data: bytes


def read_topics(path: Path | str) -> dict[str, RecordedTopic]:
    path = require_complete(path)
    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except (*UNREADABLE, OSError) as exc:
        raise BagError(path, f"unreadable summary: {exc}") from None
    if summary is None:
        raise BagError(path, "has no summary section; `archimede bag recover` rewrites it with one")
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    topics = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if schema is None:
            raise BagError(path, f"topic {channel.topic} has no schema, so its type is unknown")
        try:
            offers = tuple(from_yaml(channel.metadata.get("offered_qos_profiles", "")))
        except QosYamlError as exc:
            raise BagError(path, f"topic {channel.topic}: bad offered_qos_profiles: {exc}") from None
        topics[channel.topic] = RecordedTopic(channel.topic, schema.name, offers, counts.get(channel.id, 0))
    return topics


def iter_messages(path: Path | str, topics: Iterable[str] | None = None,
                  start_ns: int | None = None) -> Iterator[RecordedMessage]:
    """Messages in log-time order, from `start_ns` on (inclusive), on the given topics (None = all)."""
    path = require_complete(path)
    wanted = None if topics is None else list(topics)
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            for _schema, channel, message in reader.iter_messages(topics=wanted, start_time=start_ns,
                                                                  log_time_order=True):
                yield RecordedMessage(channel.topic, message.log_time, message.data)
    except UNREADABLE as exc:
        raise BagError(path, f"unreadable at some message: {exc}") from None


def read_recording_topics(paths: list[Path]) -> dict[str, RecordedTopic]:
    """The topics of a recording split over several files; a topic must keep its type in all."""
    merged: dict[str, RecordedTopic] = {}
    for path in paths:
        for name, topic in read_topics(path).items():
            known = merged.get(name)
            if known is None:
                merged[name] = topic
            elif known.type_name != topic.type_name:
                raise BagError(path, f"topic {name} is {topic.type_name} here but {known.type_name} before")
            else:
                merged[name] = RecordedTopic(name, known.type_name, known.offers,
                                             known.message_count + topic.message_count)
    return merged


def iter_recording(paths: list[Path], topics: Iterable[str] | None = None,
                   start_ns: int | None = None) -> Iterator[RecordedMessage]:
    """Messages of a recording split over several files, in log-time order across all of them."""
    wanted = None if topics is None else list(topics)
    return heapq.merge(*(iter_messages(p, wanted, start_ns) for p in paths), key=lambda m: m.log_time)


def recording_time_range(paths: list[Path]) -> tuple[int, int]:
    spans = [time_range(p) for p in paths]
    return min(a for a, _ in spans), max(b for _, b in spans)


def time_range(path: Path | str) -> tuple[int, int]:
    """(first, last) log time in the file, from its statistics."""
    path = require_complete(path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None or summary.statistics is None or summary.statistics.message_count == 0:
        raise BagError(path, "holds no messages")
    return summary.statistics.message_start_time, summary.statistics.message_end_time


@dataclass(frozen=True)
class PlaybackClock:
    """Recorded time <-> wall time for a replay started at `wall_start_ns`, running at `rate`."""

    bag_start_ns: int
    wall_start_ns: int
    rate: float = 1.0

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ValueError(f"rate must be positive, got {self.rate}")

    def wall_for(self, bag_ns: int) -> int:
        return self.wall_start_ns + round((bag_ns - self.bag_start_ns) / self.rate)

    def bag_at(self, wall_ns: int) -> int:
        return self.bag_start_ns + round((wall_ns - self.wall_start_ns) * self.rate)
