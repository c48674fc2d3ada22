"""``pipeline import``: recordings kept as CSV files (one folder per trial) into the MCAP format.

The layout (``docs/recording-format.md``, section "Your own data as CSV"): one folder per trial,
holding ``recording.json`` (the metadata) and one CSV file per stream, each with its own clock
column:

==================  ===========================================================================
file                columns (header line first; names of :data:`recording.vocabulary`)
==================  ===========================================================================
``gaze.csv``        ``t_ns``, [``seq``], gaze_u, gaze_v, target_u, target_v, obstacle_u,
                    obstacle_v (the obstacle cells empty when there is no obstacle)
``imu.csv``         ``t_ns``, [``seq``], the 10 ``IMU_JOINTS`` (rad)
``glove.csv``       ``t_ns``, [``seq``], the 14 ``GLOVE_SENSORS`` (integer counts 0..4095)
``stereo.csv``      ``t_ns``, [``seq``], hand_x .. hand_z, target_x .. target_z, obstacle_x ..
                    obstacle_z (m, table frame; the obstacle cells empty when there is none)
``sync.csv``        ``t_ns``, ``pulse``, ``device`` (optional file: one row per pulse and device,
                    stamped on that device's clock)
``events.csv``      ``t_ns``, ``event`` (``start_cue``, ``grasped``; master clock)
==================  ===========================================================================

``t_ns`` is an integer (nanoseconds on the device's own clock); ``t_s`` (decimal seconds,
converted exactly) may be given instead. ``seq`` is optional (the row number when absent: then
a dropped sample cannot be told from a gap). Rows are in time order. Numbers are plain decimals
(``-0.25``, ``1.5e-3``); ``nan``, ``inf`` and empty cells are refused except for a whole absent
obstacle. Every problem is reported with the file and the line (the header is line 1), all of a
trial's problems at once; a trial with problems is not written. A written file is read back by
the validating reader (:func:`recording.reader.read_recording`) before it is kept.

``recording.json``: ``subject``, ``trial`` (integer 1..9999), ``condition`` (``free`` /
``obstacle``), ``handedness`` (``right``), ``camera_intrinsics`` (``fx``, ``fy``, ``cx``, ``cy``,
``width``, ``height``), ``glove_calibration`` (``offset``: 14 counts, ``gain``: 14 x 9 counts per
rad) and optionally ``sync_t0_master_s`` and ``sync_period_s`` (pulse k fires at master time
t0 + k * period). The output file is ``<subject>_T<trial>_<condition>.mcap`` in the output folder.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np

from recording import vocabulary as fmt
from recording.errors import RecordingError
from recording.limits import LIMITS, RANGES, id_problem, image_range
from recording.reader import Recording, read_recording
from recording.writer import output_path, write_recording

METADATA_FILE = "recording.json"

STREAM_FILES: dict[str, str] = {
    "gaze.csv": "/gaze",
    "imu.csv": "/imu/joints",
    "glove.csv": "/glove",
    "stereo.csv": "/stereo/points",
    "sync.csv": "/sync",
    "events.csv": "/events",
}
"""The CSV file of each topic in a trial folder."""

MAX_CSV_BYTES = 64 * 1024 * 1024
"""Largest CSV file read (a 10-minute 100 Hz stream is about 10 MB)."""

METADATA_KEYS = {
    "subject": True,
    "trial": True,
    "condition": True,
    "handedness": True,
    "camera_intrinsics": True,
    "glove_calibration": True,
    "sync_t0_master_s": False,
    "sync_period_s": False,
}
"""Keys of ``recording.json``: required (True) or optional."""

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_INTEGER = re.compile(r"\d+")


@dataclass
class ImportReport:
    """What an import did: the files written and every problem (``FILE:LINE: what``)."""

    n_trials: int = 0
    written: list[Path] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.n_trials > 0 and not self.problems


@dataclass
class _Trial:
    """A trial-like object for :func:`recording.writer.write_recording`."""

    metadata: dict[str, Any]
    glove_calibration: dict
    camera_intrinsics: dict
    truth: None
    streams: dict[str, dict[str, np.ndarray]]


class _Problems:
    """Collects problems of one trial folder; each names the file and, when known, the line."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.lines: list[str] = []

    def add(self, name: str, what: str, line: int | None = None) -> None:
        where = f"{self.folder / name}" + ("" if line is None else f":{line}")
        self.lines.append(f"{where}: {what}")


