"""The `record` stage end to end: CLI, file names, determinism, parallel == serial, Rerun view."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from _params import config
from rrd import rrd_has_blueprint, rrd_summary

from pipeline.executors import LocalExecutor, stage_map
from recording.reader import ingest_paths, read_recording
from sim.human import CohortConfig
from stages.record import record_cohort
from views.record import write_record_view

ROOT = Path(__file__).resolve().parents[1]


def _cohort(n_subjects=1, n_trials=2, seed=7):
    return config("record", CohortConfig, n_subjects=n_subjects, n_trials=n_trials, seed=seed)


def _run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_cli_record_writes_one_valid_file_per_trial(tmp_path):
    out = tmp_path / "raw"
    res = _run(
        "record",
        "--out",
        str(out),
        "--subjects",
        "2",
        "--trials",
        "1",
        "--seed",
        "5",
        "--executor",
        "serial",
        "--rerun",
        str(tmp_path / "record.rrd"),
    )
    assert res.returncode == 0, res.stderr
    names = sorted(p.name for p in out.glob("*.mcap"))
    assert names == [
        "S01_T01_free.mcap",
        "S01_T01_obstacle.mcap",
        "S02_T01_free.mcap",
        "S02_T01_obstacle.mcap",
    ]
    ingest = ingest_paths([out])
    assert not ingest.errors and len(ingest.recordings) == 4
    assert {r.metadata["condition"] for r in ingest.recordings} == {"free", "obstacle"}
    check = _run("check", str(out))
    assert check.returncode == 0, check.stdout
    summary = rrd_summary(tmp_path / "record.rrd")
    assert summary["/stereo/hand"]["rows"] > 100
    assert "stereo_clock" in summary["/stereo/hand"]["timelines"]
    assert "gaze_clock" in summary["/gaze/gaze"]["timelines"]
    assert "imu_clock" in summary["/imu/elbow_flexion"]["timelines"]
    assert "glove_clock" in summary["/glove/index_flex_1"]["timelines"]
    assert rrd_has_blueprint(tmp_path / "record.rrd")


def test_same_params_same_bytes_parallel_equals_serial(tmp_path):
    cohort = _cohort()
    serial = record_cohort(cohort, tmp_path / "a")
    with LocalExecutor(2) as ex:
        parallel = record_cohort(cohort, tmp_path / "b", stage_map(ex, "record"))
    assert [p.name for p in serial] == [p.name for p in parallel]
    for a, b in zip(serial, parallel, strict=True):
        assert a.read_bytes() == b.read_bytes()


def test_other_seed_other_bytes(tmp_path):
    a = record_cohort(_cohort(n_trials=1, seed=1), tmp_path / "a")
    b = record_cohort(_cohort(n_trials=1, seed=2), tmp_path / "b")
    assert a[0].read_bytes() != b[0].read_bytes()


def test_stale_files_removed(tmp_path):
    record_cohort(_cohort(n_trials=2), tmp_path)
    record_cohort(_cohort(n_trials=1), tmp_path)
    assert len(list(tmp_path.glob("*.mcap"))) == 2


def test_bad_params_clear_error(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("record: 3\n")
    res = _run("record", "--params", str(params), "--out", str(tmp_path / "raw"))
    assert res.returncode == 2
    assert "record" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("condition", ["free", "obstacle"])
def test_view_of_each_condition(tmp_path, condition):
    paths = record_cohort(_cohort(n_trials=1), tmp_path)
    rec = read_recording(next(p for p in paths if condition in p.name))
    summary = rrd_summary(write_record_view(rec, tmp_path / "v.rrd"))
    assert ("/stereo/obstacle" in summary) == (condition == "obstacle")
