"""Two-way ANOVA: against sums of squares computed by definition, and planted effects."""

import numpy as np
import pandas as pd
import pytest
from _params import config
from analysis_fixture import FixtureCohort, make_clean_tables
from scipy import stats

from analysis.anova import balanced_two_way_ss, two_way_anova
from analysis.lag import LagParams, trial_lags

# the fixture's trials tables have no raw-sample arrival: the tail fit on the samples
LAG = config("analysis.lag", LagParams, arm_arrival_from="samples", gaze_from="grid")


def _balanced(rng, a=3, b=2, n=8, eff_a=(0.0, 4.0, 8.0), eff_b=(0.0, 0.0), sd=5.0):
    y = (
        np.asarray(eff_a)[:, None, None]
        + np.asarray(eff_b)[None, :, None]
        + sd * rng.standard_normal((a, b, n))
        + 45.0
    )
    rows = [
        {"subject": f"S{i + 1:02d}", "obstacle": ("free", "obstacle")[j], "lag": y[i, j, k]}
        for i in range(a)
        for j in range(b)
        for k in range(n)
    ]
    return y, pd.DataFrame(rows)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_anova_matches_sums_of_squares_by_definition(seed):
    y, df = _balanced(np.random.default_rng(seed))
    res = two_way_anova(df)
    ss = balanced_two_way_ss(y)
    tab = res["table"]
    assert res["ss_type"] == 2
    for name, key in (
        ("subject", "A"),
        ("obstacle", "B"),
        ("interaction", "AB"),
        ("residual", "E"),
    ):
        assert tab[name]["sum_sq"] == pytest.approx(ss[key], rel=1e-9)
        assert tab[name]["df"] == ss[f"df_{key}"]
    ms_e = ss["E"] / ss["df_E"]
    for name, key in (("subject", "A"), ("obstacle", "B"), ("interaction", "AB")):
        F = ss[key] / ss[f"df_{key}"] / ms_e
        assert tab[name]["F"] == pytest.approx(F, rel=1e-9)
        assert tab[name]["p"] == pytest.approx(stats.f.sf(F, ss[f"df_{key}"], ss["df_E"]), rel=1e-7)
        assert tab[name]["partial_eta_sq"] == pytest.approx(ss[key] / (ss[key] + ss["E"]))
    # the partition is complete: the SS add up to the total SS
    total = np.sum((y - y.mean()) ** 2)
    assert ss["A"] + ss["B"] + ss["AB"] + ss["E"] == pytest.approx(total)


def test_assumption_checks_and_tukey():
    _, df = _balanced(np.random.default_rng(5), eff_a=(0.0, 0.0, 15.0))
    res = two_way_anova(df)
    assert res["shapiro"]["p"] > 0.01  # Gaussian residuals
    # Brown-Forsythe-Levene by definition: a one-way ANOVA of the absolute deviations from
    # each cell's median, over the 6 subject x obstacle cells
    z = [
        np.abs(c - np.median(c))
        for c in (g.lag.to_numpy() for _, g in df.groupby(["subject", "obstacle"]))
    ]
    k, n = len(z), sum(len(c) for c in z)
    zbar = np.concatenate(z).mean()
    between = sum(len(c) * (c.mean() - zbar) ** 2 for c in z) / (k - 1)
    within = sum(((c - c.mean()) ** 2).sum() for c in z) / (n - k)
    assert res["levene"]["W"] == pytest.approx(between / within, rel=1e-9)
    assert res["levene"]["p"] == pytest.approx(stats.f.sf(between / within, k - 1, n - k))
    assert res["levene"]["p"] > 0.05  # equal variances planted
    pairs = {(p["group1"], p["group2"]): p for p in res["tukey"]}
    assert set(pairs) == {("S01", "S02"), ("S01", "S03"), ("S02", "S03")}
    assert not pairs[("S01", "S02")]["reject"]
    assert pairs[("S01", "S03")]["reject"] and pairs[("S02", "S03")]["reject"]
    assert pairs[("S01", "S03")]["meandiff"] == pytest.approx(
        df.loc[df.subject == "S03", "lag"].mean() - df.loc[df.subject == "S01", "lag"].mean()
    )


def test_levene_detects_unequal_variances():
    rng = np.random.default_rng(6)
    _, df = _balanced(rng, n=20)
    df.loc[df.obstacle == "obstacle", "lag"] = 45 + 25 * rng.standard_normal(60)
    assert two_way_anova(df)["levene"]["p"] < 0.01


def test_unbalanced_design_uses_type_ii():
    _, df = _balanced(np.random.default_rng(7))
    res = two_way_anova(df.drop(index=[0, 1, 2, 20]))
    assert res["n"] == len(df) - 4
    assert res["table"]["residual"]["df"] == len(df) - 4 - 6


def test_needs_two_levels_of_each_factor():
    _, df = _balanced(np.random.default_rng(0))
    with pytest.raises(ValueError, match="both conditions"):
        two_way_anova(df[df.obstacle == "free"])


@pytest.mark.parametrize("seed", [11, 12])
def test_fixture_cohort_subject_effect_but_no_obstacle_effect(seed):
    trials, samples, _ = make_clean_tables(FixtureCohort(seed=seed, n_trials=8))
    lags = trial_lags(samples, trials, LAG)
    res = two_way_anova(lags.assign(obstacle=lags["condition"]), value="lag_target")
    assert res["table"]["subject"]["p"] < 0.05
    assert res["table"]["obstacle"]["p"] > 0.05


@pytest.mark.parametrize("seed", [21, 22])
def test_fixture_cohort_with_an_obstacle_effect(seed):
    trials, samples, _ = make_clean_tables(
        FixtureCohort(seed=seed, obstacle_lag_effect=0.08, subject_lag_means=(0.45, 0.45, 0.45))
    )
    lags = trial_lags(samples, trials, LAG)
    res = two_way_anova(lags.assign(obstacle=lags["condition"]), value="lag_target")
    assert res["table"]["obstacle"]["p"] < 0.05
    assert res["table"]["subject"]["p"] > 0.01
