"""The recording writer: one trial -> one MCAP file in the recording format.

It takes any trial-like object with ``metadata``, ``glove_calibration``, ``camera_intrinsics``,
``truth`` (None for a real recording) and ``streams`` (see ``sim.human.SyntheticTrial``):
``streams`` maps each topic to arrays with ``log_time_ns`` (device clock, ns) and the payload
fields of :data:`recording.vocabulary.PAYLOAD_FIELDS`. Files are written atomically (temporary
name, then rename), and the same trial gives the same bytes.
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from artifacts import atomic_path
from recording import vocabulary as fmt
from recording.limits import id_problem
from recording.schemas import SCHEMAS, schema_bytes

CHUNK_SIZE = 16 * 1024
"""Small chunks: a truncated file still holds most of its data in intact chunks."""


def trial_filename(metadata: Mapping[str, Any]) -> str:
    """``S01_T03_obstacle.mcap``: subject, 1-based trial number, condition.

    The ids are checked against their patterns (:mod:`recording.limits`) first, so that no
    metadata can make a name with a path separator, ``..`` or markup in it (ValueError)."""
    subject, condition = metadata["subject"], metadata["condition"]
    trial = metadata["trial"]
    problem = id_problem("subject", subject) or id_problem("trial", str(trial))
    if problem is None and (type(trial) is not int and not isinstance(trial, str)):
        problem = f"trial {trial!r} is not an integer"
    if problem is None and condition not in fmt.CONDITIONS:
        problem = f"condition {condition!r} is not one of {list(fmt.CONDITIONS)}"
    if problem:
        raise ValueError(f"cannot name a recording file: {problem}")
    name = f"{subject}_T{int(trial):02d}_{condition}.mcap"
    assert id_problem("trial id", name[: -len(".mcap")]) is None
    return name


def output_path(out_dir: Path | str, metadata: Mapping[str, Any]) -> Path:
    """``out_dir / trial_filename(metadata)`` (``out_dir`` created), checked to lie in
    ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / trial_filename(metadata)
    if path.resolve().parent != out_dir.resolve():
        raise ValueError(f"{path} lies outside {out_dir}")
    return path


def _payloads(topic: str, stream: Mapping[str, np.ndarray]) -> list[bytes]:
    """JSON payloads of one stream, one per sample, vectorised through ``tolist``."""
    n = len(stream["log_time_ns"])
    columns = []
    names = []
    for name in fmt.PAYLOAD_FIELDS[topic]:
        if name in stream:
            columns.append(np.asarray(stream[name]).tolist())
        elif name in fmt.NULLABLE_FIELDS:
            columns.append([None] * n)
        else:
            raise KeyError(f"stream {topic} lacks field {name!r}")
        names.append(name)
    dumps = json.JSONEncoder(separators=(",", ":"), allow_nan=True).encode
    return [
        dumps(dict(zip(names, row, strict=True))).encode() for row in zip(*columns, strict=True)
    ]


def _metadata_records(trial: Any) -> list[tuple[str, dict[str, str]]]:
    meta = {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in trial.metadata.items()}
    meta["format"] = fmt.FORMAT_NAME
    meta["format_version"] = str(fmt.FORMAT_VERSION)
    records = [
        (fmt.METADATA_RECORDING, dict(sorted(meta.items()))),
        (fmt.METADATA_GLOVE, {"json": json.dumps(trial.glove_calibration, sort_keys=True)}),
        (fmt.METADATA_CAMERA, {"json": json.dumps(trial.camera_intrinsics, sort_keys=True)}),
    ]
    if trial.truth is not None:  # only synthetic recordings know their ground truth
        records.append((fmt.METADATA_TRUTH, {"json": json.dumps(trial.truth, sort_keys=True)}))
    return records


def _write(fh: Any, trial: Any, chunk_size: int) -> None:
    streams: list[list[tuple[int, int, int, bytes]]] = []  # (log_time, topic, channel, data)
    writer = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile="", library=f"{fmt.FORMAT_NAME}/{fmt.FORMAT_VERSION}")
    schema_ids = {
        name: writer.register_schema(name=name, encoding="jsonschema", data=schema_bytes(name))
        for name in SCHEMAS
    }
    for order, (topic, spec) in enumerate(fmt.TOPICS.items()):
        if topic not in trial.streams:
            continue
        stream = trial.streams[topic]
        channel = writer.register_channel(
            topic=topic,
            message_encoding="json",
            schema_id=schema_ids[spec.schema_name],
            metadata={"device": spec.device},
        )
        times = np.asarray(stream["log_time_ns"], dtype=np.int64)
        payloads = _payloads(topic, stream)
        streams.append(
            [(t, order, channel, d) for t, d in zip(times.tolist(), payloads, strict=True)]
        )
    # Metadata first: a file truncated later still says whose trial it is.
    for name, data in _metadata_records(trial):
        writer.add_metadata(name, data)
    # A time-ordered merge that keeps each device's own emission order.
    seq: dict[int, int] = {}
    for t, _, channel, data in heapq.merge(*streams, key=lambda r: (r[0], r[1])):
        seq[channel] = seq.get(channel, 0) + 1
        writer.add_message(channel, log_time=t, data=data, publish_time=t, sequence=seq[channel])
    writer.finish()


def write_recording(path: Path | str, trial: Any, chunk_size: int = CHUNK_SIZE) -> Path:
    """Write one trial as an MCAP file at ``path`` (atomic: temporary name, then rename)."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        _write(fh, trial, chunk_size)
    return path
