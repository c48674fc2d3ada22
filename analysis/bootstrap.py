"""Cluster bootstrap of the mean eye-arm lag per condition: subjects, then trials within subjects.

Trials of one subject are not independent (each subject has their own mean lag: the ANOVA's
subject effect), so resampling trials alone would understate the uncertainty of a cohort mean.
The two-stage (hierarchical) bootstrap of Davison & Hinkley (1997, section 3.8) resamples what
was sampled: each replicate draws ``n_subjects`` subjects with replacement, then, for each drawn
subject and condition, as many of that subject's trials with replacement as it has. The same
subject draw is used for every condition of a replicate, so the difference between conditions
keeps its within-subject pairing. The statistic is the mean over the drawn trials (the pooled
trial mean of ``analysis.json`` ``lag.<condition>.mean``); the interval is the percentile interval
at ``ci_level``.

With very few subjects the subject stage has few distinct outcomes (3 subjects: 10 multisets),
so the interval is coarse and its coverage can fall short of the nominal level; it is reported
beside the mixed model, not instead of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

METHOD = (
    "two-stage cluster bootstrap: subjects with replacement, then each drawn subject's trials "
    "with replacement (per condition); percentile intervals"
)
_CHUNK = 250
"""Replicates drawn per block (bounds the memory of large cohorts; part of the random stream)."""


def _padded(values: pd.DataFrame, subjects: Sequence[str], cond: str) -> tuple[np.ndarray, ...]:
    """(subjects, max trials) values and per-subject counts of one condition."""
    sub = values[values["condition"] == cond]
    by = {s: g.to_numpy(float) for s, g in sub.groupby("subject", sort=False)["value"]}
    groups = [by.get(s, np.empty(0)) for s in subjects]
    counts = np.array([len(g) for g in groups])
    pad = np.zeros((len(subjects), max(1, counts.max())))
    for i, g in enumerate(groups):
        pad[i, : len(g)] = g
    return pad, counts


def _replicate_means(
    pad: np.ndarray, counts: np.ndarray, drawn: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Mean of each replicate's drawn trials; ``drawn`` (n_rep, n_subjects) subject indices."""
    n_rep, n_subj = drawn.shape
    n = counts[drawn]  # (n_rep, n_subj) trials of each drawn subject
    u = rng.random((n_rep, n_subj, pad.shape[1]))
    pick = np.minimum((u * n[..., None]).astype(int), pad.shape[1] - 1)
    vals = pad[drawn[..., None], pick]
    mask = np.arange(pad.shape[1])[None, None, :] < n[..., None]
    total = mask.sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, (vals * mask).sum(axis=(1, 2)) / total, np.nan)


def _interval(point: float, reps: np.ndarray, ci_level: float, n: int) -> dict[str, Any]:
    ok = reps[np.isfinite(reps)]
    lo, hi = (
        np.percentile(ok, [50 * (1 - ci_level), 50 * (1 + ci_level)]) if len(ok) else (np.nan,) * 2
    )
    return {
        "mean": point,
        "ci_low": float(lo),
        "ci_high": float(hi),
        "se": float(np.std(ok, ddof=1)) if len(ok) > 1 else float("nan"),
        "n": n,
        "n_valid": len(ok),
    }


def cluster_bootstrap(
    lags: pd.DataFrame,
    n_boot: int,
    seed: int,
    ci_level: float,
    value: str = "lag_target",
    reference: str = "free",
) -> dict[str, Any]:
    """Percentile intervals of the mean ``value`` per condition and of each condition's
    difference from ``reference``, from ``n_boot`` two-stage cluster-bootstrap replicates drawn
    from ``numpy.random.default_rng(seed)``.

    Returns ``method``, ``n_boot``, ``seed``, ``ci_level``, ``n_subjects``, ``conditions`` (per
    condition ``mean``, ``ci_low``, ``ci_high``, ``se``, ``n``, ``n_valid`` replicates) and
    ``differences`` (``"<condition> - <reference>"``: the same, with ``excludes_zero``).
    """
    if n_boot < 2:
        raise ValueError(f"n_boot: must be >= 2, got {n_boot}")
    if not 0 < ci_level < 1:
        raise ValueError(f"ci_level: must be in (0, 1), got {ci_level}")
    values = pd.DataFrame(
        {
            "value": pd.to_numeric(lags[value], errors="coerce").to_numpy(float),
            "subject": lags["subject"].astype(str).to_numpy(),
            "condition": lags["condition"].astype(str).to_numpy(),
        }
    ).dropna()
    if values.empty:
        raise ValueError(f"bootstrap: no finite {value!r} to resample")
    subjects = sorted(values["subject"].unique())
    conditions = sorted(values["condition"].unique())
    padded = {c: _padded(values, subjects, c) for c in conditions}
    rng = np.random.default_rng(seed)
    reps: dict[str, list[np.ndarray]] = {c: [] for c in conditions}
    for start in range(0, n_boot, _CHUNK):
        drawn = rng.integers(0, len(subjects), size=(min(_CHUNK, n_boot - start), len(subjects)))
        for c in conditions:
            reps[c].append(_replicate_means(*padded[c], drawn, rng))
    means = {c: np.concatenate(reps[c]) for c in conditions}
    point = {c: float(values.loc[values["condition"] == c, "value"].mean()) for c in conditions}
    count = {c: int((values["condition"] == c).sum()) for c in conditions}
    out: dict[str, Any] = {
        "method": METHOD,
        "value": value,
        "n_boot": n_boot,
        "seed": seed,
        "ci_level": ci_level,
        "n_subjects": len(subjects),
        "conditions": {c: _interval(point[c], means[c], ci_level, count[c]) for c in conditions},
        "differences": {},
    }
    if reference in conditions:
        for c in conditions:
            if c == reference:
                continue
            d = _interval(
                point[c] - point[reference],
                means[c] - means[reference],
                ci_level,
                count[c] + count[reference],
            )
            d["excludes_zero"] = bool(d["ci_low"] > 0 or d["ci_high"] < 0)
            out["differences"][f"{c} - {reference}"] = d
    return out
