"""Stage ``validate``: seeded PyBullet trials per scenario at reduced size, their outcomes and
failure classes from contacts, the trial table, metrics and Rerun recording."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from models.cds import CDS, CDSConfig
from models.model_io import save_model
from sim.robot.trials import ROW_COLUMNS, TrialConfig, TrialModels, TrialSpec, run_trial
from stages.validate import ValidateConfig, ValidateConfigError, run, summarise
from tests._shapes import make_cds_demos
from tests.rrd import rrd_has_blueprint, rrd_summary


@pytest.fixture(scope="module")
def cds():
    return CDS(CDSConfig(max_iter=200), random_state=0).fit(
        make_cds_demos(n_demos=8, dt=0.02, seed=0)
    )


@pytest.fixture(scope="module")
def models_dir(cds, tmp_path_factory):
    d = tmp_path_factory.mktemp("models")
    save_model(d / "cds.npz", cds)
    return d


def test_config_from_params():
    cfg = ValidateConfig.from_dict(
        {
            "n_trials": 3,
            "scenarios": ["free", "obstacle"],
            "planning": {"margin": 0.05},
            "controller": {"grasp_tol": 0.02},
            "trials": {"timeout_s": 9},
            "obstacle": {"height": 0.22},
        }
    )
    assert cfg.n_trials == 3 and cfg.scenarios == ("free", "obstacle")
    assert cfg.trial.controller.planning.margin == 0.05
    assert cfg.trial.controller.grasp_tol == 0.02
    assert cfg.trial.timeout_s == 9.0
    assert cfg.trial.world.obstacle.height == 0.22
    assert cfg.with_d_safety({"d_safety": {"mean": 0.15}}).trial.controller.planning.d_safety == (
        pytest.approx(0.075)
    )
    with pytest.raises(ValidateConfigError, match=r"validate\.n_trails"):
        ValidateConfig.from_dict({"n_trails": 3})
    with pytest.raises(ValidateConfigError, match=r"validate\.planning\.radius"):
        ValidateConfig.from_dict({"planning": {"radius": 1}})
    with pytest.raises(ValidateConfigError, match="scenarios"):
        ValidateConfig.from_dict({"scenarios": ["flying"]})


def _rows(outcomes: dict[str, list], **extra) -> list[dict]:
    rows = []
    for scenario, items in outcomes.items():
        for seed, item in enumerate(items):
            failure, latency, jump = item if isinstance(item, tuple) else (item, None, None)
            row = dict.fromkeys(ROW_COLUMNS)
            row.update(
                method="cds",
                scenario=scenario,
                seed=seed,
                success=failure is None,
                failure=failure,
                gaze_arm_lag_pct=40.0 + seed,
                replan_latency_steps=np.nan if latency is None else latency,
                jump_time_s=np.nan if jump is None else jump,
                sim_time_s=5.0,
                wall_time_s=1.0 + seed,
                cpu_time_s=1.0,
                **extra,
            )
            rows.append(row)
    return rows


def test_summary_counts_and_done_criteria():
    rows = _rows(
        {
            "free": [None] * 9 + ["missed_grasp"],
            "obstacle": [None] * 8 + ["obstacle_collision", "timeout"],
            "target_perturbed": [(None, 1.0, 0.8)] * 3,
        }
    )
    m = summarise(pd.DataFrame(rows, columns=list(ROW_COLUMNS)))
    assert m["scenarios"]["free"]["success_rate"] == pytest.approx(0.9)
    assert m["scenarios"]["obstacle"]["failures"]["obstacle_collision"] == 1
    assert m["scenarios"]["obstacle"]["failures"]["timeout"] == 1
    assert m["done"]["success_ge_90pct_every_scenario"] is False  # obstacle: 80 %
    assert m["done"]["zero_obstacle_collisions"] is False
    assert m["done"]["replan_within_one_step"] is True
    assert m["done"]["every_perturbed_trial_perturbed"] is True
    assert m["scenarios"]["target_perturbed"]["n_perturbed"] == 3
    assert m["gaze_arm_lag_pct"]["robot_free_mean"] == pytest.approx(44.5)
    # sim 5 s over wall 1..10 s: the median of the per-trial ratios, not a ratio of sums
    assert m["realtime_factor"]["median"] == pytest.approx(
        np.median(5.0 / (1.0 + np.r_[0:10, 0:10, 0:3]))
    )


def test_lag_is_reported_per_scenario_beside_the_humans_condition():
    rows = _rows({"free": [None] * 4, "obstacle": [None] * 4, "obstacle_perturbed": [None] * 2})
    human = {"free": {"mean": 42.0, "sd": 12.0}, "obstacle": {"mean": 55.0, "sd": 10.0}}
    m = summarise(pd.DataFrame(rows, columns=list(ROW_COLUMNS)), human_lags=human)
    per = m["gaze_arm_lag_pct"]["per_scenario"]
    assert per["free"]["human_mean"] == 42.0 and per["free"]["robot_mean"] == pytest.approx(41.5)
    assert per["obstacle_perturbed"]["condition"] == "obstacle"
    assert per["free"]["within_10pp_sd_under_20"] is True  # 0.5 pp off, sd 1.3 pp
    assert per["obstacle"]["within_10pp_sd_under_20"] is False  # 13.5 pp off
    assert m["done"]["lag_like_humans_free_and_obstacle"] is False


def test_perturbed_trials_without_a_jump_or_a_latency_fail_the_checks():
    unperturbed = _rows({"target_perturbed": [(None, 1.0, 0.8), (None, None, None)]})
    m = summarise(pd.DataFrame(unperturbed, columns=list(ROW_COLUMNS)))
    assert m["scenarios"]["target_perturbed"]["n_perturbed"] == 1
    assert m["done"]["every_perturbed_trial_perturbed"] is False
    assert m["done"]["replan_within_one_step"] is False  # no latency at all counts as a failure
    no_replan = _rows({"obstacle_perturbed": [(None, 1.0, 0.5), (None, None, 0.5)]})
    m = summarise(pd.DataFrame(no_replan, columns=list(ROW_COLUMNS)))
    assert m["done"]["every_perturbed_trial_perturbed"] is True
    assert m["done"]["replan_within_one_step"] is False
    late = _rows({"obstacle_perturbed": [(None, 2.0, 0.5)]})
    assert (
        summarise(pd.DataFrame(late, columns=list(ROW_COLUMNS)))["done"]["replan_within_one_step"]
        is False
    )
    free_only = _rows({"free": [None]})
    assert (
        summarise(pd.DataFrame(free_only, columns=list(ROW_COLUMNS)))["done"][
            "replan_within_one_step"
        ]
        is False
    )


@pytest.mark.slow
def test_obstacle_on_the_path_without_handling_collides(cds):
    """The same layout as the `obstacle` scenario with obstacle handling switched off: the open
    fingers sweep through the obstacle, detected from the contacts."""
    row, _ = run_trial(
        TrialSpec("cds", "cds_no_avoidance", "obstacle", 0), TrialModels(cds), TrialConfig()
    )
    assert row["failure"] == "obstacle_collision", row["cause"]
    assert "r_hand" in row["cause"]
    assert row["success"] is False
    assert row["via_side"] is None


def test_trials_are_deterministic_per_seed(cds):
    cfg = TrialConfig(timeout_s=0.5)
    a = run_trial(TrialSpec("cds", "cds", "obstacle", 4), TrialModels(cds), cfg)
    b = run_trial(TrialSpec("cds", "cds", "obstacle", 4), TrialModels(cds), cfg)
    np.testing.assert_array_equal(a[1]["palm"], b[1]["palm"])
    np.testing.assert_array_equal(a[1]["xi_e"], b[1]["xi_e"])
    assert a[0]["failure"] == b[0]["failure"] == "timeout"
    assert (a[0]["obstacle_x"], a[0]["target_y"]) == (b[0]["obstacle_x"], b[0]["target_y"])


@pytest.mark.slow
def test_stage_one_trial_per_scenario(models_dir, tmp_path):
    cfg = ValidateConfig.from_dict({"n_trials": 1, "seed": 0, "rerun_trials": 1})
    analysis = tmp_path / "analysis.json"
    analysis.write_text(json.dumps({"d_safety": {"mean": 0.142}}))
    calls = []

    def map_fn(fn, items):
        calls.append(len(items))
        return [fn(x) for x in items]

    m = run(
        models_dir,
        tmp_path / "trials",
        tmp_path / "metrics" / "validate_cds.json",
        tmp_path / "validate_cds.rrd",
        cfg,
        map_fn,
        analysis,
    )
    assert calls == [4]
    table = pd.read_parquet(tmp_path / "trials" / "cds.parquet")
    assert list(table.columns) == list(ROW_COLUMNS)
    assert table["success"].dtype == bool
    by = table.set_index("scenario")
    for scenario in ("free", "obstacle", "target_perturbed", "obstacle_perturbed"):
        assert by.loc[scenario, "success"], (scenario, by.loc[scenario, "cause"])
        assert by.loc[scenario, "failure"] is None
    # obstacle handling: a certain collision predicted, a via-point on the posterior side, the
    # obstacle never touched (positive clearance)
    assert by.loc["obstacle", "collision_kind"] == "certain"
    assert by.loc["obstacle", "via_side"] == "posterior"
    assert by.loc["obstacle", "min_obstacle_clearance_m"] > 0.0
    # perturbations: re-planned at the very next control step
    assert by.loc["target_perturbed", "replan_latency_steps"] == 1.0
    assert by.loc["obstacle_perturbed", "replan_latency_steps"] == 1.0
    assert by.loc["obstacle_perturbed", "via_side"] is not None
    assert math.isnan(by.loc["free", "replan_latency_steps"])
    metrics = json.loads((tmp_path / "metrics" / "validate_cds.json").read_text())
    assert metrics == m
    assert metrics["d_safety_m"] == pytest.approx(0.071)
    timings = ("realtime_factor_median_ge_3", "plan_compute_within_control_period")
    # one trial per scenario has no lag sd: the lag check cannot pass
    assert metrics["done"]["lag_like_humans_free_and_obstacle"] is False
    timings = (*timings, "lag_like_humans_free_and_obstacle")
    done = {k: v for k, v in metrics["done"].items() if k not in timings}
    assert done == {  # (the timing checks are for the benchmarks, not the tests)
        "success_ge_90pct_every_scenario": True,
        "zero_obstacle_collisions": True,
        "every_perturbed_trial_perturbed": True,
        "replan_within_one_step": True,
    }
    assert list(table["max_penetration_m"] <= 0.005) == [True] * 4
    assert table.loc[table["scenario"].str.endswith("perturbed"), "jump_time_s"].notna().all()
    assert set(metrics["scenarios"]) == {
        "free",
        "obstacle",
        "target_perturbed",
        "obstacle_perturbed",
    }
    rrd = rrd_summary(tmp_path / "validate_cds.rrd")
    assert rrd_has_blueprint(tmp_path / "validate_cds.rrd")
    hand = rrd["/obstacle_seed0/robot/r_hand"]
    assert "sim_time" in hand["timelines"] and hand["rows"] > 50
    for key in ("xi_e", "xi_a", "xi_h"):
        assert rrd[f"/states/free_seed0/{key}"]["rows"] > 50
    assert "/obstacle_perturbed_seed0/perturbation" in rrd
    assert "/obstacle_seed0/gaze_ray" in rrd
