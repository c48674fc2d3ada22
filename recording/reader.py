"""The recording reader: MCAP recordings become per-topic pandas DataFrames with validated schema.

``read_recording(path)`` returns a :class:`Recording` (per-topic frames on device clocks,
metadata, ground truth when the file is synthetic) or raises a :class:`RecordingError` subclass
that names the file, the topic and the time. ``ingest_paths`` reads many files, reports each bad
file and goes on with the rest. Raw files are only ever opened for reading.

What is checked, in order: the file's size and MCAP structure, within the limits of
:mod:`recording.limits` (:mod:`recording.mcap_scan`, which streams the file and never holds more
than one chunk of it); the metadata (format and version, the ids against their patterns, the
condition and handedness, the calibrations); per topic the channel (encoding, schema name and
schema text), every payload against its JSON Schema, the timestamps, finiteness and the
physical range of every value, and the message counts and time span.

Payloads are decoded in bulk: a topic's messages are parsed by one ``json.loads`` over a JSON
array of them and checked column by column with numpy (:func:`_bulk_columns`). Anything that
path does not recognise as well-formed goes through the per-message path (``json.loads`` and
the compiled JSON Schema of each message), which names the first bad message; both paths give
the same frames.

A truncated or damaged file (a recording cut off by a crash or a full disk, bytes changed on
disk) is not fatal: the intact chunks before the damage are recovered, and the recording is
flagged ``partial``. Exact duplicate messages (a device that sent a sample twice) are dropped and
counted; a timestamp that goes backwards, or two different samples with one timestamp, are
errors.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import chain
from operator import itemgetter
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from fastjsonschema import JsonSchemaException

try:  # 4x faster than json on arrays of small objects; installed with dvc (dvc-data)
    from orjson import JSONDecodeError as _BulkJSONError
    from orjson import loads as _bulk_loads
except ImportError:  # pragma: no cover
    _bulk_loads, _BulkJSONError = json.loads, ValueError

from recording import vocabulary as fmt
from recording.errors import (
    BadIdError,
    DamagedError,
    EmptyRecordingError,
    LimitError,
    MissingFileError,
    MissingTopicError,
    NonFiniteError,
    NotMcapError,
    RangeError,
    RecordingError,
    SchemaMismatchError,
    TimestampError,
    TruncatedError,
    UnreadableFileError,
)
from recording.limits import (
    LIMITS,
    MAX_IMAGE_PX,
    MAX_LOG_TIME_NS,
    RANGES,
    Limits,
    id_problem,
    image_range,
)
from recording.mcap_scan import MCAP_MAGIC, ChannelRecord, Scan, SchemaRecord, scan
from recording.schemas import canonical_schema_bytes, schema_bytes, validator

__all__ = [
    "MCAP_MAGIC",
    "BadIdError",
    "DamagedError",
    "EmptyRecordingError",
    "IngestResult",
    "LimitError",
    "MissingFileError",
    "MissingTopicError",
    "NonFiniteError",
    "NotMcapError",
    "RangeError",
    "Recording",
    "RecordingError",
    "SchemaMismatchError",
    "TimestampError",
    "TruncatedError",
    "UnreadableFileError",
    "ingest_paths",
    "list_recordings",
    "read_recording",
    "read_truth",
]

BULK_MAX_MESSAGE_BYTES = 512
"""Messages longer than this (the format's own are under 300 bytes) skip the bulk decoder, so
that its Python objects stay small whatever a file holds."""

BULK_BLOCK = 4096
"""Messages decoded per ``json.loads`` call of the bulk decoder."""


@dataclass
class Recording:
    """One trial as read from disk.

    ``frames`` maps each topic to a DataFrame with ``log_time_ns`` (int64, device clock, ns) and
    one column per scalar of the payload (``gaze_u``, ``hand_x``, joint and sensor names...).
    ``partial`` is True when the file was truncated or damaged and only its intact chunks were
    read; ``notes`` lists what was repaired (dropped duplicates, recovered chunks).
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
    def trial_id(self) -> str:
        """The trial id: the file name without ``.mcap``."""
        return self.path.stem

    @property
    def n_messages(self) -> int:
        return sum(len(f) for f in self.frames.values())


# ------------------------------------------------------------------------------- metadata
def _json_meta(path: Path, metadata: dict[str, dict[str, str]], name: str) -> Any:
    if name not in metadata:
        return None
    try:
        text = metadata[name]["json"]
        try:
            return _bulk_loads(text)
        except (_BulkJSONError, ValueError, RecursionError):  # NaN, or not JSON: explain
            return json.loads(text)
    except KeyError:
        raise SchemaMismatchError(path, f"metadata {name!r} has no 'json' key") from None
    except (ValueError, RecursionError) as exc:
        raise SchemaMismatchError(path, f"metadata {name!r} is not valid JSON: {exc}") from None


def _is_number(v: Any) -> bool:
    """A finite JSON number (not a boolean, not an integer too large for a float)."""
    if type(v) is int:
        return -1e300 < v < 1e300
    return type(v) is float and math.isfinite(v)


def _is_array(value: Any, shape: tuple[int, ...]) -> bool:
    """``value`` is nested lists of finite numbers of ``shape``."""
    if not isinstance(value, list) or len(value) != shape[0]:
        return False
    if len(shape) == 1:
        return all(map(_is_number, value))
    return all(_is_array(v, shape[1:]) for v in value)


def _finite_array(path: Path, where: str, value: Any, shape: tuple[int, ...]) -> None:
    if not _is_array(value, shape):
        raise SchemaMismatchError(
            path, f"metadata {where} must be {' x '.join(map(str, shape))} finite numbers"
        )


def _glove_calibration(path: Path, metadata: dict) -> dict:
    cal = _json_meta(path, metadata, fmt.METADATA_GLOVE)
    if cal is None:
        raise SchemaMismatchError(path, f"metadata record {fmt.METADATA_GLOVE!r} missing")
    if not isinstance(cal, dict) or not {"offset", "gain"} <= set(cal):
        raise SchemaMismatchError(path, "metadata glove_calibration needs 'offset' and 'gain'")
    n, k = len(fmt.GLOVE_SENSORS), len(fmt.HAND_DOF)
    _finite_array(path, "glove_calibration.offset", cal["offset"], (n,))
    _finite_array(path, "glove_calibration.gain", cal["gain"], (n, k))
    return cal


def _camera_intrinsics(path: Path, metadata: dict) -> dict:
    cam = _json_meta(path, metadata, fmt.METADATA_CAMERA)
    if cam is None:
        raise SchemaMismatchError(path, f"metadata record {fmt.METADATA_CAMERA!r} missing")
    keys = ("fx", "fy", "cx", "cy", "width", "height")
    if not isinstance(cam, dict) or not set(keys) <= set(cam):
        raise SchemaMismatchError(path, f"metadata camera_intrinsics needs {list(keys)}")
    for key in keys:
        v = cam[key]
        integer = key in ("width", "height")
        good = type(v) is int if integer else _is_number(v)
        if good and integer:
            good = 1 <= v <= MAX_IMAGE_PX
        elif good and key in ("fx", "fy"):
            good = 0 < v <= 1e6
        elif good:
            good = abs(v) <= 1e6
        if not good:
            want = f"an integer 1..{MAX_IMAGE_PX}" if integer else "a finite number"
            raise SchemaMismatchError(
                path, f"metadata camera_intrinsics.{key} = {_show(v)}: want {want}"
            )
    return cam


def _truth(path: Path, metadata: dict) -> dict | None:
    truth = _json_meta(path, metadata, fmt.METADATA_TRUTH)
    if truth is None:
        return None
    try:
        validator("reach_grasp.GroundTruth")(truth)
    except JsonSchemaException as exc:
        raise SchemaMismatchError(path, f"metadata ground_truth: {exc.message}") from None
    return truth


def _recording_metadata(path: Path, metadata: dict[str, dict[str, str]]) -> dict[str, str]:
    """The ``recording`` metadata record, checked: format, ids, condition, extras."""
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
            f"format {rec_meta['format']!r} v{rec_meta['format_version']!r}, expected "
            f"{fmt.FORMAT_NAME!r} v{fmt.FORMAT_VERSION}",
        )
    for kind, key in (("subject", "subject"), ("trial", "trial"), ("trial id", None)):
        problem = id_problem(kind, path.stem if key is None else rec_meta[key])
        if problem:
            where = "the file name" if key is None else f"metadata {key!r}"
            raise BadIdError(path, f"{where}: {problem}")
    if rec_meta["condition"] not in fmt.CONDITIONS:
        raise SchemaMismatchError(
            path, f"unknown condition {rec_meta['condition']!r}; allowed: {list(fmt.CONDITIONS)}"
        )
    if rec_meta["handedness"] not in fmt.HANDEDNESS:
        raise SchemaMismatchError(
            path,
            f"handedness {rec_meta['handedness']!r}; format v{fmt.FORMAT_VERSION} records "
            f"{' or '.join(fmt.HANDEDNESS)}-hand reaches only",
        )
    for key in ("sync_t0_master_s", "sync_period_s"):
        if key in rec_meta:
            try:
                v = float(rec_meta[key])
            except ValueError:
                v = math.nan
            if not math.isfinite(v) or (key == "sync_period_s" and not 0 < v <= 60):
                raise SchemaMismatchError(path, f"metadata {key} = {rec_meta[key]!r}")
    for key, names in fmt.NAME_LISTS.items():
        if key in rec_meta:
            try:
                value = json.loads(rec_meta[key])
            except (ValueError, RecursionError):
                value = None
            if value != list(names):
                raise SchemaMismatchError(
                    path, f"metadata {key} is not the format's order {list(names)}"
                )
    return rec_meta


