"""The recording reader: MCAP recordings become per-topic pandas DataFrames with validated schema.

``read_recording(path)`` returns a :class:`Recording` (per-topic frames on device clocks,
metadata, ground truth when the file is synthetic) or raises a :class:`RecordingError` subclass
that names the file, the topic and the time. ``ingest_directory`` reads a folder in parallel,
reports each bad file and goes on with the rest. Raw files are only ever opened for reading.

A truncated file (a recording cut off by a crash or a full disk) is not fatal: the intact chunks
are recovered, and the recording is flagged ``partial``. Exact duplicate messages (a device that
sent a sample twice) are dropped and counted; a timestamp that goes backwards, or two different
samples with one timestamp, are errors.
"""

from __future__ import annotations

import io
import json
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from fastjsonschema import JsonSchemaException
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from recording import vocabulary as fmt
from recording.errors import (
    EmptyRecordingError,
    MissingFileError,
    MissingTopicError,
    NonFiniteError,
    NotMcapError,
    RecordingError,
    SchemaMismatchError,
    TimestampError,
    TruncatedError,
)
from recording.schemas import validator

MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Recording:
    """One trial as read from disk.

    ``frames`` maps each topic to a DataFrame with ``log_time_ns`` (int64, device clock, ns) and
    one column per scalar of the payload (``gaze_u``, ``hand_x``, joint and sensor names...).
    ``partial`` is True when the file was truncated and only its intact chunks were read;
    ``notes`` lists what was repaired (dropped duplicates, recovered chunks).
    """

    path: Path
    metadata: dict[str, str]
    glove_calibration: dict | None
    camera_intrinsics: dict | None
    truth: dict | None
    frames: dict[str, pd.DataFrame]
    partial: bool = False
    notes: list[str] = field(default_factory=list)

    @property
    def n_messages(self) -> int:
        return sum(len(f) for f in self.frames.values())


