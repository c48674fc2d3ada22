"""Lag detection: fixation entry, arm arrival, closest approach, and the per-trial lags."""

import numpy as np
import pytest
from _params import config
from analysis_fixture import FixtureCohort, make_clean_tables

from analysis.lag import (
    LagParams,
    arm_arrival,
    closest_approach_time,
    first_entry_time,
    summarise_lags,
    trial_lag,
    trial_lags,
)
from pipeline.config import ConfigError

# the fixture's trials tables have no raw-sample arrival: the tail fit on the samples
LAG = config("analysis.lag", LagParams, arm_arrival_from="samples", gaze_from="grid")


def _min_jerk(s):
    s = np.clip(s, 0, 1)
    return s**3 * (10 - 15 * s + 6 * s**2)


def test_first_entry_interpolates_linearly():
    t = np.arange(0, 1.0, 0.1)
    d = np.maximum(100 - 100 * t, 0)  # crosses 25 at t = 0.75
    assert first_entry_time(t, d, 25.0) == pytest.approx(0.75)


def test_first_entry_skips_a_pass_shorter_than_the_dwell():
    t = np.arange(0, 1.0, 0.04)
    d = np.full_like(t, 100.0)
    d[5] = 10.0  # one sample under: a saccade passing by (0.04..0.08 s)
    d[15:] = 5.0  # the real fixation
    assert first_entry_time(t, d, 25.0, min_dwell_s=0.08) == pytest.approx(
        t[14] + (100 - 25) / 95 * 0.04
    )
    assert first_entry_time(t, d, 25.0, min_dwell_s=0.0) < t[5]


def test_first_entry_ignores_blinks_and_reports_never():
    t = np.arange(0, 1.0, 0.04)
    d = np.full_like(t, 100.0)
    d[10:] = 5.0
    d[12:15] = np.nan  # a blink during the fixation does not break it
    assert first_entry_time(t, d, 25.0, min_dwell_s=0.2) == pytest.approx(t[9] + 75 / 95 * 0.04)
    assert np.isnan(first_entry_time(t, np.full_like(t, 100.0), 25.0))


def test_midpoint_crossing_is_between_the_samples():
    t = np.arange(0, 1.0, 0.04)
    d = np.where(t < 0.5, 200.0, 2.0)
    assert first_entry_time(t, d, 25.0, crossing="midpoint") == pytest.approx(0.5)  # 0.48|0.52


@pytest.mark.parametrize("T", [0.9, 1.2, 1.5])
def test_tail_fit_finds_the_end_of_a_minimum_jerk_reach(T):
    rng = np.random.default_rng(1)
    t = np.arange(0, T + 0.1, 0.04)  # 25 Hz; the end is between samples
    x0, xf = np.array([0.0, 0.0, 0.03]), np.array([0.05, 0.32, 0.08])
    x = x0 + (xf - x0) * _min_jerk(t / T)[:, None] + 0.0003 * rng.standard_normal((len(t), 3))
    t_end = arm_arrival(t, x - xf, method="tail")[0]
    assert t_end == pytest.approx(T, abs=0.02)
    # the speed threshold ends early, the trial end (grasp) late
    assert arm_arrival(t, x - xf, method="speed")[0] < T - 0.03
    assert arm_arrival(t, x - xf, method="grasp")[0] == pytest.approx(t[-1])


def test_closest_approach_refines_between_samples():
    t = np.arange(0, 1, 0.04)
    d = np.hypot(0.1, 0.6 * (t - 0.513))  # straight line at 0.6 m/s passing 0.1 m away
    tc, dc = closest_approach_time(t, d)
    assert tc == pytest.approx(0.513, abs=1e-9)
    assert dc == pytest.approx(0.1, abs=1e-9)


def test_trial_lags_recover_the_fixture_truth():
    trials, samples, truth = make_clean_tables(FixtureCohort(seed=3))
    lags = trial_lags(samples, trials, LAG)
    d = lags.merge(truth.drop(columns=["subject", "condition"]), on="trial_id")
    assert len(d) == len(truth)
    err = d["lag_target"] - 100 * d["gaze_lag_target"]
    assert abs(err.mean()) < 2.0 and err.abs().max() < 5.0
    per_subject = d.assign(e=err).groupby("subject")["e"].mean().abs()
    assert per_subject.max() < 2.0
    obs = d[d["condition"] == "obstacle"]
    err_o = obs["lag_obstacle"] - 100 * obs["gaze_lag_obstacle"]
    assert obs["lag_obstacle"].notna().all() and err_o.abs().mean() < 3.0
    assert d.loc[d["condition"] == "free", "lag_obstacle"].isna().all()
    mt = (d["movement_time_s"] - d["movement_time"]).abs()
    # the fixture's reaches end exactly as minimum jerk; offering the flatter end (power 4) too
    # costs some precision there (it wins by chance now and then, and ends later)
    assert mt.median() < 0.03
    lag_mj = config(
        "analysis.lag", LagParams, arm_tail_orders=[3], arm_arrival_from="samples", gaze_from="grid"
    )
    mj = trial_lags(samples, trials, lag_mj)
    mt_mj = (mj["movement_time_s"].to_numpy() - d["movement_time"].to_numpy()).__abs__()
    assert np.median(mt_mj) < 0.02


def test_rejected_trials_are_left_out():
    trials, samples, _ = make_clean_tables(FixtureCohort(n_subjects=2, n_trials=2))
    trials.loc[0, ["rejected", "reason"]] = [True, "too many gaps"]
    lags = trial_lags(samples, trials, LAG)
    assert trials.loc[0, "trial_id"] not in set(lags["trial_id"])
    assert len(lags) == len(trials) - 1