# ------------------------------------------------------------------------------- payloads
def _log_times(path: Path, topic: str, times: list[int]) -> np.ndarray:
    if max(times) > MAX_LOG_TIME_NS:
        i = next(i for i, t in enumerate(times) if t > MAX_LOG_TIME_NS)
        raise TimestampError(
            path, f"log_time {times[i]} ns of message {i} is over the limit 2**63 - 1", topic
        )
    return np.array(times, dtype=np.int64)


Fields = dict[str, np.ndarray]
"""A topic's payloads by field: ``seq`` (n,), a vector field (n, k) floats (NaN rows where it
was ``null``), ``pulse``, ``device``, ``event`` (n,)."""


def _bulk_fields(topic: str, raw: list[bytes]) -> tuple[Fields, Fields] | None:
    """(fields, nulls) of a device topic decoded in bulk, ``nulls[field]`` (n,) marking the
    ``null`` rows of a nullable field; None unless every payload is a well-formed object of
    the schema's exact shape (then :func:`_each_payload` explains what is wrong).

    Well-formed: a JSON object that starts with ``{`` and ends with ``}``, with exactly the
    topic's fields, an integer ``seq``, vectors of the right length of numbers (integers for
    the glove), and a nullable field ``null`` in every message or in none. Ranges are checked
    later, on the arrays. Numbers parse as ``json.loads`` parses them (orjson: correctly
    rounded floats, and no NaN or Infinity, which leave the payloads to the per-message path
    and its error). The ``{...}`` guard makes one ``loads`` over ``[m1,m2,...]`` give one
    object per message: a message can only merge with its neighbour inside a string or an
    array, and no field of these schemas holds strings, or objects inside arrays.
    """
    if max(map(len, raw)) > BULK_MAX_MESSAGE_BYTES:
        return None
    if not all(b[:1] == b"{" and b[-1:] == b"}" for b in raw):
        return None
    names = fmt.PAYLOAD_FIELDS[topic]
    vectors = fmt.VECTOR_COLUMNS[topic]
    (k,) = {len(v) for v in vectors.values()}  # one vector length per topic
    items = {int} if topic == "/glove" else {int, float}
    seqs, blocks, null_rows = [], [], {name: [] for name in vectors if name in fmt.NULLABLE_FIELDS}
    for start in range(0, len(raw), BULK_BLOCK):
        block = raw[start : start + BULK_BLOCK]
        try:
            objs = _bulk_loads(b"[" + b",".join(block) + b"]")
        except (_BulkJSONError, ValueError, RecursionError):
            return None
        if len(objs) != len(block) or set(map(type, objs)) != {dict}:
            return None
        if set(map(len, objs)) != {len(names)}:
            return None
        try:
            seq = list(map(itemgetter("seq"), objs))
            present = []
            for name in vectors:
                if name in null_rows:
                    col = list(map(itemgetter(name), objs))
                    if col.count(None) not in (0, len(col)):
                        return None  # some null, some not: the per-message path
                    null_rows[name].append(np.full(len(col), col[0] is None))
                    if col[0] is None:
                        continue
                present.append(name)
            rows = list(map(itemgetter(*present), objs))
        except KeyError:
            return None
        if len(present) > 1:
            rows = list(chain.from_iterable(rows))
        if set(map(type, seq)) != {int} or set(map(type, rows)) != {list}:
            return None
        if set(map(len, rows)) != {k} or not set(map(type, chain.from_iterable(rows))) <= items:
            return None
        try:
            seqs.append(np.array(seq, dtype=np.int64))
            flat = np.fromiter(chain.from_iterable(rows), dtype=float, count=len(rows) * k)
        except (OverflowError, ValueError, TypeError):
            return None
        flat = flat.reshape(len(block), len(present) * k)
        blocks.append(
            {
                name: flat[:, present.index(name) * k : (present.index(name) + 1) * k]
                if name in present
                else np.full((len(block), k), math.nan)
                for name in vectors
            }
        )
    fields = {"seq": np.concatenate(seqs)}
    for name in vectors:
        fields[name] = np.concatenate([b[name] for b in blocks])
    nulls = {name: np.concatenate(parts) for name, parts in null_rows.items()}
    return fields, nulls


