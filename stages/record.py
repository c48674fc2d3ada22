"""Stage ``record``: generate a synthetic cohort and write one MCAP file per trial.

The writer takes any trial-like object with ``metadata``, ``glove_calibration``,
``camera_intrinsics``, ``truth`` and ``streams`` (see ``sim.human.SyntheticTrial``) and writes
it in the format of ``stages.recording_format``. Files are written to a temporary name and
renamed, and the same trial gives the same bytes.
"""

from __future__ import annotations

import heapq
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from stages import recording_format as fmt

CHUNK_SIZE = 16 * 1024
"""Small chunks: a truncated file still holds most of its data in intact chunks."""

_PAYLOAD_FIELDS: dict[str, tuple[str, ...]] = {
    "/gaze": ("seq", "gaze_px", "target_px", "obstacle_px"),
    "/imu/joints": ("seq", "angles"),
    "/glove": ("seq", "counts"),
    "/stereo/points": ("seq", "hand", "target", "obstacle"),
    "/sync": ("pulse", "device"),
    "/events": ("event",),
}
_OPTIONAL_NULL = {"obstacle_px", "obstacle"}


def trial_filename(metadata: Mapping[str, Any]) -> str:
    """``S01_T03_obstacle.mcap``: subject, 1-based trial number, condition."""
    return f"{metadata['subject']}_T{int(metadata['trial']):02d}_{metadata['condition']}.mcap"


def _payloads(topic: str, stream: Mapping[str, np.ndarray]) -> list[bytes]:
    """JSON payloads of one stream, one per sample, vectorised through ``tolist``."""
    n = len(stream["log_time_ns"])
    columns = []
    names = []
    for name in _PAYLOAD_FIELDS[topic]:
        if name in stream:
            col = np.asarray(stream[name])
            columns.append(col.tolist())
        elif name in _OPTIONAL_NULL:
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
    return [
        (fmt.METADATA_RECORDING, dict(sorted(meta.items()))),
        (fmt.METADATA_GLOVE, {"json": json.dumps(trial.glove_calibration, sort_keys=True)}),
        (fmt.METADATA_CAMERA, {"json": json.dumps(trial.camera_intrinsics, sort_keys=True)}),
        (fmt.METADATA_TRUTH, {"json": json.dumps(trial.truth, sort_keys=True)}),
    ]


def write_recording(path: Path | str, trial: Any, chunk_size: int = CHUNK_SIZE) -> Path:
    """Write one trial as an MCAP file at ``path`` (atomic: temp name, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")

    streams: list[list[tuple[int, int, int, bytes]]] = []  # (log_time, topic, channel, data)
    with open(tmp, "wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"{fmt.FORMAT_NAME}/{fmt.FORMAT_VERSION}")
        schema_ids = {
            name: writer.register_schema(
                name=name, encoding="jsonschema", data=fmt.schema_bytes(name)
            )
            for name in fmt.SCHEMAS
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
            writer.add_message(
                channel, log_time=t, data=data, publish_time=t, sequence=seq[channel]
            )
        writer.finish()
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class RecordJob:
    """One trial to generate and write (picklable, for process pools)."""

    cohort: Any
    spec: Any
    out_dir: Path


def _run_job(job: RecordJob) -> Path:
    from sim.human import generate_trial

    trial = generate_trial(job.cohort, job.spec)
    return write_recording(job.out_dir / trial_filename(trial.metadata), trial)


def record_cohort(
    cohort: Any,
    out_dir: Path | str,
    map_fn: Callable[[Callable, Sequence], list] | None = None,
) -> list[Path]:
    """Generate every trial of ``cohort`` (a ``sim.human.CohortConfig``) into ``out_dir``.

    Stale ``*.mcap`` files of an earlier cohort are removed first, so the folder holds exactly
    this cohort. Returns the written paths in trial order.
    """
    from sim.human import trial_specs

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = [RecordJob(cohort, spec, out_dir) for spec in trial_specs(cohort)]
    paths = (map_fn or (lambda f, xs: [f(x) for x in xs]))(_run_job, jobs)
    keep = {p.name for p in paths}
    for stale in out_dir.glob("*.mcap"):
        if stale.name not in keep:
            stale.unlink()
    return paths
