"""Joint effort: amplitude of each IMU joint's motion per trial, and the obstacle effect per joint.

Effort of joint j in a trial = max_t q_j(t) - min_t q_j(t) (rad) over the clean trial (onset to
grasp). The obstacle effect on each joint is tested with one of:

* ``"welch"``: Welch's two-sample t-test (unequal variances), obstacle vs free;
* ``"mannwhitney"``: two-sided Mann-Whitney U test;
* ``"anova"``: a subject-blocked additive ANOVA ``amp ~ C(subject) + C(obstacle)``, F of the
  obstacle term (removes between-subject differences in arm size and style).

The per-joint p-values are corrected for multiple comparisons with Holm's step-down method
(family-wise error rate ``alpha``); the joints whose corrected p is below ``alpha`` are the joints
the obstacle changes, i.e. the rest-posture joints the robot controller uses later.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

EFFORT_TESTS = ("welch", "mannwhitney", "anova")


def joint_amplitudes(samples: pd.DataFrame, joints: Sequence[str]) -> pd.DataFrame:
    """One row per trial: trial_id, subject, condition and the amplitude (rad) of each joint."""
    g = samples.groupby("trial_id", sort=True)
    amp = g[list(joints)].max() - g[list(joints)].min()
    ids = g[["subject", "condition"]].first()
    return ids.join(amp).reset_index()


def _holm(p: np.ndarray) -> np.ndarray:
    """Holm step-down adjusted p-values (NaN entries are kept out of the family)."""
    out = np.full_like(p, np.nan, dtype=float)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    if m == 0:
        return out
    order = ok[np.argsort(p[ok])]
    adj = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out[order] = np.minimum(adj, 1.0)
    return out


def _test(amp: pd.DataFrame, joint: str, test: str) -> tuple[float, float]:
    x = amp.loc[amp["condition"] == "obstacle", joint].dropna().to_numpy(float)
    y = amp.loc[amp["condition"] == "free", joint].dropna().to_numpy(float)
    if len(x) < 2 or len(y) < 2:
        return float("nan"), float("nan")
    if np.ptp(np.r_[x, y]) == 0:
        return 0.0, 1.0
    if test == "welch":
        r = stats.ttest_ind(x, y, equal_var=False)
        return float(r.statistic), float(r.pvalue)
    if test == "mannwhitney":
        r = stats.mannwhitneyu(x, y, alternative="two-sided")
        return float(r.statistic), float(r.pvalue)
    if test == "anova":
        import statsmodels.formula.api as smf
        from statsmodels.stats.anova import anova_lm

        d = pd.DataFrame(
            {
                "y": amp[joint].to_numpy(float),
                "subject": amp["subject"].astype(str),
                "obstacle": amp["condition"].astype(str),
            }
        ).dropna()
        if d["subject"].nunique() < 2:
            fit = smf.ols("y ~ C(obstacle)", data=d).fit()
        else:
            fit = smf.ols("y ~ C(subject) + C(obstacle)", data=d).fit()
        row = anova_lm(fit, typ=2).loc["C(obstacle)"]
        return float(row["F"]), float(row["PR(>F)"])
    raise ValueError(f"unknown effort test {test!r}; choose from {EFFORT_TESTS}")


def effort_table(
    samples: pd.DataFrame, joints: Sequence[str], test: str = "welch", alpha: float = 0.05
) -> dict[str, Any]:
    """Per joint: mean and sd of the amplitude per condition (rad), the test statistic, the raw and
    Holm-corrected p-values and whether the obstacle changes it; ``joints_differ`` lists those
    joints (in ``joints`` order).
    """
    if test not in EFFORT_TESTS:
        raise ValueError(f"unknown effort test {test!r}; choose from {EFFORT_TESTS}")
    amp = joint_amplitudes(samples, joints)
    stat = np.empty(len(joints))
    p = np.empty(len(joints))
    for k, j in enumerate(joints):
        stat[k], p[k] = _test(amp, j, test)
    p_holm = _holm(p)
    rows = {}
    for k, j in enumerate(joints):
        row: dict[str, Any] = {}
        for cond in ("free", "obstacle"):
            v = amp.loc[amp["condition"] == cond, j].dropna()
            row[f"{cond}_mean"] = float(v.mean()) if len(v) else float("nan")
            row[f"{cond}_sd"] = float(v.std(ddof=1)) if len(v) > 1 else float("nan")
        row.update(
            statistic=float(stat[k]),
            p=float(p[k]),
            p_holm=float(p_holm[k]),
            differs=bool(np.isfinite(p_holm[k]) and p_holm[k] < alpha),
        )
        rows[j] = row
    return {
        "test": test,
        "correction": "holm",
        "alpha": float(alpha),
        "joints": rows,
        "joints_differ": [j for j in joints if rows[j]["differs"]],
    }