# ---------------------------------------------------------------------------------- metadata
def _metadata(folder: Path, problems: _Problems) -> dict[str, Any] | None:
    path = folder / METADATA_FILE
    if not path.is_file():
        problems.add(METADATA_FILE, "missing (the trial's metadata)")
        return None
    if path.stat().st_size > 1024 * 1024:
        problems.add(METADATA_FILE, "larger than 1 MiB")
        return None
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        problems.add(METADATA_FILE, f"not valid JSON ({exc})")
        return None
    if not isinstance(meta, dict):
        problems.add(METADATA_FILE, "must hold a JSON object")
        return None
    for key in sorted(set(meta) - set(METADATA_KEYS)):
        problems.add(METADATA_FILE, f"unknown key {key!r}; known: {sorted(METADATA_KEYS)}")
    for key, required in METADATA_KEYS.items():
        if required and key not in meta:
            problems.add(METADATA_FILE, f"missing key {key!r}")
    n = len(problems.lines)
    if "subject" in meta and (why := id_problem("subject", meta["subject"])):
        problems.add(METADATA_FILE, why)
    trial = meta.get("trial")
    if "trial" in meta and (type(trial) is not int or id_problem("trial", str(trial))):
        problems.add(METADATA_FILE, f"trial {trial!r} must be an integer 1..9999")
    if "condition" in meta and meta["condition"] not in fmt.CONDITIONS:
        problems.add(METADATA_FILE, f"condition {meta['condition']!r}; allowed: {fmt.CONDITIONS}")
    if "handedness" in meta and meta["handedness"] not in fmt.HANDEDNESS:
        problems.add(METADATA_FILE, f"handedness {meta['handedness']!r}; allowed: {fmt.HANDEDNESS}")
    for key in ("sync_t0_master_s", "sync_period_s"):
        v = meta.get(key, 0.0)
        if type(v) not in (int, float) or not math.isfinite(v):
            problems.add(METADATA_FILE, f"{key} must be a number, got {v!r}")
        elif key == "sync_period_s" and key in meta and not 0 < v <= 60:
            problems.add(METADATA_FILE, f"{key} must be in (0, 60] s, got {v!r}")
    return meta if len(problems.lines) == n else None


# ---------------------------------------------------------------------------------- streams
def _clock_column(header: list[str]) -> str | None:
    return header[0] if header and header[0] in ("t_ns", "t_s") else None


def _time_ns(text: str, unit: str) -> int | None:
    """Exact nanoseconds of a ``t_ns`` integer or a ``t_s`` decimal, or None if malformed."""
    if unit == "t_ns":
        return int(text) if _INTEGER.fullmatch(text) else None
    if not _NUMBER.fullmatch(text):
        return None
    try:
        ns = Decimal(text) * 1_000_000_000
    except InvalidOperation:
        return None
    return int(ns) if ns == ns.to_integral_value() and 0 <= ns < 2**63 else None


