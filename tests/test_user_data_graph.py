"""A user's own recordings through every stage of the DVC graph.

A copy of the repository points ``source.raw`` at a folder of recordings and sets
``source.generate: {}`` (no ``record`` stage), as the README says. The folder holds the trials
of two subjects written as MCAP by :mod:`independent_writer`, a program that knows only
``docs/recording-format.md`` (its own reach, gaze, glove and clock models, no ground truth in
the files), and those of a third subject written by the same program as the CSV layout and
converted by ``pipeline import``. ``dvc repro`` then runs every other stage on the tiny
configuration of the graph test. The planted lags per subject come back from the analysis, and
every stage's outputs hold the user's trials.
"""

from __future__ import annotations

import json

import pandas as pd
import pytest
from dvc_repo import BELOW_RECORD, TIMINGS, TINY, copy_repo, init_git, run, set_params, stages_of
from independent_writer import cohort_plans, generate_trial, trial_name, write_csv, write_mcap

pytestmark = pytest.mark.slow

USER_RAW = "data/user"
CSV_SUBJECTS = {"P03"}
LAG_TOLERANCE_PP = 6.0
"""Per subject and condition (2 trials each): the gaze is sampled at 25 Hz, one sample is 40 ms
or about 4 pp of a 1 s reach, and the onset of a skewed (beta) reach is found to some 10 ms."""


@pytest.fixture(scope="module")
def user(tmp_path_factory):
    root = tmp_path_factory.mktemp("user")
    repo = copy_repo(root / "repo")
    set_params(repo, {**TINY, "source.raw": USER_RAW, "source.generate": {}})
    truth = {}
    for plan in cohort_plans():
        streams, truth[trial_name(plan)] = generate_trial(plan)
        if plan.subject in CSV_SUBJECTS:
            write_csv(streams, root / "csv" / trial_name(plan))
        else:
            write_mcap(streams, repo / USER_RAW / f"{trial_name(plan)}.mcap")
    imported = run(repo, "pipeline", "import", str(root / "csv"), "--out", USER_RAW)
    checked = run(repo, "pipeline", "check", USER_RAW)
    init_git(repo, "own recordings")
    output = run(repo, "dvc", "repro")
    ran, _ = stages_of(output)
    for cmd, wall, cpu in TIMINGS:
        print(f"{wall:7.1f} s wall {cpu:7.1f} s CPU  {cmd}")
    return {
        "repo": repo,
        "truth": truth,
        "imported": imported,
        "checked": checked,
        "ran": ran,
        "output": output,
    }


def test_the_csv_import_and_the_check_accept_the_recordings(user):
    n_csv = sum(t.split("_")[0] in CSV_SUBJECTS for t in user["truth"])
    assert f"import: {n_csv} of {n_csv} trials written" in user["imported"]
    n = len(user["truth"])
    assert f"check: {n} of {n} recordings ok" in user["checked"]


def test_every_stage_but_record_runs(user):
    assert user["ran"] == BELOW_RECORD
    warned = [line for line in user["output"].splitlines() if "Warning:" in line]
    assert warned == []  # no numerical (or other) warning from any stage on another writer's data
    assert not (user["repo"] / "data" / "raw").exists()
    assert run(user["repo"], "dvc", "status", "--json", stdout_only=True).strip() == "{}"


def test_preprocessing_keeps_every_trial_and_finds_the_late_pulses(user):
    trials = pd.read_parquet(user["repo"] / "data/clean/trials.parquet")
    assert sorted(trials.trial_id) == sorted(user["truth"])
    assert not trials.rejected.any(), trials.reason.tolist()
    assert (trials.sync_method == "pulses").all()
    assert (trials.sync_residual_ms < 1.0).all()
    # one pulse per device was planted 15 ms late: found and left out, on every device
    for device in ("gaze", "imu", "glove", "stereo"):
        assert trials["flags"].str.contains(f"{device}: 1 of .* off the clock line").all(), device
    metrics = json.loads((user["repo"] / "out/metrics/preprocess.json").read_text())
    assert "spike_recall" not in json.dumps(metrics)  # no truth in the files: no truth metrics


def test_the_planted_lags_come_back_per_subject(user):
    lags = pd.read_parquet(user["repo"] / "out/report/lags.parquet").set_index("trial_id")
    planted = pd.Series({t: v["lag"] for t, v in user["truth"].items()})
    lags["planted"] = planted
    by = lags.groupby(["subject", "condition"])[["lag_target", "planted"]].mean()
    err = (by.lag_target - by.planted).abs()
    assert (err < LAG_TOLERANCE_PP).all(), by
    for condition in ("free", "obstacle"):  # the subjects' order is recovered
        measured = by.xs(condition, level="condition").lag_target
        assert list(measured.sort_values().index) == ["S01", "S02", "P03"], measured
    wide = by.lag_target.unstack()
    assert (wide.obstacle > wide.free).all(), wide  # the planted +8 pp with an obstacle
    d_safety = json.loads((user["repo"] / "out/report/d_safety.json").read_text())
    # the hand passes the obstacle at 9 cm (planted), so the robot's safety distance is that
    assert d_safety["n_trials"] == 6 and d_safety["mean_m"] == pytest.approx(0.09, abs=0.01)


def test_the_models_are_trained_on_the_users_trials_and_drive_the_robot(user):
    """Train, validate, train_dmp and validate_dmp ran on these trials (the tiny
    configuration's models are weak and its 2 s trials time out: what is checked is that each
    stage took the user's data through, not the robot's success)."""
    repo = user["repo"]
    evaluation = json.loads((repo / "out/models/evaluation.json").read_text())
    n = len(user["truth"])
    assert evaluation["n_trials"] == {"all": n, "cds": n // 2, "rest_posture": n}  # CDS: free
    human = json.loads((repo / "out/metrics/train.json").read_text())["cds"]["lag"]
    lags = pd.read_parquet(repo / "out/report/lags.parquet")
    free = lags[lags.condition == "free"].lag_target
    assert human["human_analysis_pct"] == pytest.approx(free.mean(), abs=1e-9)  # analyze's
    # the palm rests 3 cm before the target's centre: the arm's attractor is the grasp place,
    # so the humans' convergence lag is defined too (the tiny configuration's rollouts last one
    # demo duration and do not converge: the model's lags are measured at full size, README)
    assert 30.0 < human["human_conv_pct"] < 100.0, human
    robot_faults = ["error", "worker_lost", "non_finite"]
    cds = pd.read_parquet(repo / "out/trials/cds.parquet")
    assert sorted(cds.scenario) == sorted(
        ["free", "obstacle", "target_perturbed", "obstacle_perturbed"]
    )
    assert not cds.failure.isin(robot_faults).any(), cds.cause.tolist()
    assert (cds.sim_time_s > 0).all()
    dmp = pd.read_parquet(repo / "out/trials/dmp.parquet")
    assert {"via_points", "dmp", "ecvd_dmp"} <= set(dmp.method)
    assert not dmp.failure.isin(robot_faults).any(), dmp.cause.tolist()


def test_the_report_says_the_data_are_recorded_not_synthetic(user):
    page = (user["repo"] / "out/report/report.html").read_text()
    assert "SYNTHETIC DATA" not in page
    assert f"Recorded data from {USER_RAW}" in page
    assert "ANOVA" in page and "P03" in page