def _each_payload(path: Path, topic: str, spec: fmt.TopicSpec, times, raw) -> list[dict]:
    """Every payload decoded and validated against its schema, one by one; the first bad one
    raises, naming its time."""
    validate = validator(spec.schema_name)
    out = []
    for i, b in enumerate(raw):
        try:
            p = json.loads(b)
        except (ValueError, RecursionError) as exc:
            raise SchemaMismatchError(path, f"not JSON: {exc}", topic, int(times[i])) from None
        try:
            validate(p)
        except JsonSchemaException as exc:
            raise SchemaMismatchError(path, exc.message, topic, int(times[i])) from None
        out.append(p)
    return out


def _payload_fields(
    path: Path, topic: str, times: np.ndarray, payloads: list[dict]
) -> tuple[Fields, Fields]:
    """(fields, nulls) of validated payloads (the per-message path)."""
    fields: Fields = {}
    nulls: Fields = {}
    vectors = fmt.VECTOR_COLUMNS.get(topic, {})
    for key in fmt.PAYLOAD_FIELDS[topic]:
        values = [p[key] for p in payloads]
        if key in vectors:
            k = len(vectors[key])
            rows = [v if v is not None else [math.nan] * k for v in values]
            try:
                fields[key] = np.asarray(rows, dtype=float).reshape(len(rows), k)
            except OverflowError:  # a JSON integer beyond the range of a float
                i, j = next((i, j) for i, r in enumerate(rows) for j, x in enumerate(r)
                            if abs(x) > 1e308)  # fmt: skip
                raise RangeError(
                    path,
                    f"{vectors[key][j]} = {_show(rows[i][j])} does not fit a 64-bit float",
                    topic,
                    int(times[i]),
                ) from None
            if key in fmt.NULLABLE_FIELDS:
                nulls[key] = np.array([v is None for v in values], dtype=bool)
        else:
            fields[key] = np.asarray(values)
    return fields, nulls