def test_summary_per_condition():
    trials, samples, truth = make_clean_tables(FixtureCohort(seed=4, movement_time_cv=0.15))
    s = summarise_lags(trial_lags(samples, trials, LAG))
    assert set(s) == {"free", "obstacle", "to_obstacle"}
    assert s["free"]["n"] == 24 and s["obstacle"]["n"] == 24
    true_cv = 100 * truth.groupby("condition")["movement_time"].agg(lambda x: x.std() / x.mean())
    for cond in ("free", "obstacle"):
        assert s[cond]["duration_cv_pct"] == pytest.approx(true_cv[cond], abs=2.0)


def test_bad_params_are_rejected():
    with pytest.raises(ConfigError, match=r"analysis\.lag\.arm_method: must be one of"):
        config("analysis.lag", LagParams, arm_method="magic")
    with pytest.raises(ConfigError, match=r"analysis\.lag\.fixation_threshold_px: must be > 0"):
        config("analysis.lag", LagParams, fixation_threshold_px=0)


def _reach_frame(t, T=1.0, gaze_land=0.45, tgt_px=(400.0, 200.0)):
    """Samples' columns of a straight minimum-jerk reach ending at T and a step of the gaze onto
    the target at ``gaze_land`` (s); t may run before 0 and past T (margins)."""
    import pandas as pd

    x0, xf = np.array([0.0, 0.0, 0.03]), np.array([0.05, 0.32, 0.08])
    hand = x0 + (xf - x0) * _min_jerk(t / T)[:, None]
    gaze = np.where((t >= gaze_land)[:, None], tgt_px, (300.0, 420.0))
    d = {"trial_id": "S01_T01_obstacle", "subject": "S01", "condition": "obstacle", "t": t}
    d.update(xi_e_u=gaze[:, 0] - tgt_px[0], xi_e_v=gaze[:, 1] - tgt_px[1])
    for i, c in enumerate("xyz"):
        d[f"xi_a_{c}"] = hand[:, i] - xf[i]
        d[f"hand_{c}"] = hand[:, i]
        d[f"obstacle_{c}"] = (0.13, 0.14, 0.09)[i]
    return pd.DataFrame(d)


def test_gaze_before_the_onset_gives_a_negative_lag_from_the_margins():
    t_all = np.arange(-1.0, 1.3, 0.04)
    df = _reach_frame(t_all)
    # the gaze lands on the obstacle 0.12 s before the motion onset
    on_obst = t_all >= -0.12
    df["gaze_obstacle_u"] = np.where(on_obst, 2.0, 150.0)
    df["gaze_obstacle_v"] = 0.0
    df.loc[t_all >= 0.4, "gaze_obstacle_u"] = 150.0
    trial, margins = df[(t_all >= 0) & (t_all <= 1.08)], df[(t_all < 0) | (t_all > 1.08)]
    lag = trial_lag(trial, LAG, margins)
    assert lag["t_gaze_obstacle"] == pytest.approx(-0.14, abs=0.021)  # between two samples
    assert lag["lag_obstacle"] < 0 and lag["lag_flags"] == ""
    # without the margin before the onset the gaze is on the obstacle at the first sample: the
    # old reading was a lag of 0; it is no lag, and says why
    for m in (margins[margins["t"] > 0], margins[margins["t"] > -0.08]):
        lag0 = trial_lag(trial, LAG, m)
        assert np.isnan(lag0["lag_obstacle"])
        assert "gaze on the obstacle since the start of the data" in lag0["lag_flags"]


def test_arm_arrival_on_its_search_bound_is_flagged_not_the_grasp():
    t = np.arange(0.0, 0.9, 0.04)  # the data end before the hand arrives (T = 1 s)
    df = _reach_frame(t)
    df[["gaze_obstacle_u", "gaze_obstacle_v", "obstacle_x", "obstacle_y", "obstacle_z"]] = np.nan
    lag = trial_lag(df, LAG)
    assert np.isnan(lag["t_arm_at_target"]) and np.isnan(lag["lag_target"])
    assert "arm arrival fit on its search bound at the end" in lag["lag_flags"]
    # with the hand at rest after the grasp in the margins, the arrival is found
    t_m = np.arange(0.0, 1.3, 0.04)
    full = _reach_frame(t_m)
    full[["gaze_obstacle_u", "gaze_obstacle_v", "obstacle_x", "obstacle_y", "obstacle_z"]] = np.nan
    ok = trial_lag(full[t_m <= 1.0], LAG, full[t_m > 1.0])
    assert ok["t_arm_at_target"] == pytest.approx(1.0, abs=0.01) and ok["lag_flags"] == ""


def test_grasp_and_speed_methods_end_at_the_grasp_not_at_the_margins():
    t_m = np.arange(-0.4, 1.4, 0.04)
    full = _reach_frame(t_m)
    full[["gaze_obstacle_u", "gaze_obstacle_v", "obstacle_x", "obstacle_y", "obstacle_z"]] = np.nan
    trial, margins = full[(t_m >= 0) & (t_m <= 1.08)], full[(t_m < 0) | (t_m > 1.08)]
    lag = config("analysis.lag", LagParams, arm_method="grasp")
    assert trial_lag(trial, lag, margins)["t_arm_at_target"] == pytest.approx(1.08, abs=1e-9)
    speed = config("analysis.lag", LagParams, arm_method="speed")
    assert trial_lag(trial, speed, margins)["t_arm_at_target"] < 1.0
