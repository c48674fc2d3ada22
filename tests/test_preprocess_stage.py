"""The preprocess stage on generated trials: truth metrics, bad data, parallel == serial."""

import numpy as np
import pytest
from _params import config
from rrd import rrd_summary

from pipeline.executors import LocalExecutor, stage_map
from preprocessing import PreprocessConfig, preprocess_trial
from preprocessing.cohort import metrics, process_paths, tables
from recording.reader import read_recording
from recording.writer import trial_filename, write_recording
from sim.human import CohortConfig, generate_trial, trial_specs
from stages import preprocess

COHORT = config("record", CohortConfig, n_subjects=1, n_trials=3)
CFG = config("preprocess", PreprocessConfig)


def preprocess_paths(paths, cfg, map_fn=None):
    results = process_paths(paths, cfg, map_fn)
    return (*tables(results, cfg), metrics(results))


@pytest.fixture(scope="module")
def raw_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw")
    for spec in trial_specs(COHORT):
        trial = generate_trial(COHORT, spec)
        write_recording(d / trial_filename(trial.metadata), trial)
    return d


@pytest.fixture(scope="module")
def stage(raw_dir):
    return preprocess_paths([raw_dir], CFG)


def test_truth_metrics(stage):
    trials, _samples, m = stage
    assert not trials.rejected.any()
    assert m["clock_offset_error_ms"] <= 2.0
    assert m["spike_recall"] >= 0.97
    assert m["spike_false_positive_rate"] <= 0.01
    assert m["hand_rmse_ratio"] >= 3.0
    # the default rig records every grasped event, so the grasp is the event itself; the grasp
    # estimated without it (from the glove) is tested on the faulted cohorts (test_rig_faults)
    assert m["grasp_error_ms"] < 1e-3  # (float rounding of the event times)


def test_onset_error(stage):
    assert stage[2]["onset_error_ms"] <= 40.0
    # minimum-jerk reaches keep the minimum-jerk start shape (one pass, no refit)
    assert (stage[0]["onset_start_shape"] == 3.0).all()


def test_samples_table(stage):
    trials, samples, _ = stage
    assert set(samples.trial_id) == set(trials.trial_id)
    assert samples.s.between(0, 1).all()
    for _, g in samples.groupby("trial_id"):
        assert np.allclose(np.diff(g.t), 0.04)
        assert np.allclose(g[[f"xi_h_{i}" for i in range(9)]].iloc[-1], 0, atol=0.05)
    free = samples[samples.condition == "free"]
    assert free.obstacle_x.isna().all()


def test_parallel_equals_serial(raw_dir, stage):
    with LocalExecutor(2) as ex:
        t2, s2, m2 = preprocess_paths([raw_dir], CFG, stage_map(ex, "preprocess"))
    assert t2.equals(stage[0]) and s2.equals(stage[1]) and m2 == stage[2]


def test_run_writes_outputs(raw_dir, tmp_path):
    m = preprocess.run(raw_dir, tmp_path / "clean", tmp_path / "m.json", tmp_path / "p.rrd", CFG)
    assert (tmp_path / "clean" / "samples.parquet").is_file()
    assert m["n_trials"] == 6
    summary = rrd_summary(tmp_path / "p.rrd")
    assert any(k.endswith("hand_x/raw") for k in summary)
    assert any(k.endswith("hand_x/cleaned") for k in summary)


def _keep(stream, keep):
    for k in stream:
        stream[k] = stream[k][keep]


def _without_pulses(device):
    """A change of a trial: every sync pulse of ``device`` removed."""

    def drop(trial):
        s = trial.streams["/sync"]
        _keep(s, s["device"] != device)

    return drop


def _modified(tmp_path, change, cfg=CFG):
    spec = trial_specs(COHORT)[0]
    trial = generate_trial(COHORT, spec)
    change(trial)
    path = write_recording(tmp_path / trial_filename(trial.metadata), trial)
    return preprocess_trial(read_recording(path), cfg)


def test_long_dropout_rejects(tmp_path):
    def cut(trial):
        s = trial.streams["/imu/joints"]
        t = s["log_time_ns"] * 1e-9
        _keep(s, ~((t > t[0] + 1.0) & (t < t[0] + 1.8)))

    r = _modified(tmp_path, cut)
    assert r.row["rejected"] and "gap" in r.row["reason"]


def test_missing_sync_rejects(tmp_path):
    r = _modified(tmp_path, lambda tr: tr.streams.pop("/sync"))
    assert r.row["rejected"] and "sync" in r.row["reason"]


def test_missing_imu_pulses_uses_xcorr(tmp_path):
    drop_imu = _without_pulses("imu")
    # by default a device without pulses rejects the trial, and says so
    r = _modified(tmp_path, drop_imu)
    assert r.row["rejected"] and "imu: no sync pulses" in r.row["reason"]
    assert "clocks.motion_fallback is off" in r.row["reason"]
    # with the fallback the motion alignment is tried; it is kept only when the
    # cross-correlation agrees with the motion onsets within clocks.max_residual_ms
    cfg = config("preprocess", PreprocessConfig, **{"clocks.motion_fallback": True})
    r = _modified(tmp_path, drop_imu, cfg)
    assert r.row["sync_method"] == "xcorr"
    assert abs(r.truth["offset_error_ms_imu"]) < 40.0
    assert r.row["rejected"] == (r.row["sync_residual_ms"] > CFG.clocks.max_residual_ms)
    if r.row["rejected"]:
        assert r.row["reason"].startswith("clock of imu: cross-correlation and motion-onset")


def test_late_pulse_is_left_out_and_flagged(tmp_path):
    def late(trial):
        s = trial.streams["/sync"]
        i = int(np.flatnonzero(s["device"] == "gaze")[1])  # the gaze's second pulse
        s["log_time_ns"][i] += 15_000_000

    r = _modified(tmp_path, late)
    assert not r.row["rejected"]
    assert "gaze: 1 of" in r.row["flags"] and "off the clock line" in r.row["flags"]
    assert abs(r.truth["offset_error_ms_gaze"]) < 1.0
    assert r.row["sync_residual_ms"] < 1.0


def test_gaze_without_pulses_names_the_reason(tmp_path):
    drop_gaze = _without_pulses("gaze")
    r = _modified(tmp_path, drop_gaze)
    assert r.row["rejected"]
    assert r.row["reason"].startswith("gaze: no sync pulses")
    cfg = config("preprocess", PreprocessConfig, **{"clocks.motion_fallback": True})
    r = _modified(tmp_path, drop_gaze, cfg)
    assert r.row["reason"] == "gaze: no sync pulses, and no motion signal to align it by"


def test_dead_glove_sensor_is_flagged(tmp_path):
    def kill(trial):
        trial.streams["/glove"]["counts"][:, 2] = 0

    r = _modified(tmp_path, kill)
    assert "index_flex_1" in r.row["flags"] + r.row["reason"]


def test_no_motion_rejects(tmp_path):
    def freeze(trial):
        h = trial.streams["/stereo/points"]["hand"]
        trial.streams["/stereo/points"]["hand"] = np.repeat(h[:1], len(h), axis=0)

    r = _modified(tmp_path, freeze)
    assert r.row["rejected"] and "no motion" in r.row["reason"]


def test_unreadable_file_is_a_rejected_row(raw_dir, tmp_path):
    bad = tmp_path / "S09_T01_free.mcap"
    bad.write_bytes(b"not mcap")
    trials, _, _ = preprocess_paths([bad], CFG)
    assert trials.rejected.iloc[0] and "MCAP" in trials.reason.iloc[0]
