"""Comparison of the analysis with the synthetic generator's ground truth.

The rig (``sim.human``) stores per trial: ``gaze_lag_target`` = (t_gaze_target - t_onset) /
movement_time and, in obstacle trials, ``gaze_lag_obstacle`` = (t_gaze_obstacle - t_onset) /
(t_closest_obstacle - t_onset) (fractions; the gaze time is the first entry of the noise-free
gaze into the fixation radius), ``movement_time`` (s) and ``d_safety`` (m). The analysis is judged
on the same trials (the kept ones), so the errors are measurement errors of the pipeline, not the
sampling spread of the cohort.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from recording.reader import read_truth

TRUTH_COLUMNS = (
    "trial_id",
    "subject",
    "condition",
    "lag_target_true",
    "lag_obstacle_true",
    "movement_time_true",
    "d_safety_true",
    "subject_lag_mean_true",
)


def truth_table(truths: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """One row per trial from the rig's truth dicts (keyed by trial_id); lags in percent."""
    rows = []
    for tid, tr in truths.items():
        if not tr:
            continue
        sub = tr.get("subject_params") or {}
        rows.append(
            {
                "trial_id": str(tid),
                "lag_target_true": 100.0 * float(tr.get("gaze_lag_target", np.nan)),
                "lag_obstacle_true": 100.0 * float(tr.get("gaze_lag_obstacle", np.nan)),
                "movement_time_true": float(tr.get("movement_time", np.nan)),
                "d_safety_true": float(tr.get("d_safety", np.nan)),
                "subject_lag_mean_true": 100.0
                * float(sub.get("lag_mean_condition", sub.get("lag_mean", np.nan))),
            }
        )
    return pd.DataFrame(
        rows, columns=[c for c in TRUTH_COLUMNS if c not in ("subject", "condition")]
    )


def _err_stats(e: pd.Series) -> dict[str, float]:
    e = e.dropna()
    if not len(e):
        return {"bias": float("nan"), "rmse": float("nan"), "max_abs": float("nan"), "n": 0}
    return {
        "bias": float(e.mean()),
        "rmse": float(np.sqrt(np.mean(e**2))),
        "max_abs": float(e.abs().max()),
        "n": len(e),
    }


def compare_with_truth(
    lags: pd.DataFrame, truth: pd.DataFrame, safety: pd.DataFrame | None = None
) -> dict[str, Any]:
    """Estimated against true values.

    ``lags``: :func:`analysis.lag.trial_lags`; ``truth``: :func:`truth_table`; ``safety``:
    :func:`analysis.safety.min_obstacle_distance`. Returns ``lag_error_pp_max`` (the largest
    per-subject |mean estimated - mean true target lag|, both conditions pooled, percentage
    points), ``lag_error_pp_max_cell`` (the same per subject x condition), ``subjects`` (per
    subject: estimated, true and error), per-trial error statistics of the target lag, obstacle
    lag (pp), movement time (ms) and d_safety (mm).
    """
    d = lags.merge(truth, on="trial_id", how="inner")
    if d.empty:
        return {"available": False}
    d = d.assign(
        err_lag=d["lag_target"] - d["lag_target_true"],
        err_obs=d["lag_obstacle"] - d["lag_obstacle_true"],
        err_mt_ms=1e3 * (d["movement_time_s"] - d["movement_time_true"]),
    )
    subjects = {}
    for subj, g in d.groupby("subject", sort=True):
        est, tru = float(g["lag_target"].mean()), float(g["lag_target_true"].mean())
        subjects[str(subj)] = {
            "estimated": est,
            "true": tru,
            "error_pp": est - tru,
            "n": int(g["lag_target"].notna().sum()),
        }
    cells = {}
    for (subj, cond), g in d.groupby(["subject", "condition"], sort=True):
        est, tru = float(g["lag_target"].mean()), float(g["lag_target_true"].mean())
        cells[f"{subj}/{cond}"] = {"estimated": est, "true": tru, "error_pp": est - tru}
    out: dict[str, Any] = {
        "available": True,
        "n_trials": len(d),
        "lag_error_pp_max": float(max(abs(v["error_pp"]) for v in subjects.values())),
        "lag_error_pp_max_cell": float(max(abs(v["error_pp"]) for v in cells.values())),
        "subjects": subjects,
        "cells": cells,
        "lag_target_pp": _err_stats(d["err_lag"]),
        "lag_obstacle_pp": _err_stats(d["err_obs"]),
        "movement_time_ms": _err_stats(d["err_mt_ms"]),
    }
    if safety is not None and len(safety):
        s = safety.merge(truth, on="trial_id", how="inner")
        out["d_safety_mm"] = _err_stats(1e3 * (s["d_min"] - s["d_safety_true"]))
    return out


def _recording_path(raw_dir: Path, file: str, trial_id: str) -> Path | None:
    for p in (Path(file), raw_dir / Path(file).name, raw_dir / f"{trial_id}.mcap"):
        if str(p) and p.is_file():
            return p
    return None


def read_truths(trials: pd.DataFrame, raw_dir: Path | str | None) -> dict[str, dict[str, Any]]:
    """Truth per trial_id for the kept trials whose raw file holds a ground truth."""
    if raw_dir is None:
        return {}
    raw_dir = Path(raw_dir)
    out = {}
    for rec in trials[~trials["rejected"].astype(bool)].itertuples(index=False):
        path = _recording_path(raw_dir, str(getattr(rec, "file", "")), rec.trial_id)
        tr = read_truth(path) if path is not None else None
        if tr:
            out[str(rec.trial_id)] = tr
    return out
