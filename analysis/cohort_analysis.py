"""The analysis of one cohort (Lukic et al., section III): lags, ANOVA, effort, safety distance.

:func:`analyze` takes the clean tables (and, for a synthetic cohort, the generator's truth per
trial) and returns the nested result that the analyze stage writes as ``analysis.json``, with the
per-trial table beside it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import pandas as pd

from analysis.anova import two_way_anova
from analysis.bootstrap import cluster_bootstrap
from analysis.effort import effort_table
from analysis.lag import LagParams, summarise_lags, trial_lags
from analysis.mixed_model import mixed_model
from analysis.safety import min_obstacle_distance, safety_summary
from analysis.truth import compare_with_truth, truth_table
from artifacts.checks import check_fields
from recording.vocabulary import IMU_JOINTS


@dataclass(frozen=True)
class StatsConfig:
    """``params.yaml`` ``analysis.stats``: ``alpha`` (significance level of the ANOVA decisions,
    the effort tests after Holm correction and Tukey HSD), ``effort_test`` (joint-effort test),
    ``ci_level`` (confidence level of the mixed model's Wald intervals and of the bootstrap
    intervals), ``n_boot`` and ``bootstrap_seed`` (cluster-bootstrap replicates and their seed).
    """

    alpha: float
    effort_test: Literal["welch", "mannwhitney", "anova"]
    ci_level: float
    n_boot: int
    bootstrap_seed: int

    def __post_init__(self) -> None:
        checks = (
            (0 < self.alpha < 0.5, "alpha", "must be in (0, 0.5)"),
            (0.5 <= self.ci_level < 1, "ci_level", "must be in [0.5, 1)"),
            (100 <= self.n_boot <= 1_000_000, "n_boot", "must be in [100, 1000000]"),
            (self.bootstrap_seed >= 0, "bootstrap_seed", "must be >= 0"),
        )
        check_fields(self, checks)


def _anova_section(res: Mapping[str, Any], alpha: float) -> dict[str, Any]:
    out: dict[str, Any] = {
        "ss_type": res["ss_type"],
        "model": res["model"],
        "n": res["n"],
    }
    for name, row in res["table"].items():
        out[name] = dict(row)
        if "p" in row:
            out[name]["significant"] = bool(row["p"] < alpha)
    out["shapiro"] = res["shapiro"]
    out["levene"] = res["levene"]
    out["tukey"] = {
        f"{p['group1']}-{p['group2']}": {k: p[k] for k in p if k not in ("group1", "group2")}
        for p in res["tukey"]
    }
    return out


def _random_subject_sections(with_lag: pd.DataFrame, stats: StatsConfig) -> dict[str, Any]:
    """The mixed model and the cluster bootstrap of the target lag (either may be unavailable,
    with the reason, when the design cannot support it)."""
    out: dict[str, Any] = {}
    try:
        out["mixed_model"] = mixed_model(with_lag, "lag_target", "free", stats.ci_level)
    except ValueError as exc:
        out["mixed_model"] = {"available": False, "reason": str(exc)}
    try:
        out["bootstrap"] = cluster_bootstrap(
            with_lag, stats.n_boot, stats.bootstrap_seed, stats.ci_level, "lag_target", "free"
        )
    except ValueError as exc:
        out["bootstrap"] = {"available": False, "reason": str(exc)}
    return out


def _flag_counts(flags: pd.Series) -> dict[str, int]:
    """How many trials carry each lag flag (the reason a lag figure is missing)."""
    out: dict[str, int] = {}
    for text in flags.fillna(""):
        for f in filter(None, str(text).split("; ")):
            out[f] = out.get(f, 0) + 1
    return dict(sorted(out.items()))


def analyze(
    trials: pd.DataFrame,
    samples: pd.DataFrame,
    lag: LagParams,
    stats: StatsConfig,
    truths: Mapping[str, Mapping[str, Any]] | None = None,
    margins: pd.DataFrame | None = None,
    gaze: pd.DataFrame | None = None,
) -> tuple[dict[str, Any], pd.DataFrame]:
    """The whole analysis of one cohort: ``(analysis dict, per-trial table)``.

    ``truths``: the rig's truth dict per trial_id (synthetic cohorts) or None; ``margins``: the
    samples before the onset and after the grasp (``margins.parquet``) or None; ``gaze``: the
    gaze at the eye tracker's samples (``gaze.parquet``) or None.
    """
    lags = trial_lags(samples, trials, lag, margins, gaze)
    if lags.empty:
        raise ValueError("no kept trial with samples to analyse")
    safety = min_obstacle_distance(samples)
    lags = lags.merge(
        safety[["trial_id", "d_min"]].rename(columns={"d_min": "d_safety"}),
        on="trial_id",
        how="left",
    )
    kept_samples = samples[samples["trial_id"].isin(lags["trial_id"])]
    lag_summary = summarise_lags(lags)
    result: dict[str, Any] = {
        "n_trials": {
            "total": len(trials),
            "rejected": int(trials["rejected"].astype(bool).sum()),
            "analysed": len(lags),
            "lag_undetected": int(lags["lag_target"].isna().sum()),
            "lag_flagged": _flag_counts(lags["lag_flags"]),
        },
        "lag": lag_summary,
    }
    with_lag = lags.dropna(subset=["lag_target"]).assign(obstacle=lambda d: d["condition"])
    result["anova"] = _anova_section(two_way_anova(with_lag, value="lag_target"), stats.alpha)
    result.update(_random_subject_sections(with_lag, stats))
    joints = [j for j in IMU_JOINTS if j in samples.columns]
    result["effort"] = effort_table(kept_samples, joints, test=stats.effort_test, alpha=stats.alpha)
    result["d_safety"] = safety_summary(safety[safety["trial_id"].isin(lags["trial_id"])])
    if truths:
        tt = truth_table(truths)
        comp = compare_with_truth(lags, tt, safety)
        if comp.get("available"):
            gens = sorted({str(t.get("generator", "unknown")) for t in truths.values() if t})
            result["truth"] = {"generator": ", ".join(gens), **comp}
            lags = lags.merge(tt, on="trial_id", how="left")
    result["params"] = {
        **dataclasses.asdict(lag),
        **dataclasses.asdict(stats),
    }
    return result, lags
