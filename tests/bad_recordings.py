"""A catalogue of broken recordings, one maker per kind, and what the reader must say of each.

Every maker writes one file into a folder and returns its path; ``expected`` is the
:class:`recording.errors.RecordingError` subclass that :func:`recording.reader.read_recording`
must raise, or :data:`PARTIAL` for a file whose intact part is recovered (and that
``pipeline check`` reports all the same). The kinds cover issue 15: truncations at five offsets,
zero-length files, random bytes, the magic only, bit flips, each missing topic, non-JSON payloads,
schema violations, NaN and Inf, time going backwards, empty recordings, wrong encodings, absurd
values, oversized messages, too many messages, oversized files, decompression bombs and malformed
ids.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap_edit import chunks, decode, encode, records, serialize
from recording_factory import make_trial

from recording import errors as E
from recording import vocabulary as fmt
from recording.limits import LIMITS
from recording.writer import write_recording

PARTIAL = "partial"


@dataclass(frozen=True)
class Kind:
    make: Callable[[Path], Path]
    expected: type[E.RecordingError] | str


def _good(d: Path, name: str = "S01_T01_obstacle.mcap", trial=None) -> Path:
    return write_recording(d / name, trial or make_trial("obstacle"))


def _bytes(d: Path, data: bytes, name: str = "S01_T01_obstacle.mcap") -> Path:
    p = d / name
    p.write_bytes(data)
    return p


def _with_trial(change: Callable) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        trial = make_trial("obstacle")
        change(trial)
        return _good(d, trial=trial)

    return make


def _with_parts(change: Callable) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        parts = decode(_good(d).read_bytes())
        change(parts)
        return _bytes(d, encode(parts))

    return make


def _payload(topic: str, i: int, edit: Callable[[dict], object]) -> Callable:
    """Change message ``i`` of ``topic``: ``edit`` changes the decoded payload in place or
    returns replacement bytes."""

    def change(parts) -> None:
        cid = parts.channel_of(topic)
        idx = [k for k, m in enumerate(parts.messages) if m[0] == cid][i]
        c, t, data = parts.messages[idx]
        obj = json.loads(data)
        out = edit(obj)
        new = out if isinstance(out, bytes) else json.dumps(obj).encode()
        parts.messages[idx] = (c, t, new)

    return change


def _meta(record: str, key: str, value: str | None) -> Callable:
    def change(parts) -> None:
        for name, meta in parts.metadata:
            if name == record:
                if value is None:
                    meta.pop(key, None)
                else:
                    meta[key] = value

    return change


def _truncate(fraction: float) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        data = _good(d, trial=make_trial("obstacle", duration_s=6.0)).read_bytes()
        return _bytes(d, data[: int(len(data) * fraction)])

    return make


def _flip_in_chunk(which: int) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        recs = records(_good(d, trial=make_trial("obstacle", duration_s=6.0)).read_bytes())
        chunk = recs[chunks(recs)[which]]
        data = bytearray(chunk.data)
        data[len(data) // 2] ^= 0x10
        chunk.data = bytes(data)
        return _bytes(d, serialize(recs))

    return make


def _chunk_claims(size: int) -> Callable[[Path], Path]:
    """The first chunk claims another decompressed size (a bomb's header, or a lie)."""

    def make(d: Path) -> Path:
        recs = records(_good(d).read_bytes())
        recs[chunks(recs)[0]].uncompressed_size = size
        return _bytes(d, serialize(recs))

    return make


def _zstd_bomb(d: Path) -> Path:
    """A chunk whose zstd data expands to 200 MB while the chunk claims 64 KB."""
    import zstandard

    recs = records(_good(d).read_bytes())
    chunk = recs[chunks(recs)[0]]
    out = io.BytesIO()
    with zstandard.ZstdCompressor().stream_writer(out, size=200 << 20, closefd=False) as w:
        for _ in range(200):  # 200 MB of zeros, written 1 MB at a time
            w.write(bytes(1 << 20))
    chunk.data = out.getvalue()
    chunk.uncompressed_size = 65536
    return _bytes(d, serialize(recs))


def _random(d: Path) -> Path:
    return _bytes(d, np.random.default_rng(1).bytes(20_000))


def _sparse_huge(d: Path) -> Path:
    p = _good(d)
    with open(p, "r+b") as fh:  # a sparse file: no disk space, no time
        fh.truncate(LIMITS.max_file_bytes + 1)
    return p


def _drop_topic(topic: str) -> Callable:
    return _with_trial(lambda tr: tr.streams.pop(topic))


def _set(topic: str, field: str, index, value) -> Callable:
    def change(trial) -> None:
        arr = np.asarray(trial.streams[topic][field]).copy()
        if isinstance(value, float):
            arr = arr.astype(float)
        arr[index] = value
        trial.streams[topic][field] = arr

    return _with_trial(change)


def _swap_times(topic: str) -> Callable:
    def change(trial) -> None:
        t = trial.streams[topic]["log_time_ns"]
        t[20], t[21] = t[21], t[20]

    return _with_trial(change)


def _metadata(key: str, value) -> Callable:
    return _with_trial(lambda tr: tr.metadata.__setitem__(key, value))


def _rename(name: str) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        return _good(d).rename(d / name)

    return make


def _giant_message(d: Path) -> Path:
    """A 30 MB glove message."""
    parts = decode(_good(d).read_bytes())
    cid = parts.channel_of("/glove")
    i = next(k for k, m in enumerate(parts.messages) if m[0] == cid)
    c, t, _ = parts.messages[i]
    parts.messages[i] = (c, t, b'{"seq":0,"counts":[' + b"1," * 15_000_000 + b"1]}")
    return _bytes(d, encode(parts, chunk_size=1 << 20))


def _many_events(d: Path) -> Path:
    trial = make_trial("obstacle")
    n = LIMITS.max_messages["/events"] + 1
    t0 = int(trial.streams["/events"]["log_time_ns"][0])
    trial.streams["/events"] = {
        "log_time_ns": t0 + np.arange(n, dtype=np.int64) * 1000,
        "event": np.array(["start_cue"] * n),
    }
    return _good(d, trial=trial)


def _long_span(d: Path) -> Path:
    trial = make_trial("obstacle")
    trial.streams["/events"]["log_time_ns"][1] += int(700e9)
    return _good(d, trial=trial)


def _unknown_channel(parts) -> None:
    _, t, data = parts.messages[5]
    parts.messages[5] = (max(parts.channels) + 7, t, data)


def _schema_text(parts) -> None:
    sid = next(s for s, v in parts.schemas.items() if v[0] == "reach_grasp.Glove")
    name, enc, data = parts.schemas[sid]
    schema = json.loads(data)
    schema["properties"]["counts"]["items"]["maximum"] = 65535
    parts.schemas[sid] = (name, enc, json.dumps(schema).encode())


def _encoding(parts) -> None:
    cid = parts.channel_of("/imu/joints")
    topic, sid, _, meta = parts.channels[cid]
    parts.channels[cid] = (topic, sid, "cdr", meta)


def _schema_name(parts) -> None:
    cid = parts.channel_of("/gaze")
    sid = parts.channels[cid][1]
    _, enc, data = parts.schemas[sid]
    parts.schemas[sid] = ("reach_grasp.Gaze2", enc, data)


def _huge_time(parts) -> None:
    cid = parts.channel_of("/glove")
    idx = [k for k, m in enumerate(parts.messages) if m[0] == cid][-1]
    c, _, data = parts.messages[idx]
    parts.messages[idx] = (c, 2**64 - 1, data)


def _deep(obj) -> bytes:
    return b"[" * 2000 + b"]" * 2000


KINDS: dict[str, Kind] = {
    # file level
    "missing file": Kind(lambda d: d / "S01_T01_obstacle.mcap", E.MissingFileError),
    "zero-length file": Kind(lambda d: _bytes(d, b""), E.NotMcapError),
    "random bytes": Kind(_random, E.NotMcapError),
    "text file": Kind(lambda d: _bytes(d, b"a text file, not a recording\n"), E.NotMcapError),
    "magic only": Kind(lambda d: _bytes(d, b"\x89MCAP0\r\n"), E.TruncatedError),
    "file over the size limit": Kind(_sparse_huge, E.LimitError),
    # truncations and damage: the intact part is recovered and flagged
    **{f"truncated at {f:.0%}": Kind(_truncate(f), PARTIAL) for f in (0.3, 0.5, 0.7, 0.9)},
    "truncated at 5% (no chunk left)": Kind(_truncate(0.05), E.TruncatedError),
    "truncated in the footer": Kind(_truncate(0.9999), PARTIAL),
    "bit flip in the first chunk": Kind(_flip_in_chunk(0), E.DamagedError),
    "bit flip in a middle chunk": Kind(_flip_in_chunk(3), PARTIAL),
    "chunk claims 1 TiB": Kind(_chunk_claims(2**40), E.LimitError),
    "chunk claims a wrong size": Kind(_chunk_claims(100), E.DamagedError),
    "zstd bomb (200 MB in a 64 KB chunk)": Kind(_zstd_bomb, E.DamagedError),
    # structure
    "empty recording": Kind(_with_trial(lambda tr: tr.streams.clear()), E.EmptyRecordingError),
    **{
        f"missing {t}": Kind(_drop_topic(t), E.MissingTopicError)
        for t, s in fmt.TOPICS.items()
        if s.required
    },
    "message on an unknown channel": Kind(_with_parts(_unknown_channel), E.SchemaMismatchError),
    "wrong encoding": Kind(_with_parts(_encoding), E.SchemaMismatchError),
    "wrong schema name": Kind(_with_parts(_schema_name), E.SchemaMismatchError),
    "changed schema text": Kind(_with_parts(_schema_text), E.SchemaMismatchError),
    # payloads
    "non-JSON payload": Kind(
        _with_parts(_payload("/gaze", 3, lambda o: b"{not json")), E.SchemaMismatchError
    ),
    "deeply nested JSON": Kind(_with_parts(_payload("/gaze", 3, _deep)), E.SchemaMismatchError),
    "short vector": Kind(
        _with_trial(
            lambda tr: tr.streams["/stereo/points"].__setitem__(
                "hand", tr.streams["/stereo/points"]["hand"][:, :2]
            )
        ),
        E.SchemaMismatchError,
    ),
    "extra field": Kind(
        _with_parts(_payload("/imu/joints", 2, lambda o: o.__setitem__("x", 1))),
        E.SchemaMismatchError,
    ),
    "string for a number": Kind(
        _with_parts(_payload("/stereo/points", 9, lambda o: o["hand"].__setitem__(0, "0.1"))),
        E.SchemaMismatchError,
    ),
    "boolean for a number": Kind(
        _with_parts(_payload("/gaze", 9, lambda o: o["gaze_px"].__setitem__(0, True))),
        E.SchemaMismatchError,
    ),
    "integer with 4000 digits": Kind(
        _with_parts(
            _payload("/glove", 1, lambda o: f'{{"seq":{"9" * 4000},"counts":[]}}'.encode())
        ),
        E.SchemaMismatchError,
    ),
    "NaN": Kind(_set("/imu/joints", "angles", (5, 3), math.nan), E.NonFiniteError),
    "Inf": Kind(_set("/gaze", "gaze_px", (7, 0), math.inf), E.NonFiniteError),
    "NaN obstacle": Kind(
        _set("/stereo/points", "obstacle", (4, slice(None)), math.nan), E.NonFiniteError
    ),
    "time going backwards": Kind(_swap_times("/glove"), E.TimestampError),
    "two samples at one time": Kind(
        _with_trial(
            lambda tr: tr.streams["/stereo/points"]["log_time_ns"].__setitem__(
                31, tr.streams["/stereo/points"]["log_time_ns"][30]
            )
        ),
        E.TimestampError,
    ),
    "log_time over 2**63": Kind(_with_parts(_huge_time), E.TimestampError),
    "topic spans 700 s": Kind(_long_span, E.LimitError),
    # absurd values and sizes
    "hand 1e12 m away": Kind(_set("/stereo/points", "hand", (10, 0), 1e12), E.RangeError),
    "elbow bent 40 rad": Kind(_set("/imu/joints", "angles", (10, 6), 40.0), E.RangeError),
    "gaze 1e6 px off the image": Kind(_set("/gaze", "gaze_px", (3, 1), 1e6), E.RangeError),
    "glove count 5000": Kind(_set("/glove", "counts", (3, 4), 5000), E.RangeError),
    "negative seq": Kind(
        _with_parts(_payload("/imu/joints", 4, lambda o: o.__setitem__("seq", -3))),
        E.RangeError,
    ),
    "30 MB glove message": Kind(_giant_message, E.LimitError),
    "too many events": Kind(_many_events, E.LimitError),
    # metadata and ids
    "subject ../../x<script>": Kind(
        _with_parts(_meta(fmt.METADATA_RECORDING, "subject", "../../x<script>")), E.BadIdError
    ),
    "trial 0": Kind(_with_parts(_meta(fmt.METADATA_RECORDING, "trial", "0")), E.BadIdError),
    "trial 'three'": Kind(
        _with_parts(_meta(fmt.METADATA_RECORDING, "trial", "three")), E.BadIdError
    ),
    "file name with a space": Kind(_rename("my trial.mcap"), E.BadIdError),
    "file name <b>.mcap": Kind(_rename("<b>.mcap"), E.BadIdError),
    "handedness left": Kind(_metadata("handedness", "left"), E.SchemaMismatchError),
    "condition both": Kind(
        _with_parts(_meta(fmt.METADATA_RECORDING, "condition", "both")), E.SchemaMismatchError
    ),
    "format version 2": Kind(
        _with_parts(_meta(fmt.METADATA_RECORDING, "format_version", "2")),
        E.SchemaMismatchError,
    ),
    "no recording metadata": Kind(_with_parts(lambda p: p.metadata.pop(0)), E.SchemaMismatchError),
    "no glove calibration": Kind(
        _with_parts(_meta(fmt.METADATA_GLOVE, "json", None)), E.SchemaMismatchError
    ),
    "glove gain 14 x 8": Kind(
        _with_trial(lambda tr: tr.glove_calibration.__setitem__("gain", [[1.0] * 8] * 14)),
        E.SchemaMismatchError,
    ),
    "image width -5": Kind(
        _with_trial(lambda tr: tr.camera_intrinsics.__setitem__("width", -5)),
        E.SchemaMismatchError,
    ),
    "ground truth not an object": Kind(
        _with_parts(_meta(fmt.METADATA_TRUTH, "json", "[1, 2]")), E.SchemaMismatchError
    ),
    "ground truth clocks of the wrong type": Kind(
        _with_trial(lambda tr: tr.truth.__setitem__("clocks", {"gaze": "fast"})),
        E.SchemaMismatchError,
    ),
    "joint names in another order": Kind(
        _metadata("joint_names", list(reversed(fmt.IMU_JOINTS))), E.SchemaMismatchError
    ),
}
"""Every kind of broken recording the tests try (issue 15)."""


def make_all(root: Path) -> dict[str, tuple[Path, type[E.RecordingError] | str]]:
    """Each kind in its own folder under ``root``: kind -> (path, expected)."""
    out = {}
    for i, (kind, k) in enumerate(KINDS.items()):
        d = root / f"k{i:02d}"
        d.mkdir(parents=True, exist_ok=True)
        out[kind] = (k.make(d), k.expected)
    return out


def sparse_ok() -> bool:
    """Sparse files work here (the file-size kind needs one)."""
    return os.name == "posix"
