"""``pipeline import``: the CSV layout into recordings, problems per file and line."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from recording_factory import make_trial

from recording import vocabulary as fmt
from recording.csv_import import (
    STREAM_FILES,
    cmd_import,
    export_csv,
    import_csv_folder,
    import_trial,
)
from recording.reader import read_recording, read_truth
from recording.writer import write_recording


@pytest.fixture
def example(tmp_path) -> dict[str, Path]:
    """A small example: two trials (free, obstacle) as CSV folders, and their recordings."""
    out = {}
    for i, condition in enumerate(("free", "obstacle")):
        trial = make_trial(condition, seed=i)
        trial.metadata["subject"] = "P07"
        rec_path = write_recording(tmp_path / "mcap" / f"P07_T01_{condition}.mcap", trial)
        out[condition] = export_csv(read_recording(rec_path), tmp_path / "csv" / condition)
    return out


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _edit(path: Path, line: int, col: str, value: str) -> None:
    """Set one cell (``line`` as the file counts them, the header is 1)."""
    rows = [r.split(",") for r in _lines(path)]
    rows[line - 1][rows[0].index(col)] = value
    path.write_text("\n".join(",".join(r) for r in rows) + "\n")


def test_round_trip_gives_the_same_frames(example, tmp_path):
    report = import_csv_folder(tmp_path / "csv", tmp_path / "raw")
    assert report.ok and report.problems == [] and report.n_trials == 2
    assert sorted(p.name for p in report.written) == ["P07_T01_free.mcap", "P07_T01_obstacle.mcap"]
    for condition in ("free", "obstacle"):
        a = read_recording(tmp_path / "mcap" / f"P07_T01_{condition}.mcap")
        b = read_recording(tmp_path / "raw" / f"P07_T01_{condition}.mcap")
        assert not b.partial and b.truth is None and read_truth(b.path) is None
        for topic, frame in a.frames.items():
            assert frame.equals(b.frames[topic]), topic
        assert b.metadata["subject"] == "P07" and b.metadata["trial"] == "1"
        assert b.glove_calibration == a.glove_calibration
        assert b.camera_intrinsics == a.camera_intrinsics
    assert [p.name for p in (tmp_path / "raw").iterdir() if p.name.startswith(".")] == []


def test_layout_is_what_the_docs_say(example):
    folder = example["obstacle"]
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["recording.json", *STREAM_FILES]
    )  # fmt: skip
    assert _lines(folder / "stereo.csv")[0] == ",".join(
        ["t_ns", "seq", *fmt.FRAME_COLUMNS["/stereo/points"]]
    )
    assert _lines(folder / "sync.csv")[0] == "t_ns,pulse,device"
    meta = json.loads((folder / "recording.json").read_text())
    assert set(meta) >= {"subject", "trial", "condition", "handedness", "camera_intrinsics"}


def test_seconds_clock_and_no_seq_column(example, tmp_path):
    folder = example["free"]
    rows = [r.split(",") for r in _lines(folder / "imu.csv")]
    header, body = rows[0], rows[1:]
    i_seq = header.index("seq")
    new = [["t_s", *header[1:i_seq], *header[i_seq + 1 :]]]
    for r in body:
        ns = int(r[0])
        new.append([f"{ns // 10**9}.{ns % 10**9:09d}", *r[1:i_seq], *r[i_seq + 1 :]])
    (folder / "imu.csv").write_text("\n".join(",".join(r) for r in new) + "\n")
    path, problems = import_trial(folder, tmp_path / "raw")
    assert problems == []
    ref = read_recording(tmp_path / "mcap" / "P07_T01_free.mcap").frames["/imu/joints"]
    got = read_recording(path).frames["/imu/joints"]
    np.testing.assert_array_equal(got["log_time_ns"], ref["log_time_ns"])  # exact ns
    np.testing.assert_array_equal(got["seq"], np.arange(len(ref)))
    assert got.drop(columns="seq").equals(ref.drop(columns="seq"))


@pytest.mark.parametrize(
    ("file", "line", "col", "value", "says"),
    [
        ("stereo.csv", 5, "hand_x", "abc", "column hand_x: 'abc' is not a number"),
        ("stereo.csv", 7, "hand_y", "1e12", "column hand_y: 1e12 m is outside [-2, 2] m"),
        ("imu.csv", 4, "elbow_flexion", "nan", "column elbow_flexion: 'nan' is not a number"),
        ("glove.csv", 3, "index_flex_1", "5000", "index_flex_1: 5000 counts is outside [0, 4095]"),
        ("glove.csv", 3, "index_flex_1", "12.5", "'12.5' is not a non-negative integer"),
        ("gaze.csv", 6, "gaze_u", "99999", "gaze_u: 99999 px is outside [-320, 960] px"),
        ("gaze.csv", 6, "t_ns", "12x", "t_ns '12x' is not a valid time"),
        ("events.csv", 2, "event", "go", "column event: 'go' is not one of"),
        ("sync.csv", 3, "device", "eeg", "column device: 'eeg' is not one of"),
        ("stereo.csv", 9, "obstacle_x", "", "column obstacle_x: empty (leave all obstacle"),
    ],
)
def test_bad_cells_are_reported_with_file_and_line(example, tmp_path, file, line, col, value,
                                                   says):  # fmt: skip
    folder = example["obstacle"]
    _edit(folder / file, line, col, value)
    report = import_csv_folder(tmp_path / "csv", tmp_path / "raw")
    assert not report.ok
    assert [p.name for p in report.written] == ["P07_T01_free.mcap"]  # the other trial goes on
    assert len(report.problems) == 1, report.problems
    assert report.problems[0].startswith(f"{folder / file}:{line}: ")
    assert says in report.problems[0]
    assert not (tmp_path / "raw" / "P07_T01_obstacle.mcap").exists()


def test_time_going_backwards_names_the_line(example, tmp_path):
    folder = example["free"]
    lines = _lines(folder / "glove.csv")
    lines[10], lines[11] = lines[11], lines[10]
    (folder / "glove.csv").write_text("\n".join(lines) + "\n")
    _, problems = import_trial(folder, tmp_path / "raw")
    assert problems == [
        f"{folder / 'glove.csv'}:12: t_ns goes backwards ({lines[11].split(',')[0]})"
    ]


def test_duplicate_time_found_by_the_reader_names_the_line(example, tmp_path):
    folder = example["free"]
    rows = [r.split(",") for r in _lines(folder / "stereo.csv")]
    rows[8][0] = rows[7][0]  # line 9 takes the time of line 8, with other values
    (folder / "stereo.csv").write_text("\n".join(",".join(r) for r in rows) + "\n")
    _, problems = import_trial(folder, tmp_path / "raw")
    assert len(problems) == 1
    assert problems[0].startswith(f"{folder / 'stereo.csv'}:8: bad timestamps: two different")


@pytest.mark.parametrize(
    ("change", "says"),
    [
        ({"subject": "../../x<script>"}, "subject '../../x<script>' does not match"),
        ({"trial": "3"}, "trial '3' must be an integer 1..9999"),
        ({"trial": 0}, "trial 0 must be an integer"),
        ({"handedness": "left"}, "handedness 'left'"),
        ({"condition": "both"}, "condition 'both'"),
        ({"colour": "red"}, "unknown key 'colour'"),
        ({"sync_period_s": -1.0}, "sync_period_s must be in (0, 60] s"),
    ],
)
def test_bad_metadata_is_reported(example, tmp_path, change, says):
    folder = example["free"]
    meta = json.loads((folder / "recording.json").read_text())
    meta.update(change)
    (folder / "recording.json").write_text(json.dumps(meta))
    path, problems = import_trial(folder, tmp_path / "raw")
    assert path is None and len(problems) == 1
    assert problems[0].startswith(f"{folder / 'recording.json'}: ") and says in problems[0]
    assert list((tmp_path / "raw").glob("*")) == []


def test_bad_calibration_is_reported_by_the_validating_reader(example, tmp_path):
    folder = example["free"]
    meta = json.loads((folder / "recording.json").read_text())
    meta["glove_calibration"]["gain"] = [[1.0] * 8] * 14
    (folder / "recording.json").write_text(json.dumps(meta))
    path, problems = import_trial(folder, tmp_path / "raw")
    assert path is None
    assert problems == [
        f"{folder / 'recording.json'}: schema mismatch: metadata glove_calibration.gain must be "
        "14 x 9 finite numbers"
    ]


def test_missing_files_columns_and_obstacles_in_some_rows(example, tmp_path):
    folder = example["obstacle"]
    (folder / "events.csv").unlink()
    header, *body = _lines(folder / "imu.csv")
    (folder / "imu.csv").write_text("\n".join([header.replace(",wrist_flexion", ""), *body]))
    _edit(folder / "stereo.csv", 4, "obstacle_x", "")
    _edit(folder / "stereo.csv", 4, "obstacle_y", "")
    _edit(folder / "stereo.csv", 4, "obstacle_z", "")
    _, problems = import_trial(folder, tmp_path / "raw")
    text = "\n".join(problems)
    assert f"{folder / 'events.csv'}: missing" in text
    assert f"{folder / 'imu.csv'}:1: columns" in text and "missing ['wrist_flexion']" in text
    assert f"{folder / 'stereo.csv'}: the obstacle is given in some rows only" in text


def test_a_trial_given_twice_is_refused(example, tmp_path):
    import shutil

    shutil.copytree(example["free"], tmp_path / "csv" / "copy")
    report = import_csv_folder(tmp_path / "csv", tmp_path / "raw")
    assert [p.name for p in report.written] == ["P07_T01_obstacle.mcap"]
    assert any("also comes from" in p for p in report.problems)
    assert not (tmp_path / "raw" / "P07_T01_free.mcap").exists()


def test_without_sync_file_the_trial_imports(example, tmp_path):
    (example["free"] / "sync.csv").unlink()
    path, problems = import_trial(example["free"], tmp_path / "raw")
    assert problems == [] and "/sync" not in read_recording(path).frames


def test_cmd_import_exit_codes(example, tmp_path, capsys):
    args = argparse.Namespace(src=[tmp_path / "csv"], out=tmp_path / "raw")
    assert cmd_import(args) == 0
    assert "import: 2 of 2 trials written" in capsys.readouterr().err
    _edit(example["free"] / "gaze.csv", 2, "gaze_v", "x")
    assert cmd_import(args) == 1
    out = capsys.readouterr()
    assert out.out.startswith(f"{example['free'] / 'gaze.csv'}:2: ")
    assert "import: 1 of 2 trials written" in out.err


def test_imported_files_pass_pipeline_check(example, tmp_path):
    report = import_csv_folder(tmp_path / "csv", tmp_path / "raw")
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", "check", str(tmp_path / "raw")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert report.ok and out.returncode == 0, out.stdout + out.stderr