def _read_records(path: Path, data: bytes):
    """All schemas, channels, messages and metadata; ``truncated`` if the stream ends early."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    metadata: dict[str, dict[str, str]] = {}
    truncated = None
    saw_footer = False
    reader = StreamReader(io.BytesIO(data), validate_crcs=True)
    try:
        for record in reader.records:
            if isinstance(record, Message):
                messages.append(record)
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif type(record).__name__ == "Footer":
                saw_footer = True
    except (McapError, struct.error, EOFError, ValueError, IndexError) as exc:
        truncated = f"stream ends early ({type(exc).__name__}: {exc})"
    if truncated is None and not saw_footer:
        truncated = "no footer"
    return schemas, channels, messages, metadata, truncated


def _json_meta(path: Path, metadata: dict[str, dict[str, str]], name: str) -> dict | None:
    if name not in metadata:
        return None
    try:
        return json.loads(metadata[name]["json"])
    except (KeyError, json.JSONDecodeError) as exc:
        raise SchemaMismatchError(path, f"metadata {name!r} is not valid JSON: {exc}") from None


def _frame(path: Path, topic: str, times: np.ndarray, payloads: list[dict]) -> pd.DataFrame:
    """Vectorised payloads -> DataFrame; checks finiteness per column."""
    cols: dict[str, Any] = {"log_time_ns": times}
    first = payloads[0]
    vectors = fmt.VECTOR_COLUMNS.get(topic, {})
    for key in first:
        values = [p[key] for p in payloads]
        if key in vectors:
            names = vectors[key]
            rows = [v if v is not None else [math.nan] * len(names) for v in values]
            arr = np.asarray(rows, dtype=float)
            nullable = key.startswith("obstacle")
            bad = ~np.isfinite(arr)
            if nullable:
                null_rows = np.array([v is None for v in values])
                bad &= ~null_rows[:, None]
            if bad.any():
                i, j = np.argwhere(bad)[0]
                raise NonFiniteError(path, f"{names[j]} is {arr[i, j]}", topic, int(times[i]))
            if topic == "/glove":
                arr = arr.astype(np.int64)
            for j, name in enumerate(names):
                cols[name] = arr[:, j]
        else:
            arr = np.asarray(values)
            if arr.dtype.kind == "f" and not np.isfinite(arr).all():
                i = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise NonFiniteError(path, f"{key} is {arr[i]}", topic, int(times[i]))
            cols[key] = arr
    return pd.DataFrame(cols)


def _check_times(path: Path, topic: str, times: np.ndarray, raw: list[bytes], group=None):
    """Indices of samples to keep: exact duplicates dropped, bad order raises."""
    keep = np.ones(len(times), dtype=bool)
    groups = (
        [np.arange(len(times))]
        if group is None
        else [np.flatnonzero(group == g) for g in np.unique(group)]
    )
    for idx in groups:
        t = times[idx]
        dt = np.diff(t)
        if (dt < 0).any():
            i = int(np.flatnonzero(dt < 0)[0]) + 1
            raise TimestampError(path, "timestamp goes backwards", topic, int(t[i]))
        for i in np.flatnonzero(dt == 0) + 1:
            if raw[idx[i]] == raw[idx[i - 1]]:
                keep[idx[i]] = False
            else:
                raise TimestampError(
                    path, "two different samples share one timestamp", topic, int(t[i])
                )
    return keep


def read_recording(path: Path | str) -> Recording:
    """Read and validate one MCAP recording (see module docstring for what is checked)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, "no such file")
    data = path.read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise NotMcapError(path, "file does not start with the MCAP magic bytes")
    schemas, channels, messages, metadata, truncated = _read_records(path, data)
    notes: list[str] = []
    if truncated:
        notes.append(f"truncated: {truncated}; recovered {len(messages)} messages")
    if not messages:
        if truncated:
            raise TruncatedError(path, f"{truncated}; no intact chunk")
        raise EmptyRecordingError(path, "the file holds no messages")

    rec_meta = metadata.get(fmt.METADATA_RECORDING)
    if rec_meta is None:
        raise SchemaMismatchError(path, f"metadata record {fmt.METADATA_RECORDING!r} missing")
    missing_keys = [k for k in fmt.REQUIRED_RECORDING_KEYS if k not in rec_meta]
    if missing_keys:
        raise SchemaMismatchError(path, f"recording metadata lacks {missing_keys}")
    if rec_meta["format"] != fmt.FORMAT_NAME or rec_meta["format_version"] != str(
        fmt.FORMAT_VERSION
    ):
        raise SchemaMismatchError(
            path,
            f"format {rec_meta['format']!r} v{rec_meta['format_version']}, expected "
            f"{fmt.FORMAT_NAME!r} v{fmt.FORMAT_VERSION}",
        )
    if rec_meta["condition"] not in fmt.CONDITIONS:
        raise SchemaMismatchError(path, f"unknown condition {rec_meta['condition']!r}")

    by_topic: dict[str, list[Message]] = {}
    for msg in messages:
        ch = channels.get(msg.channel_id)
        if ch is None:
            raise SchemaMismatchError(path, f"message on unknown channel {msg.channel_id}")
        by_topic.setdefault(ch.topic, []).append(msg)
    topic_of = {ch.topic: ch for ch in channels.values()}

    frames: dict[str, pd.DataFrame] = {}
    for topic, spec in fmt.TOPICS.items():
        msgs = by_topic.get(topic, [])
        if not msgs:
            if spec.required:
                raise MissingTopicError(path, "required topic has no messages", topic)
            continue
        ch = topic_of[topic]
        schema = schemas.get(ch.schema_id)
        if ch.message_encoding != "json":
            raise SchemaMismatchError(
                path, f"encoding {ch.message_encoding!r}, expected json", topic
            )
        if schema is None or schema.name != spec.schema_name:
            got = None if schema is None else schema.name
            raise SchemaMismatchError(path, f"schema {got!r}, expected {spec.schema_name!r}", topic)
        raw = [m.data for m in msgs]
        times = np.fromiter((m.log_time for m in msgs), dtype=np.int64, count=len(msgs))
        try:
            payloads = [json.loads(b) for b in raw]
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            i = next(i for i, b in enumerate(raw) if not _decodes(b))
            raise SchemaMismatchError(path, f"not JSON: {exc}", topic, int(times[i])) from None
        validate = validator(spec.schema_name)
        for i, p in enumerate(payloads):
            try:
                validate(p)
            except JsonSchemaException as exc:
                raise SchemaMismatchError(path, exc.message, topic, int(times[i])) from None
        group = np.array([p["device"] for p in payloads]) if topic == "/sync" else None
        keep = _check_times(path, topic, times, raw, group)
        if not keep.all():
            notes.append(f"{topic}: dropped {int((~keep).sum())} exact duplicate messages")
            times = times[keep]
            payloads = [p for p, k in zip(payloads, keep, strict=True) if k]
        frames[topic] = _frame(path, topic, times, payloads)

    return Recording(
        path=path,
        metadata=rec_meta,
        glove_calibration=_json_meta(path, metadata, fmt.METADATA_GLOVE),
        camera_intrinsics=_json_meta(path, metadata, fmt.METADATA_CAMERA),
        truth=_json_meta(path, metadata, fmt.METADATA_TRUTH),
        frames=frames,
        partial=truncated is not None,
        notes=notes,
    )


def _decodes(b: bytes) -> bool:
    try:
        json.loads(b)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False
    return True


def read_truth(path: Path) -> dict[str, Any] | None:
    """The generator's ground truth stored in an MCAP file's metadata, or None.

    Reads the metadata records only (through the summary section); falls back to the full,
    validated reader (:func:`read_recording`) for files without a usable summary.
    """
    try:
        with open(path, "rb") as fh:
            for meta in make_reader(fh).iter_metadata():
                if meta.name == fmt.METADATA_TRUTH:
                    return json.loads(meta.metadata["json"])
        return None
    except Exception:  # truncated or summary-less file: use the robust reader
        try:
            return read_recording(path).truth
        except RecordingError:
            return None


@dataclass
class IngestResult:
    """A folder's recordings (in file-name order) and the files that could not be read."""

    recordings: list[Recording]
    errors: list[RecordingError]


def _read_or_error(path: Path) -> Recording | RecordingError:
    try:
        return read_recording(path)
    except RecordingError as exc:
        return exc


def list_recordings(paths: Sequence[Path | str]) -> list[Path]:
    """Expand folders into their ``*.mcap`` files (sorted); files are kept as given."""
    out: list[Path] = []
    for p in map(Path, paths):
        out.extend(sorted(p.glob("*.mcap")) if p.is_dir() else [p])
    return out


def ingest_paths(
    paths: Sequence[Path | str],
    map_fn: Callable[[Callable, Sequence], list] | None = None,
) -> IngestResult:
    """Read many recordings (files or folders), in parallel through ``map_fn`` when given."""
    files = list_recordings(paths)
    results = (map_fn or (lambda f, xs: [f(x) for x in xs]))(_read_or_error, files)
    recs = [r for r in results if isinstance(r, Recording)]
    errs = [r for r in results if isinstance(r, RecordingError)]
    return IngestResult(recs, errs)
