"""The outcomes of a campaign of robot trials: per method and scenario, the success rate, the
failure classes, clearances, gaze-arm lag, controller timing and re-plan latency, with the done
criteria of the CDS validation."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from analysis import paper_values as pv


def _f(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _stat(s: pd.Series, fn: str) -> float | None:
    v = pd.to_numeric(s, errors="coerce").dropna()
    return _f(getattr(v, fn)()) if len(v) else None


def summarise(table: pd.DataFrame, failure_classes: tuple[str, ...]) -> dict[str, Any]:
    """Per method and scenario: n, success rate, failure counts, clearance, lag, timing,
    re-plan latency; and the issue's done criteria."""
    out: dict[str, Any] = {"scenarios": {}}
    for (method, scenario), g in table.groupby(["method", "scenario"], sort=False):
        fails = g["failure"].dropna()
        key = scenario if method == "cds" else f"{method}/{scenario}"
        out["scenarios"][key] = {
            "method": method,
            "n": len(g),
            "success_rate": float(g["success"].mean()),
            "failures": {c: int((fails == c).sum()) for c in failure_classes},
            "min_clearance_m_mean": _stat(g["min_obstacle_clearance_m"], "mean"),
            "min_clearance_m_min": _stat(g["min_obstacle_clearance_m"], "min"),
            "gaze_arm_lag_pct_mean": _stat(g["gaze_arm_lag_pct"], "mean"),
            "gaze_arm_lag_pct_sd": _stat(g["gaze_arm_lag_pct"], "std"),
            "ctrl_ms_mean": _stat(g["ctrl_ms_mean"], "mean"),
            "ctrl_ms_max": _stat(g["ctrl_ms_max"], "max"),
            "replan_latency_steps_mean": _stat(g["replan_latency_steps"], "mean"),
            "replan_latency_steps_max": _stat(g["replan_latency_steps"], "max"),
            "completion_time_s_mean": _stat(g["completion_time_s"], "mean"),
            "final_arm_error_m_mean": _stat(g["final_arm_error_m"], "mean"),
            "final_eye_error_px_mean": _stat(g["final_eye_error_px"], "mean"),
            "final_hand_error_mean": _stat(g["final_hand_error"], "mean"),
            "wall_time_s_mean": _stat(g["wall_time_s"], "mean"),
        }
    ours = table[table["method"] == "cds"]
    per = [v for v in out["scenarios"].values() if v["method"] == "cds"]
    lat = _stat(ours["replan_latency_steps"], "max")
    free = ours[ours["scenario"] == "free"]
    out["gaze_arm_lag_pct"] = {
        "robot_free_mean": _stat(free["gaze_arm_lag_pct"], "mean"),
        "robot_free_sd": _stat(free["gaze_arm_lag_pct"], "std"),
        "robot_all_mean": _stat(ours["gaze_arm_lag_pct"], "mean"),
        "paper_human_free": pv.LAG_FREE.mean,
    }
    out["done"] = {
        "success_ge_90pct_every_scenario": bool(per) and all(v["success_rate"] >= 0.9 for v in per),
        "zero_obstacle_collisions": int((ours["failure"] == "obstacle_collision").sum()) == 0,
        "replan_within_one_step": lat is None or lat <= 1.0,
    }
    out["n_trials"] = len(table)
    return out
