"""The two-stage cluster bootstrap of the lag per condition: seeded, covering, clustered."""

import numpy as np
import pandas as pd
import pytest

from analysis.bootstrap import cluster_bootstrap


def _cohort(rng, n_subjects=10, n_trials=8, mean=46.0, effect=0.0, subject_sd=6.0, noise_sd=9.0):
    rows = []
    for i in range(n_subjects):
        u = subject_sd * rng.standard_normal()
        for cond in ("free", "obstacle"):
            mu = mean + u + (effect if cond == "obstacle" else 0.0)
            rows += [
                (f"S{i}", cond, mu + noise_sd * rng.standard_normal()) for _ in range(n_trials)
            ]
    return pd.DataFrame(rows, columns=["subject", "condition", "lag_target"])


def test_same_seed_same_intervals_other_seed_other_draws():
    data = _cohort(np.random.default_rng(0))
    a = cluster_bootstrap(data, 500, 3, 0.95)
    assert a == cluster_bootstrap(data, 500, 3, 0.95)
    b = cluster_bootstrap(data, 500, 4, 0.95)
    assert a["conditions"]["free"]["ci_low"] != b["conditions"]["free"]["ci_low"]
    assert a["conditions"]["free"]["mean"] == b["conditions"]["free"]["mean"]  # point estimate


def test_point_estimates_are_the_pooled_trial_means():
    data = _cohort(np.random.default_rng(1), effect=5.0)
    res = cluster_bootstrap(data, 200, 0, 0.9)
    means = data.groupby("condition")["lag_target"].mean()
    for cond in ("free", "obstacle"):
        c = res["conditions"][cond]
        assert c["mean"] == pytest.approx(means[cond])
        assert c["ci_low"] < c["mean"] < c["ci_high"]
        assert c["n"] == 80 and c["n_valid"] == 200
    d = res["differences"]["obstacle - free"]
    assert d["mean"] == pytest.approx(means["obstacle"] - means["free"])
    assert (res["n_boot"], res["seed"], res["ci_level"], res["n_subjects"]) == (200, 0, 0.9, 10)


def test_intervals_cover_the_planted_mean_at_about_the_nominal_rate():
    # 80 cohorts drawn from a known population: the 90% interval of the free-condition mean
    # and of the difference should cover the planted values in most of them (percentile
    # cluster bootstraps with 10 clusters undercover a little, never by half).
    rng = np.random.default_rng(11)
    hits_mean = hits_diff = 0
    n_rep = 80
    for _ in range(n_rep):
        res = cluster_bootstrap(_cohort(rng, effect=4.0), 300, int(rng.integers(1 << 30)), 0.9)
        c, d = res["conditions"]["free"], res["differences"]["obstacle - free"]
        hits_mean += c["ci_low"] <= 46.0 <= c["ci_high"]
        hits_diff += d["ci_low"] <= 4.0 <= d["ci_high"]
    assert 0.75 <= hits_mean / n_rep <= 0.99
    assert 0.75 <= hits_diff / n_rep <= 0.99


def test_clustering_widens_the_interval_of_the_mean():
    # Strong subject effects: the cluster bootstrap's se of the mean follows the spread of the
    # subject means (sd 6 / sqrt(10) ~ 1.9), far above the naive trials-only se (~0.6).
    data = _cohort(np.random.default_rng(5), subject_sd=6.0, noise_sd=3.0)
    free = data[data["condition"] == "free"]["lag_target"]
    naive_se = free.std(ddof=1) / np.sqrt(len(free))
    res = cluster_bootstrap(data, 1000, 0, 0.95)
    subj_means = data[data["condition"] == "free"].groupby("subject")["lag_target"].mean()
    assert res["conditions"]["free"]["se"] == pytest.approx(
        subj_means.std(ddof=0) / np.sqrt(10), rel=0.2
    )
    assert res["conditions"]["free"]["se"] > 1.5 * naive_se
    # ... but the paired difference cancels the subject effect: its se is small
    assert res["differences"]["obstacle - free"]["se"] < res["conditions"]["free"]["se"] / 2


def test_a_planted_difference_excludes_zero():
    data = _cohort(np.random.default_rng(2), effect=10.0, noise_sd=4.0)
    assert cluster_bootstrap(data, 500, 0, 0.95)["differences"]["obstacle - free"]["excludes_zero"]


def test_bad_arguments_are_named():
    data = _cohort(np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_boot"):
        cluster_bootstrap(data, 1, 0, 0.95)
    with pytest.raises(ValueError, match="ci_level"):
        cluster_bootstrap(data, 100, 0, 1.5)
    with pytest.raises(ValueError, match="no finite"):
        cluster_bootstrap(data.assign(lag_target=np.nan), 100, 0, 0.95)
