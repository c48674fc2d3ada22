"""Edit MCAP files for tests: a file as parts (schemas, channels, messages, metadata) that can be
changed and written again, and the raw record list for edits below the writer's reach.

Independent of the reader under test: decoding uses the ``mcap`` library.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

from mcap.data_stream import RecordBuilder
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Parts:
    """A recording's content. ``messages``: (channel id, log time, payload) in file order."""

    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, int, str, dict[str, str]]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)

    def channel_of(self, topic: str) -> int:
        return next(cid for cid, ch in self.channels.items() if ch[0] == topic)


def decode(data: bytes) -> Parts:
    """The parts of an intact MCAP file."""
    parts = Parts()
    for rec in StreamReader(io.BytesIO(data), validate_crcs=True).records:
        kind = type(rec).__name__
        if kind == "Schema":
            parts.schemas[rec.id] = (rec.name, rec.encoding, rec.data)
        elif kind == "Channel" and rec.id not in parts.channels:
            parts.channels[rec.id] = (rec.topic, rec.schema_id, rec.message_encoding, rec.metadata)
        elif kind == "Message":
            parts.messages.append((rec.channel_id, rec.log_time, rec.data))
        elif kind == "Metadata" and not any(n == rec.name for n, _ in parts.metadata):
            parts.metadata.append((rec.name, dict(rec.metadata)))
    return parts


def encode(parts: Parts, chunk_size: int = 4096) -> bytes:
    """An MCAP file of ``parts`` (schema and channel ids kept: they are registered in id order,
    with placeholders for gaps)."""
    out = io.BytesIO()
    writer = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile="", library="tests")
    for sid in range(1, max(parts.schemas, default=0) + 1):
        name, enc, data = parts.schemas.get(sid, ("unused", "jsonschema", b"{}"))
        assert writer.register_schema(name=name, encoding=enc, data=data) == sid
    for cid in range(1, max(parts.channels, default=0) + 1):
        topic, sid, enc, meta = parts.channels.get(cid, ("/unused", 0, "json", {}))
        assert writer.register_channel(topic, enc, sid, meta) == cid
    for name, meta in parts.metadata:
        writer.add_metadata(name, meta)
    for i, (cid, t, data) in enumerate(parts.messages):
        writer.add_message(cid, log_time=t, data=data, publish_time=t, sequence=i)
    writer.finish()
    return out.getvalue()


def records(data: bytes) -> list:
    """The top-level records of an intact file (chunks left whole)."""
    return list(StreamReader(io.BytesIO(data), emit_chunks=True).records)


def serialize(recs: list) -> bytes:
    """Magic, the records, magic."""
    builder = RecordBuilder()
    for rec in recs:
        rec.write(builder)
    return MAGIC + builder.end() + MAGIC


def chunks(recs: list) -> list[int]:
    """Indices of the chunk records."""
    return [i for i, r in enumerate(recs) if isinstance(r, Chunk)]
