"""Faults inside the stages' maps become rows with their cause, and the sweep completes.

Each fault is injected into the item function of a stage (in this process, through the serial
executor, so a monkeypatch reaches it): an exception, a hang past the wall-clock limit. The other
items are finished and their results kept.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from _params import config

from pipeline.executors import FaultPolicy, SerialExecutor, stage_map
from preprocessing import PreprocessConfig
from preprocessing import cohort as pre_cohort
from sim.robot import campaign
from sim.robot.trials import TrialSpec


def test_preprocess_failure_becomes_a_rejected_row(tmp_path, monkeypatch):
    from sim.human import CohortConfig
    from stages.record import record_cohort

    paths = record_cohort(config("record", CohortConfig, n_subjects=1, n_trials=1), tmp_path)
    real = pre_cohort._process

    def flaky(item, cfg):
        if item[0].endswith("_obstacle.mcap"):
            raise RuntimeError("injected fault")
        return real(item, cfg)

    monkeypatch.setattr(pre_cohort, "_process", flaky)
    cfg = config("preprocess", PreprocessConfig)
    results = pre_cohort.process_paths([tmp_path], cfg, stage_map(SerialExecutor(), "preprocess"))
    rows = {r.row["trial_id"]: r.row for r in results}
    assert len(rows) == len(paths) == 2
    bad = rows["S01_T01_obstacle"]
    assert bad["rejected"] and "error: RuntimeError: injected fault" in bad["reason"]
    good = rows["S01_T01_free"]
    assert not good["rejected"] and good["n_samples"] > 10
    trials, samples = pre_cohort.tables(results, cfg)
    assert set(samples["trial_id"]) == {"S01_T01_free"}
    assert trials.set_index("trial_id").loc["S01_T01_obstacle", "rejected"]


def test_trial_that_raises_or_hangs_becomes_a_failed_row(monkeypatch):
    specs = [TrialSpec("cds", "cds", "free", s) for s in range(3)]

    def item(spec, models_dir, cfg):
        if spec.seed == 1:
            raise FloatingPointError("non-finite joint state")
        if spec.seed == 2:
            time.sleep(30)  # a stuck physics call
        return {"seed": spec.seed, "success": True}, None

    monkeypatch.setattr(campaign, "_run_item", item)
    monkeypatch.setattr(campaign, "load_models", lambda d: None)
    map_fn = stage_map(SerialExecutor(), "validate", policy=FaultPolicy(timeout_s=1.0))
    results = campaign.run_campaign(specs, "unused", None, map_fn)
    rows = [r for r, _ in results]
    assert rows[0] == {"seed": 0, "success": True}
    assert rows[1]["failure"] == "crashed" and "FloatingPointError" in rows[1]["cause"]
    assert rows[2]["failure"] == "wall_timeout" and rows[2]["cause"].startswith("timeout")
    for r in rows[1:]:
        assert r["success"] is False and r["scenario"] == "free"
        assert set(r) >= {"experiment", "method", "seed", "cause"}
    assert np.isnan(rows[1].get("gaze_arm_lag_pct") or np.nan)


def test_failed_rows_are_counted_in_the_summary():
    import pandas as pd

    from analysis.robot_trials import summarise
    from sim.robot.grasp_check import FAILURE_CLASSES
    from sim.robot.trials import ROW_COLUMNS

    class F:
        kind, message = "timeout", "item ran past 300 s"

    rows = [campaign.failed_trial(TrialSpec("cds", "cds", "obstacle", s), F())[0] for s in range(2)]
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    table["success"] = table["success"].astype(bool)
    m = summarise(table, FAILURE_CLASSES + campaign.SWEEP_FAILURES, 4 / 240)
    assert m["scenarios"]["obstacle"]["failures"]["wall_timeout"] == 2
    assert m["scenarios"]["obstacle"]["success_rate"] == 0.0
    assert m["done"]["success_ge_90pct_every_scenario"] is False


@pytest.mark.parametrize("kind", ["error", "worker_lost"])
def test_sweep_failure_classes_are_distinct_from_physics_ones(kind):
    from sim.robot.grasp_check import FAILURE_CLASSES

    class F:
        message = "x"

    F.kind = kind
    row, log = campaign.failed_trial(TrialSpec("cds", "cds", "free", 0), F())
    assert log is None and row["failure"] in campaign.SWEEP_FAILURES
    assert row["failure"] not in FAILURE_CLASSES
