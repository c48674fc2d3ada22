"""Ingest: good recordings read back exactly; every kind of bad input gets its typed error."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recording_factory import make_trial

from recording import reader as ingest
from recording.writer import write_recording


def _write(tmp_path: Path, trial=None, name: str = "t.mcap") -> Path:
    return write_recording(tmp_path / name, trial or make_trial("obstacle"))


def test_roundtrip_every_topic(tmp_path):
    trial = make_trial("obstacle", duration_s=2.0)
    rec = ingest.read_recording(_write(tmp_path, trial))
    assert not rec.partial and rec.notes == []
    for topic, stream in trial.streams.items():
        frame = rec.frames[topic]
        np.testing.assert_array_equal(frame["log_time_ns"], stream["log_time_ns"])
    np.testing.assert_allclose(
        rec.frames["/stereo/points"][["hand_x", "hand_y", "hand_z"]],
        trial.streams["/stereo/points"]["hand"],
    )
    np.testing.assert_array_equal(
        rec.frames["/glove"].iloc[:, 2:].to_numpy(), trial.streams["/glove"]["counts"]
    )
    assert rec.metadata["subject"] == "S01" and rec.metadata["condition"] == "obstacle"
    assert rec.truth == trial.truth
    assert rec.camera_intrinsics["width"] == 640


def test_free_trial_has_nan_obstacle(tmp_path):
    rec = ingest.read_recording(_write(tmp_path, make_trial("free")))
    assert rec.frames["/gaze"]["obstacle_u"].isna().all()
    assert rec.frames["/gaze"]["target_u"].notna().all()


def test_same_trial_same_bytes(tmp_path):
    a = _write(tmp_path, make_trial(seed=3), "a.mcap").read_bytes()
    b = _write(tmp_path, make_trial(seed=3), "b.mcap").read_bytes()
    assert a == b


def test_exact_duplicates_are_dropped_and_noted(tmp_path):
    trial = make_trial()
    s = trial.streams["/imu/joints"]
    idx = np.insert(np.arange(len(s["seq"])), 10, 9)
    trial.streams["/imu/joints"] = {k: np.asarray(v)[idx] for k, v in s.items()}
    rec = ingest.read_recording(_write(tmp_path, trial))
    assert len(rec.frames["/imu/joints"]) == len(s["seq"])
    assert any("duplicate" in n for n in rec.notes)


# --- bad input: each case through read_recording and through `pipeline check` ----------------


def _truncate(path: Path) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])
    return path


def _bad_missing(tmp_path):
    return tmp_path / "nope.mcap"


def _bad_not_mcap(tmp_path):
    p = tmp_path / "notes.mcap"
    p.write_text("this is a text file, not a recording\n")
    return p


def _bad_missing_topic(tmp_path):
    trial = make_trial()
    del trial.streams["/glove"]
    return _write(tmp_path, trial)


def _bad_schema(tmp_path):
    trial = make_trial()
    trial.streams["/stereo/points"]["hand"] = trial.streams["/stereo/points"]["hand"][:, :2]
    return _write(tmp_path, trial)


def _bad_nan(tmp_path):
    trial = make_trial()
    trial.streams["/imu/joints"]["angles"][5, 3] = math.nan
    return _write(tmp_path, trial)


def _bad_inf(tmp_path):
    trial = make_trial()
    trial.streams["/gaze"]["gaze_px"][7, 0] = math.inf
    return _write(tmp_path, trial)


def _bad_backwards(tmp_path):
    trial = make_trial()
    t = trial.streams["/glove"]["log_time_ns"]
    t[20], t[21] = t[21], t[20]
    return _write(tmp_path, trial)


def _bad_dup_time(tmp_path):
    trial = make_trial()
    t = trial.streams["/stereo/points"]["log_time_ns"]
    t[31] = t[30]
    return _write(tmp_path, trial)


def _bad_empty(tmp_path):
    trial = make_trial()
    trial.streams = {}
    return _write(tmp_path, trial)


BAD_CASES = {
    "missing file": (_bad_missing, ingest.MissingFileError, None),
    "not mcap": (_bad_not_mcap, ingest.NotMcapError, None),
    "missing topic": (_bad_missing_topic, ingest.MissingTopicError, "/glove"),
    "schema mismatch": (_bad_schema, ingest.SchemaMismatchError, "/stereo/points"),
    "nan": (_bad_nan, ingest.NonFiniteError, "/imu/joints"),
    "inf": (_bad_inf, ingest.NonFiniteError, "/gaze"),
    "non-monotonic": (_bad_backwards, ingest.TimestampError, "/glove"),
    "duplicate timestamp": (_bad_dup_time, ingest.TimestampError, "/stereo/points"),
    "empty": (_bad_empty, ingest.EmptyRecordingError, None),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input_typed_error(tmp_path, case):
    make, error, topic = BAD_CASES[case]
    path = make(tmp_path)
    before = path.read_bytes() if path.exists() else None
    with pytest.raises(error) as info:
        ingest.read_recording(path)
    exc = info.value
    assert exc.path == path and str(path) in str(exc)
    assert exc.topic == topic
    if topic is not None and case not in ("missing topic",):
        assert exc.time_ns is not None and "t=" in str(exc)
    if before is not None:
        assert path.read_bytes() == before, "raw files are never modified"


def test_truncated_file_recovers_intact_chunks(tmp_path):
    full = ingest.read_recording(_write(tmp_path, make_trial(duration_s=6.0)))
    path = _truncate(_write(tmp_path, make_trial(duration_s=6.0), "cut.mcap"))
    rec = ingest.read_recording(path)
    assert rec.partial
    assert 0 < rec.n_messages < full.n_messages
    assert rec.metadata["subject"] == "S01"
    # every recovered sample is identical to the full file's
    n = len(rec.frames["/stereo/points"])
    assert n > 0
    np.testing.assert_array_equal(
        rec.frames["/stereo/points"].to_numpy(), full.frames["/stereo/points"].iloc[:n].to_numpy()
    )


def test_directory_skips_bad_files_and_goes_on(tmp_path):
    for i in range(3):
        _write(tmp_path, make_trial(seed=i), f"good{i}.mcap")
    _bad_nan(tmp_path).rename(tmp_path / "bad.mcap")
    res = ingest.ingest_paths([tmp_path])
    assert len(res.recordings) == 3
    assert [e.path.name for e in res.errors] == ["bad.mcap"]
    assert isinstance(res.errors[0], ingest.NonFiniteError)


def test_errors_survive_pickling():
    import pickle

    exc = ingest.TimestampError(Path("a.mcap"), "goes backwards", "/glove", 123)
    back = pickle.loads(pickle.dumps(exc))
    assert str(back) == str(exc) and back.topic == "/glove"


# --- `pipeline check` ----------------------------------------------------------------------


def _check(*paths) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", "check", *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_check_good_files_exit_zero(tmp_path):
    _write(tmp_path, make_trial(seed=1), "a.mcap")
    _write(tmp_path, make_trial("obstacle", seed=2), "b.mcap")
    out = _check(tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout == ""
    assert "2 of 2" in out.stderr


def test_check_reports_every_bad_case_one_line_each(tmp_path):
    paths = []
    for i, (make, _, _) in enumerate(BAD_CASES.values()):
        d = tmp_path / f"c{i}"
        d.mkdir()
        paths.append(make(d))
    paths.append(_truncate(_write(tmp_path, make_trial(duration_s=6.0), "cut.mcap")))
    good = _write(tmp_path, make_trial(), "good.mcap")
    out = _check(*paths, good)
    assert out.returncode == 1
    assert "Traceback" not in out.stdout + out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(paths)
    for line, path in zip(lines, paths, strict=True):
        assert line.startswith(str(path))
    assert "truncated" in lines[-1]
    assert "/imu/joints" in lines[list(BAD_CASES).index("nan")]
    assert str(good) not in out.stdout


def test_truth_metadata_is_json(tmp_path):
    trial = make_trial()
    trial.truth = {"x": [1, 2, 3], "nested": {"a": 1.5}}
    rec = ingest.read_recording(_write(tmp_path, trial))
    assert json.dumps(rec.truth, sort_keys=True) == json.dumps(trial.truth, sort_keys=True)