def _check_times(
    path: Path, topic: str, times: np.ndarray, raw: list[bytes], limits: Limits, group=None
) -> np.ndarray:
    """Samples to keep: exact duplicates dropped; bad order or a too long span raises."""
    keep = np.ones(len(times), dtype=bool)
    if group is None:
        groups = [slice(None)]
    else:
        groups = [np.flatnonzero(group == g) for g in np.unique(group)]
    for idx in groups:
        t = times[idx]
        dt = np.diff(t)
        if (dt < 0).any():
            i = int(np.flatnonzero(dt < 0)[0]) + 1
            raise TimestampError(path, "timestamp goes backwards", topic, int(t[i]))
        rows = np.arange(len(times))[idx]
        for i in np.flatnonzero(dt == 0) + 1:
            if raw[rows[i]] == raw[rows[i - 1]]:
                keep[rows[i]] = False
            else:
                raise TimestampError(
                    path, "two different samples share one timestamp", topic, int(t[i])
                )
        if len(t) and t[-1] - t[0] > limits.max_span_s * 1e9:
            raise LimitError(
                path,
                f"messages span {(t[-1] - t[0]) * 1e-9:.1f} s of one clock, over the limit of "
                f"{limits.max_span_s:g} s",
                topic,
                int(t[-1]),
            )
    return keep


def _show(v: Any) -> str:
    try:
        return f"{float(v):.6g}"
    except (OverflowError, ValueError, TypeError):
        text = repr(v)
        return text if len(text) <= 40 else text[:37] + "..."