def _expected_columns(topic: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(required, optional) columns after the clock column."""
    if topic == "/sync":
        return ("pulse", "device"), ()
    if topic == "/events":
        return ("event",), ()
    return fmt.FRAME_COLUMNS[topic], ("seq",)


def _ranges(topic: str, camera: dict) -> dict[str, Any]:
    if topic == "/gaze":
        return {
            c: image_range(c.rsplit("_", 1)[1], camera["width"], camera["height"])
            for c in fmt.FRAME_COLUMNS[topic]
        }
    return RANGES.get(topic, {})


def _read_stream(
    folder: Path, name: str, topic: str, camera: dict | None, problems: _Problems
) -> dict[str, np.ndarray] | None:
    """One CSV file as a writer stream (``log_time_ns`` and payload fields), or None."""
    path = folder / name
    if path.stat().st_size > MAX_CSV_BYTES:
        problems.add(name, f"larger than {MAX_CSV_BYTES} bytes")
        return None
    n_before = len(problems.lines)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        problems.add(name, f"not UTF-8 text ({exc})")
        return None
    rows = csv.reader(io.StringIO(text, newline=""))
    header = [h.strip() for h in next(rows, [])]
    clock = _clock_column(header)
    if clock is None:
        problems.add(name, "the first column must be the clock, 't_ns' or 't_s'", 1)
        return None
    required, optional = _expected_columns(topic)
    cols = header[1:]
    missing = [c for c in required if c not in cols]
    unknown = [c for c in cols if c not in required and c not in optional]
    if missing or unknown or len(set(cols)) != len(cols):
        problems.add(
            name,
            f"columns {cols}: missing {missing}, unknown {unknown}; expected {clock}, "
            f"{', '.join(optional + required)}",
            1,
        )
        return None
    index = {c: i + 1 for i, c in enumerate(header[1:])}
    ranges = _ranges(topic, camera) if camera is not None else {}
    limit = LIMITS.max_messages[topic]
    times: list[int] = []
    values: dict[str, list] = {c: [] for c in cols}
    obstacle = [c for c in required if c.startswith("obstacle_")]
    for line, row in enumerate(rows, start=2):
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(times) >= limit:
            problems.add(name, f"more than {limit} rows (the format's limit for {topic})", line)
            break
        if len(row) != len(header):
            problems.add(name, f"{len(row)} cells, the header has {len(header)}", line)
            continue
        cells = [c.strip() for c in row]
        t = _time_ns(cells[0], clock)
        if t is None:
            problems.add(name, f"{clock} {cells[0]!r} is not a valid time", line)
            continue
        if times and t < times[-1] and topic != "/sync":  # pulses of all devices interleave
            problems.add(name, f"{clock} goes backwards ({cells[0]})", line)
        times.append(t)
        absent = bool(obstacle) and all(not cells[index[c]] for c in obstacle)
        for c in cols:
            v = _cell(topic, c, cells[index[c]], absent, ranges.get(c))
            if isinstance(v, _Bad):
                problems.add(name, f"column {c}: {v}", line)
                v = math.nan
            values[c].append(v)
        if len(problems.lines) - n_before >= 20:
            problems.add(name, "more problems not shown")
            return None
    if len(problems.lines) > n_before:
        return None
    if not times:
        problems.add(name, "no data rows")
        return None
    return _stream(topic, name, times, values, obstacle, problems)


class _Bad(str):
    """What is wrong with a cell."""


def _cell(topic: str, col: str, text: str, absent: bool, rng) -> Any:
    """The value of one cell, or a :class:`_Bad` saying what is wrong with it."""
    if topic == "/sync" and col == "device":
        return text if text in fmt.DEVICES else _Bad(f"{text!r} is not one of {fmt.DEVICES}")
    if topic == "/events":
        return text if text in fmt.EVENTS else _Bad(f"{text!r} is not one of {fmt.EVENTS}")
    if col.startswith("obstacle_") and absent:
        return math.nan
    if col in ("seq", "pulse") or topic == "/glove":
        if not _INTEGER.fullmatch(text):
            return _Bad(f"{text!r} is not a non-negative integer")
        v: float = int(text)
    else:
        if not text:
            hint = " (leave all obstacle cells empty for no obstacle)" if "obstacle" in col else ""
            return _Bad("empty" + hint)
        if not _NUMBER.fullmatch(text):
            return _Bad(f"{text!r} is not a number")
        v = float(text)
        if not math.isfinite(v):
            return _Bad(f"{text!r} is not finite")
    if rng is not None and not rng.lo <= v <= rng.hi:
        unit = f" {rng.unit}" if rng.unit else ""
        return _Bad(f"{text}{unit} is outside {rng.interval()} ({rng.why})")
    return v


def _stream(topic, name, times, values, obstacle, problems) -> dict[str, np.ndarray] | None:
    n = len(times)
    out: dict[str, np.ndarray] = {"log_time_ns": np.array(times, dtype=np.int64)}
    if topic == "/sync":
        out["pulse"] = np.array(values["pulse"], dtype=np.int64)
        out["device"] = np.array(values["device"])
        order = np.argsort(out["log_time_ns"], kind="stable")  # devices interleave
        return {k: v[order] for k, v in out.items()}
    if topic == "/events":
        out["event"] = np.array(values["event"])
        return out
    out["seq"] = np.array(values.get("seq", range(n)), dtype=np.int64)
    absent = np.isnan(np.array(values[obstacle[0]], dtype=float)) if obstacle else None
    if absent is not None and 0 < absent.sum() < n:
        problems.add(name, "the obstacle is given in some rows only (all rows, or none)")
        return None
    for field_name, cols in fmt.VECTOR_COLUMNS[topic].items():
        if field_name in fmt.NULLABLE_FIELDS and absent is not None and absent.all():
            continue
        dtype = np.int64 if topic == "/glove" else float
        out[field_name] = np.column_stack([np.array(values[c], dtype=dtype) for c in cols])
    return out


# ---------------------------------------------------------------------------------- trials
def _line_of(stream: dict[str, np.ndarray], time_ns: int | None) -> int | None:
    """The CSV line of the first row with this time (rows of a stream are in file order)."""
    if time_ns is None:
        return None
    hits = np.flatnonzero(stream["log_time_ns"] == time_ns)
    return int(hits[0]) + 2 if hits.size else None


def import_trial(folder: Path | str, out_dir: Path | str) -> tuple[Path | None, list[str]]:
    """Convert one trial folder; returns (the file written or None, problems)."""
    folder, out_dir = Path(folder), Path(out_dir)
    problems = _Problems(folder)
    meta = _metadata(folder, problems)
    camera = meta.get("camera_intrinsics") if meta else None
    if not (isinstance(camera, dict) and {"width", "height"} <= set(camera)) or not all(
        type(camera[k]) is int and camera[k] > 0 for k in ("width", "height")
    ):
        camera = None
    streams: dict[str, dict[str, np.ndarray]] = {}
    for name, topic in STREAM_FILES.items():
        if not (folder / name).is_file():
            if fmt.TOPICS[topic].required:
                problems.add(name, "missing")
            continue
        stream = _read_stream(folder, name, topic, camera, problems)
        if stream is not None:
            streams[topic] = stream
    if problems.lines or meta is None:
        return None, problems.lines
    trial = _Trial(
        metadata={
            k: meta[k]
            for k in ("subject", "trial", "condition", "handedness", *_SYNC_KEYS)
            if k in meta
        },
        glove_calibration=meta["glove_calibration"],
        camera_intrinsics=meta["camera_intrinsics"],
        truth=None,
        streams=streams,
    )
    target = output_path(out_dir, trial.metadata)
    with tempfile.TemporaryDirectory(prefix=".import-", dir=out_dir) as tmp_dir:
        tmp = Path(tmp_dir) / target.name  # same file system: the rename is atomic
        try:
            write_recording(tmp, trial)
            read_recording(tmp)
        except RecordingError as exc:
            topic_file = {t: n for n, t in STREAM_FILES.items()}
            name = topic_file.get(exc.topic or "", METADATA_FILE)
            line = _line_of(streams[exc.topic], exc.time_ns) if exc.topic in streams else None
            problems.add(name, f"{exc.kind}: {exc.what}", line)
            return None, problems.lines
        os.replace(tmp, target)
    return target, []


_SYNC_KEYS = ("sync_t0_master_s", "sync_period_s")


def trial_folders(paths: Iterable[Path | str]) -> list[Path]:
    """Trial folders: each path that holds ``recording.json``, else its subfolders that do."""
    out: list[Path] = []
    for p in map(Path, paths):
        if (p / METADATA_FILE).is_file():
            out.append(p)
        elif p.is_dir():
            out.extend(sorted(d for d in p.iterdir() if (d / METADATA_FILE).is_file()))
        else:
            out.append(p)  # reported as missing metadata
    return out


def import_csv_folder(src: Path | str | Sequence[Path | str], out_dir: Path | str) -> ImportReport:
    """Convert every trial folder under ``src`` (a trial folder, a folder of them, or a list)
    into ``out_dir``; a trial with problems is reported and skipped, the others go on. Two
    trials with one output name are both refused."""
    srcs = [src] if isinstance(src, str | Path) else list(src)
    folders = trial_folders(srcs)
    report = ImportReport(n_trials=len(folders))
    seen: dict[str, Path] = {}
    for folder in folders:
        path, problems = import_trial(folder, out_dir)
        report.problems.extend(problems)
        if path is None:
            continue
        if path.name in seen:
            report.problems.append(
                f"{folder}: trial {path.stem} also comes from {seen[path.name]} (subject, trial "
                "and condition must be unique); both refused"
            )
            path.unlink(missing_ok=True)
            report.written = [p for p in report.written if p != path]
            continue
        seen[path.name] = folder
        report.written.append(path)
    if not folders:
        report.problems.append(f"no trial folders (with {METADATA_FILE}) in {srcs}")
    return report


def cmd_import(args: argparse.Namespace) -> int:
    """``pipeline import SRC... --out DIR``: exit 0 when every trial was converted, else 1."""
    report = import_csv_folder(args.src, args.out)
    for line in report.problems:
        print(line)
    print(
        f"import: {len(report.written)} of {report.n_trials} trials written to {args.out}",
        file=sys.stderr,
    )
    return 0 if report.ok else 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pipeline import``."""
    p.add_argument("src", nargs="+", type=Path, help="trial folders, or folders of them")
    p.add_argument(
        "--out", type=Path, required=True, help="output folder (e.g. the params' source.raw)"
    )


# ---------------------------------------------------------------------------------- export
def export_csv(rec: Recording, folder: Path | str) -> Path:
    """Write a recording in the CSV layout (the inverse of :func:`import_trial`): an example of
    the layout from any recording, and the round trip of the tests. Ground truth is left out."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    meta: dict[str, Any] = {
        "subject": rec.metadata["subject"],
        "trial": int(rec.metadata["trial"]),
        "condition": rec.metadata["condition"],
        "handedness": rec.metadata["handedness"],
        "camera_intrinsics": rec.camera_intrinsics,
        "glove_calibration": rec.glove_calibration,
    }
    for key in _SYNC_KEYS:
        if key in rec.metadata:
            meta[key] = float(rec.metadata[key])
    (folder / METADATA_FILE).write_text(json.dumps(meta, indent=2) + "\n")
    for name, topic in STREAM_FILES.items():
        frame = rec.frames.get(topic)
        if frame is None:
            continue
        cols = ["log_time_ns", *(c for c in frame.columns if c != "log_time_ns")]
        header = ["t_ns", *cols[1:]]
        with open(folder / name, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(header)
            for row in frame[cols].itertuples(index=False):
                w.writerow(
                    ["" if isinstance(v, float) and math.isnan(v) else _text(v) for v in row]
                )
    return folder


def _text(v: Any) -> str:
    """A cell: integers as integers, floats with repr (they read back to the same float)."""
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return str(v)
