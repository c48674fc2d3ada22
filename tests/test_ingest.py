"""Ingest: good recordings read back exactly; every kind of bad input gets its typed error."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bad_recordings import KINDS, PARTIAL, make_all
from recording_factory import make_trial

from recording import reader as ingest
from recording.check import check_recordings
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


# --- bad input: each kind through read_recording and through `pipeline check` ----------------


def _truncate(path: Path) -> Path:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])
    return path


@pytest.mark.parametrize("kind", list(KINDS))
def test_bad_input_typed_error(tmp_path, kind):
    path = KINDS[kind].make(tmp_path)
    expected = KINDS[kind].expected
    before = path.read_bytes()[: 1 << 20] if path.exists() else None
    if expected == PARTIAL:
        rec = ingest.read_recording(path)
        assert rec.partial and rec.notes[0].startswith(("truncated:", "damaged:"))
        assert "recovered" in rec.notes[0]
    else:
        with pytest.raises(expected) as info:
            ingest.read_recording(path)
        exc = info.value
        assert type(exc) is expected, f"{type(exc).__name__}: {exc}"
        assert exc.path == path and str(exc).startswith(str(path))
        if exc.topic is not None and expected is not ingest.MissingTopicError:
            assert exc.topic in str(exc)
        if exc.time_ns is not None:
            assert "t=" in str(exc)
    if before is not None:
        assert path.read_bytes()[: 1 << 20] == before, "raw files are never modified"


def test_range_errors_name_field_value_limit_and_time(tmp_path):
    path = KINDS["hand 1e12 m away"].make(tmp_path)
    with pytest.raises(ingest.RangeError) as info:
        ingest.read_recording(path)
    t = int(make_trial("obstacle").streams["/stereo/points"]["log_time_ns"][10])
    assert info.value.time_ns == t and info.value.topic == "/stereo/points"
    assert "hand_x = 1e+12 m is outside [-2, 2] m" in str(info.value)


def test_image_range_follows_the_camera(tmp_path):
    trial = make_trial("obstacle")
    trial.streams["/gaze"]["gaze_px"][4] = [1900.0, 240.0]  # off a 640 px image, on a 1920 one
    with pytest.raises(ingest.RangeError, match="gaze_u = 1900 px is outside"):
        ingest.read_recording(_write(tmp_path, trial, "a.mcap"))
    trial.camera_intrinsics["width"] = 1920
    assert ingest.read_recording(_write(tmp_path, trial, "b.mcap")).frames["/gaze"].shape[0]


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
        trial = make_trial(seed=i)
        trial.metadata["trial"] = i + 1
        _write(tmp_path, trial, f"good{i}.mcap")
    (tmp_path / "x").mkdir()
    KINDS["NaN"].make(tmp_path / "x").rename(tmp_path / "bad.mcap")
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


def test_check_reports_every_bad_kind_one_line_each(tmp_path):
    made = make_all(tmp_path / "bad")
    paths = [p for p, _ in made.values()]
    good = _write(tmp_path, make_trial(), "good.mcap")
    out = _check(*paths, good)
    assert out.returncode == 1
    assert "Traceback" not in out.stdout + out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(paths)
    for (kind, (path, expected)), line in zip(made.items(), lines, strict=True):
        assert line.startswith(f"{path}: "), kind
        if expected == PARTIAL:
            assert "(partial trial)" in line and ("truncated" in line or "damaged" in line)
        else:
            assert f": {expected.kind}: " in line, (kind, line)
    assert str(good) not in out.stdout
    assert f"check: 1 of {len(paths) + 1} recordings ok" in out.stderr


def test_check_reports_a_trial_given_twice(tmp_path):
    a = _write(tmp_path, make_trial(seed=1), "a.mcap")
    b = _write(tmp_path, make_trial(seed=2), "b.mcap")
    report = check_recordings([tmp_path])
    assert report.n_bad == 1 and not report.ok
    assert report.lines == [f"{b}: -: bad id: subject S01 trial 1 (free) is also {a}"]


def test_truth_metadata_is_json(tmp_path):
    trial = make_trial()
    trial.truth = {"x": [1, 2, 3], "nested": {"a": 1.5}}
    rec = ingest.read_recording(_write(tmp_path, trial))
    assert json.dumps(rec.truth, sort_keys=True) == json.dumps(trial.truth, sort_keys=True)
