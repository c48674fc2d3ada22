"""The mixed model lag ~ condition + (1 | subject): planted effects recovered, closed forms."""

import numpy as np
import pandas as pd
import pytest
from _params import config
from analysis_fixture import FixtureCohort, make_clean_tables

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.lag import LagParams
from analysis.mixed_model import mixed_model


def _planted(n_subjects=8, n_trials=15, effect=8.0, subject_sd=5.0, noise_sd=4.0, seed=1):
    """One row per trial: lag = 45 + effect [obstacle] + u_subject + noise (percent)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n_subjects):
        u = subject_sd * rng.standard_normal()
        for cond in ("free", "obstacle"):
            for _ in range(n_trials):
                lag = 45.0 + (effect if cond == "obstacle" else 0.0) + u
                rows.append((f"S{i:02d}", cond, lag + noise_sd * rng.standard_normal()))
    return pd.DataFrame(rows, columns=["subject", "condition", "lag_target"])


def test_recovers_the_planted_condition_effect_and_variances():
    res = mixed_model(_planted(), ci_level=0.95)
    eff = res["fixed"]["obstacle"]
    # se of a within-subject difference: noise_sd * sqrt(2 / (n_subjects * n_trials)) = 0.52
    assert eff["se"] == pytest.approx(4.0 * np.sqrt(2 / 120), rel=0.25)
    assert abs(eff["estimate"] - 8.0) < 3 * eff["se"]
    assert eff["ci_low"] < 8.0 < eff["ci_high"]
    assert eff["p"] < 1e-6 and res["lrt_condition"]["p"] < 1e-6
    assert res["random"]["residual_sd"] == pytest.approx(4.0, rel=0.15)
    assert res["random"]["subject_sd"] == pytest.approx(5.0, rel=0.6)  # 8 subjects: rough
    assert 0 < res["random"]["icc"] < 1
    assert res["converged"] and not res["boundary"]
    assert (res["n"], res["n_groups"], res["reference"]) == (240, 8, "free")


def test_balanced_design_gives_the_difference_of_condition_means():
    # With a random intercept and equal trials per subject and condition, GLS = OLS: the
    # condition effect is exactly the difference of the condition means, whatever the variances.
    data = _planted(n_subjects=5, n_trials=6, effect=-3.0, seed=7)
    res = mixed_model(data)
    means = data.groupby("condition")["lag_target"].mean()
    assert res["fixed"]["obstacle"]["estimate"] == pytest.approx(
        means["obstacle"] - means["free"], abs=1e-6
    )
    assert res["fixed"]["intercept"]["estimate"] == pytest.approx(means["free"], abs=1e-4)


def test_no_effect_gives_a_non_significant_test():
    res = mixed_model(_planted(effect=0.0, seed=3))
    assert res["fixed"]["obstacle"]["p"] > 0.05
    assert res["fixed"]["obstacle"]["ci_low"] < 0 < res["fixed"]["obstacle"]["ci_high"]


def test_interval_width_follows_the_ci_level():
    data = _planted(seed=4)
    w = {}
    for lvl in (0.8, 0.95):
        eff = mixed_model(data, ci_level=lvl)["fixed"]["obstacle"]
        w[lvl] = eff["ci_high"] - eff["ci_low"]
    # Wald intervals: width proportional to the normal quantile
    assert w[0.95] / w[0.8] == pytest.approx(1.959964 / 1.281552, rel=1e-6)


def test_needs_two_subjects_and_two_conditions():
    data = _planted(n_subjects=1)
    with pytest.raises(ValueError, match="at least 2 subjects"):
        mixed_model(data)
    with pytest.raises(ValueError, match="reference condition 'none'"):
        mixed_model(_planted(), reference="none")


def test_analyze_writes_the_mixed_model_of_a_planted_obstacle_effect():
    trials, samples, truth = make_clean_tables(
        FixtureCohort(seed=2, n_trials=8, obstacle_lag_effect=0.08)
    )
    stats = config("analysis.stats", StatsConfig)
    # the fixture's trials tables have no raw-sample arrival: the tail fit on the samples
    lag = config("analysis.lag", LagParams, arm_arrival_from="samples", gaze_from="grid")
    res, _ = analyze(trials, samples, lag, stats)
    mm = res["mixed_model"]
    true = 100 * truth.groupby("condition")["gaze_lag_target"].mean()
    # the realised effect of the fixture's trials (planted 8 pp, clipped and sampled)
    assert mm["fixed"]["obstacle"]["estimate"] == pytest.approx(
        true["obstacle"] - true["free"], abs=1.0
    )
    assert mm["fixed"]["obstacle"]["p"] < 0.05
    # every trial with a lag (the fixture has no margins: an arrival fit on its search bound is
    # flagged and has none)
    n = res["n_trials"]
    assert n["analysed"] == 48 and n["lag_undetected"] <= 2
    assert sum(n["lag_flagged"].values()) >= n["lag_undetected"]
    assert mm["ci_level"] == stats.ci_level and mm["n_groups"] == 3
    assert mm["n"] == n["analysed"] - n["lag_undetected"]
