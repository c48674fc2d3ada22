"""Stage ``validate``: seeded PyBullet trials per scenario at reduced size, their outcomes and
failure classes from contacts, the trial table, metrics and Rerun recording."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from _params import config

from analysis.lag import ConvergenceLag, LagParams
from analysis.robot_trials import summarise
from artifacts.timing import is_timing, merge_timing, split_timing
from models.cds import CDS, CDSConfig
from models.model_io import save_model
from pipeline.config import ConfigError
from sim.robot.campaign import SWEEP_FAILURES
from sim.robot.grasp_check import FAILURE_CLASSES
from sim.robot.trials import ROW_COLUMNS, TrialModels, TrialSpec, run_trial
from stages import SideOutputs
from stages.validate import ValidateConfig, run, trial_config
from tests._shapes import make_cds_demos
from tests.rrd import rrd_components, rrd_has_blueprint, rrd_summary

LAG = config("analysis.convergence", ConvergenceLag)
TARGET_LAG = config("analysis.lag", LagParams)
HUMAN = {"mean_m": 0.142, "sd_m": 0.01, "n_trials": 24}


def _trial_cfg(**changes):
    """The trial setup of the validate stage with the robot d_safety of the human 0.142 m."""
    return trial_config(config("validate", ValidateConfig, **changes), LAG, HUMAN)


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
    cfg = config(
        "validate",
        ValidateConfig,
        n_trials=3,
        scenarios=["free", "obstacle"],
        **{
            "trial.controller.planning.margin": 0.05,
            "trial.controller.grasp_tol": 0.02,
            "trial.timeout_s": 9,
            "trial.world.obstacle.height": 0.22,
        },
    )
    assert cfg.n_trials == 3 and cfg.scenarios == ("free", "obstacle")
    assert cfg.trial.controller.planning.margin == 0.05
    assert cfg.trial.controller.grasp_tol == 0.02
    assert cfg.trial.timeout_s == 9.0
    assert cfg.trial.world.obstacle.height == 0.22
    # the via-point distance: the human one x d_safety_scale, unless given in metres
    tcfg = trial_config(cfg, LAG, {"mean_m": 0.15})
    assert tcfg.controller.planning.d_safety == pytest.approx(0.075)
    assert tcfg.lag_rel_threshold == LAG.fraction
    fixed = config("validate", ValidateConfig, d_safety=0.09)
    assert trial_config(fixed, LAG, None).controller.planning.d_safety == 0.09
    with pytest.raises(ConfigError, match=r"validate\.n_trails: unknown key"):
        config("validate", ValidateConfig, n_trails=3)
    with pytest.raises(ConfigError, match=r"validate\.trial\.controller\.planning\.radius"):
        config("validate", ValidateConfig, **{"trial.controller.planning.radius": 1})
    with pytest.raises(ConfigError, match=r"validate\.scenarios\[0\]: must be one of"):
        config("validate", ValidateConfig, scenarios=["flying"])
    # the robot's d_safety comes from the human analysis, never from the params file
    with pytest.raises(ConfigError, match=r"planning\.d_safety: unknown key"):
        config("validate", ValidateConfig, **{"trial.controller.planning.d_safety": 0.1})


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
                # from the jump: the camera's frame period and detection delay come first
                replan_latency_steps=np.nan if latency is None else latency + 3.0,
                replan_after_detection_steps=np.nan if latency is None else latency,
                jump_time_s=np.nan if jump is None else jump,
                sim_time_s=5.0,
                wall_time_s=1.0 + seed,
                cpu_time_s=1.0,
                **extra,
            )
            rows.append(row)
    return rows


def _summary(rows):
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    return summarise(table, FAILURE_CLASSES + SWEEP_FAILURES, 4 / 240)


def test_summary_counts_and_done_criteria():
    rows = _rows(
        {
            "free": [None] * 9 + ["missed_grasp"],
            "obstacle": [None] * 8 + ["obstacle_collision", "timeout"],
            "target_perturbed": [(None, 1.0, 0.8)] * 3,
        }
    )
    m = _summary(rows)
    assert m["scenarios"]["free"]["success_rate"] == pytest.approx(0.9)
    assert m["scenarios"]["obstacle"]["failures"]["obstacle_collision"] == 1
    assert m["scenarios"]["obstacle"]["failures"]["timeout"] == 1
    assert m["done"]["success_ge_90pct_every_scenario"] is False  # obstacle: 80 %
    assert m["done"]["zero_obstacle_collisions"] is False
    assert m["done"]["replan_within_one_step"] is True
    assert m["done"]["every_perturbed_trial_perturbed"] is True
    assert m["scenarios"]["target_perturbed"]["n_perturbed"] == 3
    assert m["gaze_arm_lag_pct"]["per_scenario"]["free"]["mean"] == pytest.approx(44.5)
    assert m["done"]["gaze_lag_like_humans"] is False  # no human lags to compare with
    # sim 5 s over wall 1..10 s: the median of the per-trial ratios, not a ratio of sums
    assert m["realtime_factor"]["median"] == pytest.approx(
        np.median(5.0 / (1.0 + np.r_[0:10, 0:10, 0:3]))
    )


def test_lag_is_reported_per_scenario_beside_the_humans():
    rows = _rows({"free": [None] * 4, "obstacle": [None] * 4, "obstacle_perturbed": [None] * 2})
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    human = {"free": {"mean": 46.6, "sd": 12.0}, "obstacle": {"mean": 30.0, "sd": 10.0}}
    m = summarise(table, FAILURE_CLASSES + SWEEP_FAILURES, 4 / 240, human)
    per = m["gaze_arm_lag_pct"]["per_scenario"]
    assert per["free"]["mean"] == pytest.approx(41.5)  # lags 40 + seed
    assert per["free"]["sd"] == pytest.approx(np.std([40, 41, 42, 43], ddof=1))
    assert per["free"]["human_mean"] == pytest.approx(46.6)
    assert per["obstacle_perturbed"]["mean"] == pytest.approx(40.5)
    assert per["obstacle_perturbed"]["human_mean"] == pytest.approx(30.0)  # obstacle humans
    # free: 5.1 pp from the humans; obstacle: 11.5 pp, over the 10 pp bound
    assert m["done"]["gaze_lag_like_humans"] is False
    human["obstacle"]["mean"] = 45.0
    m = summarise(table, FAILURE_CLASSES + SWEEP_FAILURES, 4 / 240, human)
    assert m["done"]["gaze_lag_like_humans"] is True
    rows = _rows({"free": [None] * 4, "obstacle": [None] * 4})
    for r, lag in zip(rows[:4], (10.0, 80.0, 20.0, 70.0), strict=True):
        r["gaze_arm_lag_pct"] = lag  # mean 45 %, sd 35 pp: too spread to be like the humans
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    m = summarise(table, FAILURE_CLASSES + SWEEP_FAILURES, 4 / 240, human)
    assert m["done"]["gaze_lag_like_humans"] is False


def test_perturbed_trials_without_a_jump_or_a_latency_fail_the_checks():
    unperturbed = _rows({"target_perturbed": [(None, 1.0, 0.8), (None, None, None)]})
    m = _summary(unperturbed)
    assert m["scenarios"]["target_perturbed"]["n_perturbed"] == 1
    assert m["done"]["every_perturbed_trial_perturbed"] is False
    assert m["done"]["replan_within_one_step"] is False  # no latency at all counts as a failure
    no_replan = _rows({"obstacle_perturbed": [(None, 1.0, 0.5), (None, None, 0.5)]})
    m = _summary(no_replan)
    assert m["done"]["every_perturbed_trial_perturbed"] is True
    assert m["done"]["replan_within_one_step"] is False
    late = _rows({"obstacle_perturbed": [(None, 2.0, 0.5)]})
    assert _summary(late)["done"]["replan_within_one_step"] is False
    free_only = _rows({"free": [None]})
    assert _summary(free_only)["done"]["replan_within_one_step"] is False


@pytest.mark.slow
def test_obstacle_on_the_path_without_handling_collides(cds):
    """The same layout as the `obstacle` scenario with obstacle handling switched off: the open
    fingers sweep through the obstacle, detected from the contacts."""
    row, _ = run_trial(
        TrialSpec("cds", "cds_no_avoidance", "obstacle", 0), TrialModels(cds), _trial_cfg()
    )
    assert row["failure"] == "obstacle_collision", row["cause"]
    assert "r_hand" in row["cause"]
    assert row["success"] is False
    assert row["via_side"] is None


def test_trials_are_deterministic_per_seed(cds):
    cfg = _trial_cfg(**{"trial.timeout_s": 0.5})
    a = run_trial(TrialSpec("cds", "cds", "obstacle", 4), TrialModels(cds), cfg)
    b = run_trial(TrialSpec("cds", "cds", "obstacle", 4), TrialModels(cds), cfg)
    np.testing.assert_array_equal(a[1]["palm"], b[1]["palm"])
    np.testing.assert_array_equal(a[1]["xi_e"], b[1]["xi_e"])
    assert a[0]["failure"] == b[0]["failure"] == "timeout"
    assert (a[0]["obstacle_x"], a[0]["target_y"]) == (b[0]["obstacle_x"], b[0]["target_y"])


@pytest.mark.slow
def test_stage_one_trial_per_scenario(models_dir, tmp_path):
    cfg = config("validate", ValidateConfig, n_trials=1, seed=0, rerun_trials=1)
    d_safety = tmp_path / "d_safety.json"
    d_safety.write_text(json.dumps(HUMAN))
    calls = []

    def map_fn(fn, items, **_):
        calls.append(len(items))
        return [fn(x) for x in items]

    side = SideOutputs(
        tmp_path / "metrics" / "validate_cds.json", rerun=tmp_path / "validate_cds.rrd"
    )
    human_lag_path = tmp_path / "human_lag.json"
    human_lag = {"free": {"mean": 46.6, "sd": 12.0}, "obstacle": {"mean": 46.3, "sd": 10.4}}
    human_lag_path.write_text(json.dumps(human_lag))
    m = run(
        models_dir, tmp_path / "trials", cfg, LAG, side, "cds", d_safety, map_fn, TARGET_LAG,
        human_lag_path,
    )  # fmt: skip
    assert calls == [4]
    table = pd.read_parquet(tmp_path / "trials" / "cds.parquet")
    timing = pd.read_parquet(tmp_path / "trials" / "timing" / "cds.parquet")
    assert set(table.columns) | set(timing.columns) == set(ROW_COLUMNS)
    assert "wall_time_s" in timing.columns and "wall_time_s" not in table.columns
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
    # perturbations: seen through the eye camera (a 30 Hz frame, delivered one frame later:
    # 2-6 control steps after the jump) and re-planned at the control step that received it
    for scenario in ("target_perturbed", "obstacle_perturbed"):
        assert by.loc[scenario, "replan_after_detection_steps"] == 1.0
        assert 2.0 <= by.loc[scenario, "replan_latency_steps"] <= 6.0
    assert by.loc["obstacle_perturbed", "via_side"] is not None
    assert math.isnan(by.loc["free", "replan_latency_steps"])
    metrics = json.loads((tmp_path / "trials" / "cds_summary.json").read_text())
    timed = json.loads((tmp_path / "trials" / "timing" / "cds_summary.json").read_text())
    assert "realtime_factor" not in metrics and "realtime_factor" in timed
    assert "wall_time_s_mean" in timed["scenarios"]["free"]
    assert not any(is_timing(k) for k in metrics["scenarios"]["free"])
    assert merge_timing(metrics, timed) == m
    head = json.loads((tmp_path / "metrics" / "validate_cds.json").read_text())
    assert head["scenarios"]["free"]["success_rate"] == 1.0
    assert head["done"] == {k: v for k, v in m["done"].items() if not is_timing(k)}
    assert split_timing(head)[1] == {}  # what dvc.lock hashes: results only
    assert metrics["d_safety_m"] == pytest.approx(0.071)
    # the robot's gaze-arm lag in the humans' definition, beside theirs (of one trial each, the
    # criterion is the campaign's: a bool, whatever its value on this test model)
    lags = m["gaze_arm_lag_pct"]["per_scenario"]
    for scenario in ("free", "obstacle"):
        assert 0.0 < by.loc[scenario, "gaze_arm_lag_pct"] < 150.0, by.loc[scenario, "cause"]
        assert lags[scenario]["human_mean"] == human_lag[scenario]["mean"]
    assert lags["target_perturbed"]["human_mean"] == human_lag["free"]["mean"]
    assert isinstance(m["done"].pop("gaze_lag_like_humans"), bool)
    timings = ("realtime_factor_median_ge_3", "plan_compute_within_control_period")
    done = {k: v for k, v in m["done"].items() if k not in timings}
    assert set(timings) <= set(timed["done"])
    assert done == {  # (the timing checks are for the benchmarks, not the tests)
        "success_ge_90pct_every_scenario": True,
        "zero_obstacle_collisions": True,
        "every_perturbed_trial_perturbed": True,
        "replan_within_one_step": True,
    }
    assert list(table["max_penetration_m"] <= 0.005) == [True] * 4
    assert table.loc[table["scenario"].str.endswith("perturbed"), "jump_time_s"].notna().all()
    for scenario in ("target_perturbed", "obstacle_perturbed"):  # every perturbed trial jumped
        s = metrics["scenarios"][scenario]
        assert s["n_perturbed"] == s["n"] == 1, s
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
    # the robot is drawn with its visual meshes, each a static child of its moving link
    meshes = [e for e in rrd if e.startswith("/obstacle_seed0/robot/r_hand/visual_")]
    assert meshes and all(rrd[e]["static"] for e in meshes)
    names = rrd_components(tmp_path / "validate_cds.rrd", meshes[0])
    assert {"Mesh3D:vertex_positions", "Mesh3D:triangle_indices"} <= names, names
    assert not any(e.endswith("/robot/r_hand") and "Boxes3D" in str(rrd[e]) for e in rrd)
    for key in ("xi_e", "xi_a", "xi_h"):
        assert rrd[f"/states/free_seed0/{key}"]["rows"] > 50
    assert "/obstacle_perturbed_seed0/perturbation" in rrd
    assert "/obstacle_seed0/gaze_ray" in rrd


@pytest.mark.parametrize("dwell", [0.08, None])
def test_the_gaze_glances_at_the_obstacle_then_goes_on_to_the_target(cds, dwell):
    """Segment 1: the gaze first fixates the obstacle (the intermediary target); with a dwell
    it leaves for the target once the camera has held the obstacle that long, while the arm
    is still in segment 1; without one it holds the obstacle until segment 2."""
    cfg = _trial_cfg(**{"trial.timeout_s": 2.5})  # an override of None means "not given"
    ctl = cfg.controller
    glance = replace(ctl.obstacle_glance, dwell_s=dwell)
    cfg = replace(cfg, controller=replace(ctl, obstacle_glance=glance))
    _, log = run_trial(TrialSpec("cds", "cds", "obstacle", 0), TrialModels(cds), cfg)
    seg1 = np.flatnonzero(log["segment"] == 1)
    assert len(seg1) > 10
    gaze, obst = log["gaze_point"][seg1], log["obstacle"][seg1]
    on_obstacle = np.linalg.norm(gaze - obst, axis=1) < 0.02
    assert on_obstacle[0]
    if dwell is None:
        assert on_obstacle.all()
        return
    left = int(np.flatnonzero(~on_obstacle)[0])  # the first segment-1 tick looking elsewhere
    np.testing.assert_allclose(gaze[left], log["target"][seg1][left], atol=0.02)
    assert (~on_obstacle[left:]).all()  # it does not come back
    dt = float(log["t"][1] - log["t"][0])
    assert left * dt >= dwell  # it fixated the obstacle first
    # the camera's error to the target shrinks during segment 1 after the gaze left
    err = np.linalg.norm(log["xi_e_target"][seg1], axis=1)
    assert err[-1] < 0.5 * err[left]