@functools.lru_cache(maxsize=64)
def _field_ranges(topic: str, width: int, height: int) -> dict[str, tuple]:
    """Per field: (column names, ranges, lo (k,), hi (k,)) of the ranged fields of a topic."""
    out = {}
    for field_name in fmt.PAYLOAD_FIELDS[topic]:
        names = fmt.VECTOR_COLUMNS.get(topic, {}).get(field_name, (field_name,))
        if topic == "/gaze" and field_name != "seq":
            ranges = [image_range(n.rsplit("_", 1)[1], width, height) for n in names]
        elif all(n in RANGES.get(topic, {}) for n in names):
            ranges = [RANGES[topic][n] for n in names]
        else:
            continue
        lo = np.array([r.lo for r in ranges], dtype=float)
        hi = np.array([r.hi for r in ranges], dtype=float)
        out[field_name] = (names, ranges, lo, hi)
    return out


def _first(bad: np.ndarray) -> tuple[int, int]:
    """(row, column) of the first True of a (n,) or (n, k) mask, in time order."""
    i, *j = np.unravel_index(int(np.argmax(bad)), bad.shape)
    return int(i), int(j[0]) if j else 0


def _check_values(
    path: Path, topic: str, times: np.ndarray, fields: Fields, nulls: Fields, camera: dict
) -> None:
    """Finite values (NaN only where the payload was ``null``) inside their physical ranges."""
    vectors = fmt.VECTOR_COLUMNS.get(topic, {})
    for name, arr in fields.items():
        if arr.dtype.kind != "f":
            continue
        bad = ~np.isfinite(arr)
        if name in nulls:
            bad &= ~nulls[name][:, None]  # null (no obstacle) reads as NaN
        if bad.any():
            i, j = _first(bad)
            column = vectors.get(name, (name,))[j]
            raise NonFiniteError(path, f"{column} is {arr[i, j] if arr.ndim == 2 else arr[i]}",
                                 topic, int(times[i]))  # fmt: skip
    for name, (columns, ranges, lo, hi) in _field_ranges(
        topic, camera["width"], camera["height"]
    ).items():
        arr = fields[name]
        if arr.ndim == 1:
            arr = arr[:, None]
        with np.errstate(invalid="ignore"):
            bad = (arr < lo) | (arr > hi)
        if bad.any():
            i, j = _first(bad)
            r = ranges[j]
            unit = f" {r.unit}" if r.unit else ""
            raise RangeError(
                path,
                f"{columns[j]} = {_show(arr[i, j])}{unit} is outside {r.interval()} ({r.why})",
                topic,
                int(times[i]),
            )


def _channel_checks(
    path: Path, topic: str, spec: fmt.TopicSpec, ch: ChannelRecord, schema: SchemaRecord | None
) -> None:
    if ch.message_encoding != "json":
        raise SchemaMismatchError(path, f"encoding {ch.message_encoding!r}, expected json", topic)
    if schema is None or schema.name != spec.schema_name:
        got = None if schema is None else schema.name
        raise SchemaMismatchError(path, f"schema {got!r}, expected {spec.schema_name!r}", topic)
    if schema.encoding != "jsonschema":
        raise SchemaMismatchError(
            path, f"schema encoding {schema.encoding!r}, expected 'jsonschema'", topic
        )
    if schema.data != schema_bytes(spec.schema_name) and (
        canonical_schema_bytes(schema.data) != schema_bytes(spec.schema_name)
    ):
        raise SchemaMismatchError(
            path,
            f"the text of schema {spec.schema_name!r} differs from format "
            f"v{fmt.FORMAT_VERSION}'s (recording.schemas.schema_bytes)",
            topic,
        )


@functools.lru_cache(maxsize=32)
def _column_index(names: tuple[str, ...]) -> pd.Index:
    """The (immutable) column index of a frame, built once per topic."""
    return pd.Index(list(names))


