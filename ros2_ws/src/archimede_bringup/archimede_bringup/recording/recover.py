"""`bag recover`: rewrite a damaged or truncated recording as a valid, indexed file.

A recorder killed with SIGKILL (or by power loss) leaves no summary, and the open chunk may be
cut in the middle. The input is read front to back without seeking, every complete chunk is
kept (a chunk whose CRC fails is dropped, the rest still kept), and the output is written with
the same writer as a live recording, so it gets indexes, statistics and rosbag2 metadata again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from archimede_description.bag.writer import McapFile, Topic

from .bagfile import DAMAGED_CHUNK, UNREADABLE, BagError, WholeReads, require_mcap


@dataclass
class RecoverResult:
    messages: int = 0
    chunks: int = 0
    damaged_chunks: int = 0
    orphan_messages: int = 0  # on a channel whose record was lost
    input_complete: bool = False
    stopped_because: str = ""

    @property
    def lossless(self) -> bool:
        return self.input_complete and not self.damaged_chunks and not self.orphan_messages


class _Copier:
    def __init__(self, out: McapFile):
        self.out = out
        self.schemas: dict[int, Schema] = {}
        self.topics: dict[int, str] = {}
        self.result = RecoverResult()

    def record(self, record) -> None:
        if isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channel(record)
        elif isinstance(record, Message):
            topic = self.topics.get(record.channel_id)
            if topic is None:
                self.result.orphan_messages += 1
                return
            self.out.write(topic, record.data, record.log_time, record.publish_time)
            self.result.messages += 1
        elif isinstance(record, Metadata) and record.name != "rosbag2":  # rewritten with true counts
            self.out.add_metadata(record.name, record.metadata)
        elif isinstance(record, Attachment):
            self.out.add_attachment(record.create_time, record.log_time, record.name, record.media_type,
                                    record.data)

    def channel(self, record: Channel) -> None:
        if record.id in self.topics:
            return
        schema = self.schemas.get(record.schema_id)
        self.out.add_topic(Topic(
            name=record.topic,
            type_name=schema.name if schema else "",
            schema_data=schema.data if schema else b"",
            offered_qos_profiles=record.metadata.get("offered_qos_profiles"),
            type_hash=record.metadata.get("topic_type_hash", ""),
            schema_encoding=schema.encoding if schema else "",
        ))
        self.topics[record.id] = record.topic


def recover(source: Path | str, target: Path | str) -> RecoverResult:
    source = require_mcap(source)
    target = Path(target)
    if target.resolve() == source.resolve():
        raise BagError(target, "is the input file; recover writes a new file")
    if target.exists():
        raise BagError(target, "already exists; choose another output name or remove it")
    out = McapFile(target)
    copier = _Copier(out)
    result = copier.result
    try:
        with source.open("rb") as f:
            for record in StreamReader(WholeReads(f), emit_chunks=True).records:
                if isinstance(record, Chunk):
                    try:
                        inner = breakup_chunk(record, validate_crc=True)
                    except DAMAGED_CHUNK:
                        result.damaged_chunks += 1
                        continue
                    result.chunks += 1
                    for r in inner:
                        copier.record(r)
                elif isinstance(record, Footer):
                    result.input_complete = True
                else:
                    copier.record(record)
        result.stopped_because = "end of file"
    except EndOfFile:
        result.stopped_because = "the file ends inside a record (its writer was cut off)"
    except UNREADABLE as exc:
        result.stopped_because = f"unreadable record: {exc}"
    finally:
        out.finish()
    if result.messages == 0 and not copier.topics:
        target.unlink()
        raise BagError(source, f"nothing to recover ({result.stopped_because})")
    return result
