"""A bounded, streaming scan of an MCAP file: schemas, channels, metadata and message payloads.

The reader's lowest layer. It reads the file record by record (never the whole file at once),
checks every length against :class:`recording.limits.Limits` before reading or decompressing,
validates the CRCs the file carries (chunk contents, data section, summary section) and checks
the message counts against the file's ``Statistics`` record. It raises only
:class:`recording.errors.RecordingError` subclasses: ``NotMcapError`` (no MCAP magic) and
``LimitError`` (a size or count over its limit). A file that ends early or is damaged further on
is not an error here: the scan stops at the first problem, keeps what it read before, and says
what happened in :attr:`Scan.damage` (starting with ``"truncated"`` or ``"damaged"``).

MCAP layout (https://mcap.dev/spec): magic, then records ``opcode (u8), length (u64), body``;
chunks hold compressed runs of schema, channel and message records; the data section ends with a
``DataEnd`` record, then come the summary section, the ``Footer`` and the magic again. All
integers are little-endian; strings are a u32 byte length and UTF-8.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import lz4.frame
import zstandard

from recording.errors import LimitError, NotMcapError, UnreadableFileError
from recording.limits import LIMITS, Limits
from recording.vocabulary import TOPICS

MCAP_MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_METADATA = 0x0C
OP_STATISTICS = 0x0B
OP_DATA_END = 0x0F

_RECORD_NAMES = {
    0x01: "Header",
    0x02: "Footer",
    0x03: "Schema",
    0x04: "Channel",
    0x05: "Message",
    0x06: "Chunk",
    0x07: "MessageIndex",
    0x08: "ChunkIndex",
    0x09: "Attachment",
    0x0A: "AttachmentIndex",
    0x0B: "Statistics",
    0x0C: "Metadata",
    0x0D: "MetadataIndex",
    0x0E: "SummaryOffset",
    0x0F: "DataEnd",
}
_LOADED = {OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA}
_LOADED |= {OP_STATISTICS, OP_DATA_END}

_HEAD = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<BQHIQ")  # opcode, length, channel id, sequence, log time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK = struct.Struct("<QQQI")  # start time, end time, uncompressed size, uncompressed crc
_STATS = struct.Struct("<QHIIIIQQ")
_SKIP_BLOCK = 1 << 20

IN_MEMORY_BYTES = 16 * 1024 * 1024
"""Files up to this size are read with one read call and scanned in memory; larger ones (up to
``Limits.max_file_bytes``) are read record by record."""


class _Damaged(Exception):
    """Internal: the file is damaged from here on (caught in :func:`scan`)."""


class _Truncated(Exception):
    """Internal: the file ends inside a record (caught in :func:`scan`)."""


@dataclass(frozen=True)
class SchemaRecord:
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    topic: str
    schema_id: int
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class Scan:
    """What a scan found. ``times[ch]`` (log times, ns) and ``payloads[ch]`` (bytes) are the
    messages of channel ``ch`` in file order (payloads of topics outside the format are counted
    in ``counts`` but not kept); ``damage`` is None for an intact file."""

    schemas: dict[int, SchemaRecord] = field(default_factory=dict)
    channels: dict[int, ChannelRecord] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    times: dict[int, list[int]] = field(default_factory=dict)
    payloads: dict[int, list[bytes]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    damage: str | None = None

    @property
    def n_messages(self) -> int:
        return sum(self.counts.values())


class _Body:
    """Cursor over one record body; every read is bounds-checked (a short body is damage)."""

    __slots__ = ("buf", "end", "pos", "what")

    def __init__(self, buf: bytes, what: str, pos: int = 0, end: int | None = None):
        self.buf, self.pos, self.what = buf, pos, what
        self.end = len(buf) if end is None else end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise _Damaged(f"{self.what} record is shorter than its fields")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def u16(self) -> int:
        return _U16.unpack(self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack(self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack(self.take(8))[0]

    def string(self) -> str:
        raw = self.take(self.u32())
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise _Damaged(f"{self.what} record holds a string that is not UTF-8") from None

    def string_map(self) -> dict[str, str]:
        size = self.u32()
        stop = self.pos + size
        if stop > self.end:
            raise _Damaged(f"{self.what} record is shorter than its fields")
        out: dict[str, str] = {}
        while self.pos < stop:
            key = self.string()
            out[key] = self.string()
        if self.pos != stop:
            raise _Damaged(f"{self.what} record has a malformed string map")
        return out


class _Scanner:
    """One pass over the records of a file: from memory when the file is small (one read),
    else record by record from the open file."""

    def __init__(self, path: Path, fh: BinaryIO, size: int, limits: Limits, messages: bool) -> None:
        self.path, self.fh, self.size, self.limits = path, fh, size, limits
        self.messages = messages
        self.buf = fh.read() if size <= IN_MEMORY_BYTES else None
        self.out = Scan()
        self.offset = 0  # bytes consumed so far
        self.crc = 0  # streaming: CRC32 of the data section so far (from the magic on)
        self.summary_start: int | None = None  # offset of the summary section, once it starts
        self.summary_crc = 0  # streaming: CRC32 of the summary section so far
        self.total_bytes = 0
        self.stats: tuple[int, dict[int, int]] | None = None
        self.times: dict[int, list[int]] = {}
        self.payloads: dict[int, list[bytes]] = {}
        self.appenders: dict[int, tuple] = {}
        self.dropped: dict[int, int] = {}  # messages counted and let go, per channel

    # ----------------------------------------------------------------------------- reading
    def _read(self, n: int) -> bytes:
        if self.buf is not None:
            data = self.buf[self.offset : self.offset + n]
            if len(data) < n:
                raise _Truncated
            self.offset += n
            return data
        data = self.fh.read(n)
        if len(data) < n:
            raise _Truncated
        self._account(data)
        return data

    def _account(self, data: bytes) -> None:
        self.offset += len(data)
        if self.summary_start is None:
            self.crc = zlib.crc32(data, self.crc)
        else:
            self.summary_crc = zlib.crc32(data, self.summary_crc)

    def _skip(self, n: int) -> None:
        if self.buf is not None:
            if self.offset + n > len(self.buf):
                raise _Truncated
            self.offset += n
            return
        while n > 0:
            block = self.fh.read(min(n, _SKIP_BLOCK))
            if not block:
                raise _Truncated
            self._account(block)
            n -= len(block)

    def _data_crc(self, end: int, streamed: int) -> int:
        """CRC32 of the bytes before offset ``end`` (the data section up to DataEnd);
        ``streamed`` is the running CRC at that offset when streaming."""
        return zlib.crc32(self.buf[:end]) if self.buf is not None else streamed

    def _summary_crc(self) -> int:
        """CRC32 from the start of the summary section up to the current offset."""
        if self.buf is not None:
            return zlib.crc32(self.buf[self.summary_start : self.offset])
        return self.summary_crc

    # ----------------------------------------------------------------------------- records
    def run(self) -> None:
        if self._read_magic() != MCAP_MAGIC:
            raise NotMcapError(self.path, "file does not start with the MCAP magic bytes")
        limits = self.limits
        while True:
            start = self.offset
            crc_before = self.crc
            opcode, length = _HEAD.unpack(self._read(9))
            if length > self.size - self.offset:
                raise _Truncated
            if opcode not in _LOADED:
                self._skip(length)
                continue
            if opcode == OP_CHUNK:
                limit = limits.max_chunk_bytes
            elif opcode == OP_MESSAGE:
                limit = limits.max_message_bytes + 22
            else:
                limit = limits.max_record_bytes
            if length > limit:
                name = _RECORD_NAMES.get(opcode, f"opcode 0x{opcode:02x}")
                raise LimitError(
                    self.path,
                    f"{name} record at byte {start} is {length} bytes, over the limit of {limit}",
                )
            if opcode == OP_FOOTER:
                self._footer(length)
                return
            body = self._read(length)
            if opcode == OP_DATA_END:
                expected = _U32.unpack_from(body)[0] if len(body) >= 4 else 0
                if expected and expected != self._data_crc(start, crc_before):
                    raise _Damaged("data section CRC does not match (bytes changed on disk)")
                self.summary_start = self.offset
            else:
                self._record(opcode, _Body(body, _RECORD_NAMES[opcode]), start)

    def _read_magic(self) -> bytes:
        if self.buf is not None:
            self.offset = 8
            return self.buf[:8]
        magic = self.fh.read(8)
        self._account(magic)
        return magic

    def _footer(self, length: int) -> None:
        """The footer: its summary CRC covers the summary section and the footer's first two
        fields; then the closing magic, and nothing after it."""
        if length < 20:
            raise _Damaged("Footer record is shorter than its fields")
        self._read(16)
        summary_crc = self._summary_crc() if self.summary_start is not None else None
        if self.buf is not None:
            raw = self._read(4)
        else:
            raw = self.fh.read(4)
            if len(raw) < 4:
                raise _Truncated
            self.offset += 4
        expected = _U32.unpack(raw)[0]
        if expected and summary_crc is not None and expected != summary_crc:
            raise _Damaged("summary section CRC does not match (bytes changed on disk)")
        self._skip(length - 20)
        tail = self.fh.read(9) if self.buf is None else self.buf[self.offset : self.offset + 9]
        if tail[:8] != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(tail):
                raise _Truncated
            raise _Damaged("the footer is not followed by the MCAP magic bytes")
        if len(tail) > 8:
            raise _Damaged("bytes follow the closing MCAP magic")

    def check_statistics(self) -> None:
        """The message counts of the file's Statistics record (when it has one) against the
        messages found: a record skipped because its opcode or length was damaged shows here."""
        if self.stats is None:
            return
        total, per_channel = self.stats
        found = self.finish().counts
        if total != sum(found.values()) or any(
            found.get(c, 0) != n for c, n in per_channel.items()
        ):
            raise _Damaged(
                f"the statistics record counts {total} messages, the data section holds "
                f"{sum(found.values())}"
            )

    def _record(self, opcode: int, body: _Body, start: int) -> None:
        if opcode == OP_CHUNK:
            if self.messages:
                self._chunk(body, start)
        elif opcode == OP_MESSAGE:
            if self.messages:
                self._records(_HEAD.pack(OP_MESSAGE, len(body.buf)) + body.buf, start)
        elif opcode == OP_SCHEMA:
            self._schema(body)
        elif opcode == OP_CHANNEL:
            self._channel(body)
        elif opcode == OP_METADATA:
            name = body.string()
            value = body.string_map()
            if name not in self.out.metadata and len(self.out.metadata) >= self.limits.max_records:
                raise LimitError(self.path, f"more than {self.limits.max_records} metadata records")
            self.out.metadata[name] = value
        elif opcode == OP_STATISTICS:
            self._statistics(body)

    def _schema(self, body: _Body) -> None:
        sid = body.u16()
        rec = SchemaRecord(body.string(), body.string(), body.take(body.u32()))
        self._define(self.out.schemas, sid, rec, "schema")

    def _channel(self, body: _Body) -> None:
        cid = body.u16()
        sid = body.u16()
        rec = ChannelRecord(body.string(), sid, body.string(), body.string_map())
        self._define(self.out.channels, cid, rec, "channel")

    def _define(self, table: dict, key: int, rec, what: str) -> None:
        old = table.get(key)
        if old is None:
            if len(table) >= self.limits.max_records:
                raise LimitError(self.path, f"more than {self.limits.max_records} {what}s")
            table[key] = rec
        elif old != rec:
            raise _Damaged(f"{what} {key} is defined twice, differently")

    def _statistics(self, body: _Body) -> None:
        head = body.take(_STATS.size)
        message_count = _STATS.unpack(head)[0]
        per_channel: dict[int, int] = {}
        size = body.u32()
        stop = body.pos + size
        if stop > body.end or size % 10:
            raise _Damaged("Statistics record has a malformed channel count map")
        while body.pos < stop:
            cid = body.u16()
            per_channel[cid] = body.u64()
        self.stats = (message_count, per_channel)

    def _chunk(self, body: _Body, start: int) -> None:
        _, _, size, crc = _CHUNK.unpack(body.take(_CHUNK.size))
        compression = body.string()
        n = body.u64()
        data = body.take(n)
        if size > self.limits.max_chunk_bytes:
            raise LimitError(
                self.path,
                f"chunk at byte {start} decompresses to {size} bytes, over the limit of "
                f"{self.limits.max_chunk_bytes}",
            )
        records = _decompress(compression, data, size, start)
        if crc and zlib.crc32(records) != crc:
            raise _Damaged(f"chunk at byte {start}: CRC does not match its contents")
        self._records(records, start)

    def _records(self, buf: bytes, start: int) -> None:
        """The records of one chunk (or one message outside chunks), all or none."""
        saved = {cid: len(ts) for cid, ts in self.times.items()}
        try:
            n_bytes = self._parse_records(buf, start)
        except _Damaged:
            for cid, ts in self.times.items():
                del ts[saved.get(cid, 0) :], self.payloads[cid][saved.get(cid, 0) :]
            raise
        self.total_bytes += n_bytes
        if self.total_bytes > self.limits.max_total_message_bytes:
            raise LimitError(
                self.path,
                f"message payloads total more than {self.limits.max_total_message_bytes} bytes",
            )
        self._count()

    def _parse_records(self, buf: bytes, start: int) -> int:
        """Schemas, channels and messages of a run of records; the payload bytes kept."""
        end = len(buf)
        q = 0
        message_head = _MSG_HEAD.unpack_from
        head = _HEAD.unpack_from
        appenders = self.appenders
        max_length = self.limits.max_message_bytes + 22
        n_bytes = 0
        while q < end:
            if q + _MSG_HEAD.size <= end:
                opcode, length, cid, _, t = message_head(buf, q)
            elif q + 9 <= end:
                opcode, length = head(buf, q)
            else:
                raise _Damaged(f"chunk at byte {start}: a record header runs past the chunk")
            b = q + 9
            q = b + length
            if q > end:
                raise _Damaged(f"chunk at byte {start}: a record runs past the chunk")
            if opcode == OP_MESSAGE:
                if length < 22:
                    raise _Damaged(f"chunk at byte {start}: a Message record is too short")
                if length > max_length:
                    raise LimitError(
                        self.path,
                        f"a message of {length - 22} bytes, over the limit of "
                        f"{self.limits.max_message_bytes}",
                        self._topic(cid),
                        t if t < 2**63 else None,
                    )
                app = appenders.get(cid)
                if app is None:
                    app = self._appenders(cid)
                app[0](t)
                app[1](buf[b + 22 : q])
                n_bytes += length - 22
            elif opcode == OP_SCHEMA:
                self._schema(_Body(buf, "Schema", b, q))
            elif opcode == OP_CHANNEL:
                self._channel(_Body(buf, "Channel", b, q))
        return n_bytes

    def _appenders(self, cid: int) -> tuple:
        times, payloads = self.times.setdefault(cid, []), self.payloads.setdefault(cid, [])
        self.appenders[cid] = (times.append, payloads.append)
        return self.appenders[cid]

    def _topic(self, cid: int) -> str | None:
        ch = self.out.channels.get(cid)
        return None if ch is None else ch.topic

    def _count(self) -> None:
        """Message counts against their limits; payloads of topics outside the format are
        counted and let go."""
        for cid, ts in self.times.items():
            topic = self._topic(cid)
            limit = self.limits.max_messages.get(topic, self.limits.max_other_messages)
            done = self.dropped.get(cid, 0)
            if done + len(ts) > limit:
                t = ts[limit - done] if 0 <= limit - done < len(ts) else None
                raise LimitError(
                    self.path,
                    f"more than {limit} messages",
                    topic,
                    t if t is not None and t < 2**63 else None,
                )
            if topic is not None and topic not in TOPICS:
                self.dropped[cid] = done + len(ts)
                ts.clear()
                self.payloads[cid].clear()

    def finish(self) -> Scan:
        out = self.out
        for cid, ts in self.times.items():
            n = self.dropped.get(cid, 0) + len(ts)
            if n:
                out.counts[cid] = n
            if ts:
                out.times[cid], out.payloads[cid] = ts, self.payloads[cid]
        return out


def _decompress(compression: str, data: bytes, size: int, start: int) -> bytes:
    """A chunk's records, decompressed into at most ``size`` bytes (the chunk's own claim)."""
    try:
        if compression == "":
            out = data
        elif compression == "zstd":
            declared = zstandard.frame_content_size(data)
            if declared > size:
                raise _Damaged(f"chunk at byte {start}: compressed data claims {declared} bytes")
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size)
        else:
            raise _Damaged(f"chunk at byte {start}: unknown compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError, ValueError, MemoryError) as exc:
        raise _Damaged(f"chunk at byte {start}: cannot decompress ({exc})") from None
    if len(out) != size:
        raise _Damaged(
            f"chunk at byte {start}: decompressed to {len(out)} bytes, its header says {size}"
        )
    return out


def scan(path: Path | str, limits: Limits = LIMITS, *, messages: bool = True) -> Scan:
    """Scan one MCAP file (see the module docstring); ``messages=False`` reads the metadata,
    schemas and channels outside chunks only, without decompressing anything."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > limits.max_file_bytes:
            raise LimitError(
                path,
                f"the file is {size} bytes, over the limit of {limits.max_file_bytes} "
                "(split the session into one file per trial)",
            )
        with open(path, "rb") as fh:
            scanner = _Scanner(path, fh, size, limits, messages)
            try:
                scanner.run()
                if messages:
                    scanner.check_statistics()
            except _Truncated:
                scanner.out.damage = (
                    f"truncated: the file ends inside a record after byte {scanner.offset}"
                )
            except _Damaged as exc:
                scanner.out.damage = f"damaged: {exc}"
            out = scanner.finish()
    except OSError as exc:
        raise UnreadableFileError(path, f"cannot read the file ({exc.strerror or exc})") from None
    return out