def _frame(topic: str, times: np.ndarray, fields: Fields) -> pd.DataFrame:
    """The topic's DataFrame: ``log_time_ns``, then one column per scalar of the payload."""
    names = ["log_time_ns"]
    arrays = [times]
    vectors = fmt.VECTOR_COLUMNS.get(topic, {})
    for name, arr in fields.items():
        if name in vectors:
            names.extend(vectors[name])
            arrays.extend(arr.T.astype(np.int64) if topic == "/glove" else arr.T)
        else:
            names.append(name)
            arrays.append(arr)
    if all(a.dtype.kind in "if" for a in arrays):
        try:  # skips the per-column checks of the public constructor; same frame
            return pd.DataFrame._from_arrays(
                arrays,
                columns=_column_index(tuple(names)),
                index=pd.RangeIndex(len(times)),
                verify_integrity=False,
            )
        except (AttributeError, TypeError):  # pragma: no cover - another pandas
            pass
    return pd.DataFrame(dict(zip(names, arrays, strict=True)))


def _topic_frame(
    path: Path,
    topic: str,
    spec: fmt.TopicSpec,
    times_list: list[int],
    raw: list[bytes],
    camera: dict,
    notes: list[str],
    limits: Limits,
) -> pd.DataFrame:
    times = _log_times(path, topic, times_list)
    decoded = _bulk_fields(topic, raw) if topic in fmt.VECTOR_COLUMNS else None
    if decoded is None:
        decoded = _payload_fields(path, topic, times, _each_payload(path, topic, spec, times, raw))
    fields, nulls = decoded
    group = fields["device"] if topic == "/sync" else None
    keep = _check_times(path, topic, times, raw, limits, group)
    if not keep.all():
        notes.append(f"{topic}: dropped {int((~keep).sum())} exact duplicate messages")
        times = times[keep]
        fields = {k: v[keep] for k, v in fields.items()}
        nulls = {k: v[keep] for k, v in nulls.items()}
    _check_values(path, topic, times, fields, nulls, camera)
    return _frame(topic, times, fields)


def _channels_by_topic(path: Path, sc: Scan) -> dict[str, int]:
    """The channel of each of the format's topics that has messages (one per topic)."""
    for cid in sc.counts:
        if cid not in sc.channels:
            raise SchemaMismatchError(path, f"message on unknown channel {cid}")
    out: dict[str, int] = {}
    for cid, ch in sorted(sc.channels.items()):
        if ch.topic in fmt.TOPICS and sc.counts.get(cid):
            if ch.topic in out:
                raise SchemaMismatchError(path, "two channels carry this topic", ch.topic)
            out[ch.topic] = cid
    return out


# ------------------------------------------------------------------------------- the reader
def read_recording(path: Path | str, limits: Limits = LIMITS) -> Recording:
    """Read and validate one MCAP recording (see module docstring for what is checked)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(path, "no such file" if not path.exists() else "not a file")
    sc = scan(path, limits)
    notes: list[str] = []
    if sc.damage:
        notes.append(f"{sc.damage}; recovered {sc.n_messages} messages")
    if not sc.n_messages:
        if sc.damage:
            kind, _, what = sc.damage.partition(": ")
            error = DamagedError if kind == "damaged" else TruncatedError
            raise error(path, f"{what}; no intact chunk")
        raise EmptyRecordingError(path, "the file holds no messages")
    rec_meta = _recording_metadata(path, sc.metadata)
    glove = _glove_calibration(path, sc.metadata)
    camera = _camera_intrinsics(path, sc.metadata)
    truth = _truth(path, sc.metadata)

    channel_of = _channels_by_topic(path, sc)
    frames: dict[str, pd.DataFrame] = {}
    for topic, spec in fmt.TOPICS.items():
        cid = channel_of.get(topic)
        if cid is None:
            if spec.required:
                raise MissingTopicError(path, "required topic has no messages", topic)
            continue
        ch = sc.channels[cid]
        _channel_checks(path, topic, spec, ch, sc.schemas.get(ch.schema_id))
        frames[topic] = _topic_frame(
            path, topic, spec, sc.times[cid], sc.payloads[cid], camera, notes, limits
        )
    return Recording(
        path=path,
        metadata=rec_meta,
        glove_calibration=glove,
        camera_intrinsics=camera,
        truth=truth,
        frames=frames,
        partial=sc.damage is not None,
        notes=notes,
    )


def read_truth(path: Path | str) -> dict[str, Any] | None:
    """The generator's ground truth stored in an MCAP file's metadata, or None (no truth, or
    a file whose metadata cannot be read). Reads the metadata records only."""
    path = Path(path)
    try:
        if not path.is_file():
            return None
        return _truth(path, scan(path, messages=False).metadata)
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
