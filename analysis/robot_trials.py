"""The outcomes of a campaign of robot trials: per method and scenario, the success rate, the
failure classes, clearances, gaze-arm lag, controller timing and re-plan latency, with the done
criteria of the CDS validation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from analysis import paper_values as pv
from artifacts import finite_or_none as _f

PERTURBED: tuple[str, ...] = ("target_perturbed", "obstacle_perturbed")


def _ratio(a: pd.Series, b: pd.Series) -> pd.Series:
    a, b = pd.to_numeric(a, errors="coerce"), pd.to_numeric(b, errors="coerce")
    return (a / b.where(b > 0)).replace([np.inf, -np.inf], np.nan)


def _quantiles(s: pd.Series) -> dict[str, float] | None:
    """min, 10 %, 50 %, 90 % and max of a column (None when it has no finite value)."""
    v = pd.to_numeric(s, errors="coerce").dropna()
    if not len(v):
        return None
    qs = {"min": 0.0, "p10": 0.1, "p50": 0.5, "p90": 0.9, "max": 1.0}
    return {k: float(v.quantile(q)) for k, q in qs.items()}


def _stat(s: pd.Series, fn: str) -> float | None:
    v = pd.to_numeric(s, errors="coerce").dropna()
    return _f(getattr(v, fn)()) if len(v) else None


#: per method and scenario: (key, column, aggregate); an aggregate is a pandas reduction of the
#: column's finite values, or one of :data:`_AGGREGATES`
_SCENARIO_STATS: tuple[tuple[str, str, str], ...] = (
    ("min_clearance_m_mean", "min_obstacle_clearance_m", "mean"),
    ("min_clearance_m_min", "min_obstacle_clearance_m", "min"),
    ("gaze_arm_lag_pct_mean", "gaze_arm_lag_pct", "mean"),
    ("gaze_arm_lag_pct_sd", "gaze_arm_lag_pct", "std"),
    ("gaze_arm_lag_pct_n", "gaze_arm_lag_pct", "n_valid"),
    ("gaze_arm_lag_conv_pct_mean", "gaze_arm_lag_conv_pct", "mean"),
    ("ctrl_ms_mean", "ctrl_ms_mean", "mean"),
    ("ctrl_ms_max", "ctrl_ms_max", "max"),
    ("replan_latency_steps_mean", "replan_latency_steps", "mean"),
    ("replan_latency_steps_max", "replan_latency_steps", "max"),
    ("replan_after_detection_steps_max", "replan_after_detection_steps", "max"),
    ("plan_clearance_m_min", "plan_clearance_m", "min"),
    ("n_plans_not_clear", "plan_clear", "n_false"),
    ("completion_time_s_mean", "completion_time_s", "mean"),
    ("final_arm_error_m_mean", "final_arm_error_m", "mean"),
    ("final_eye_error_px_mean", "final_eye_error_px", "mean"),
    ("final_hand_error_mean", "final_hand_error", "mean"),
    ("wall_time_s_mean", "wall_time_s", "mean"),
    ("max_penetration_m_mean", "max_penetration_m", "mean"),
    ("max_penetration_m_max", "max_penetration_m", "max"),
    ("min_clearance_m_quantiles", "min_obstacle_clearance_m", "quantiles"),
    ("n_table_contact", "table_contact_s", "n_positive"),
    ("table_contact_s_max", "table_contact_s", "max"),
    ("realtime_factor_median", "realtime_factor", "median"),
    ("realtime_factor_min", "realtime_factor", "min"),
    ("realtime_factor_cpu_median", "realtime_factor_cpu", "median"),
    ("n_perturbed", "jump_time_s", "n_valid"),
    ("plan_ms_max", "plan_ms_max", "max"),
    ("plan_ms_median", "plan_ms_max", "median"),
    ("replan_ms_max", "replan_ms_max", "max"),
)
_AGGREGATES = {
    "quantiles": _quantiles,
    "n_false": lambda s: int((s == False).sum()),  # noqa: E712
    "n_valid": lambda s: int(pd.to_numeric(s, errors="coerce").notna().sum()),
    "n_positive": lambda s: int((pd.to_numeric(s, errors="coerce") > 0).sum()),
}


def _aggregate(s: pd.Series, how: str) -> Any:
    return _AGGREGATES[how](s) if how in _AGGREGATES else _stat(s, how)


#: the human condition each scenario's gaze-arm lag is compared with (analysis.json ``lag``)
HUMAN_CONDITION = {
    "free": "free",
    "obstacle": "obstacle",
    "target_perturbed": "free",
    "obstacle_perturbed": "obstacle",
}
#: the robot's lag in these scenarios must be like the humans' (issue 11): mean within
#: ``LAG_MEAN_PP`` of theirs, sd under ``LAG_SD_PP``
LAG_SCENARIOS = ("free", "obstacle")
LAG_MEAN_PP = 10.0
LAG_SD_PP = 20.0


def _lag_beside_human(
    ours: pd.DataFrame, human: dict[str, Any] | None
) -> tuple[dict[str, Any], bool]:
    """Per scenario: the robot's gaze-arm lag (the humans' definition; mean, sd, n) beside the
    humans' of the same condition (analysis.json ``lag``, None without it), and the convergence
    lag; and whether the free and obstacle scenarios are like the humans'."""
    per, like = {}, human is not None
    for scenario, g in ours.groupby("scenario", sort=False):
        h = (human or {}).get(HUMAN_CONDITION.get(scenario, ""), {})
        mean, sd = _stat(g["gaze_arm_lag_pct"], "mean"), _stat(g["gaze_arm_lag_pct"], "std")
        per[scenario] = {
            "mean": mean,
            "sd": sd,
            "n": int(pd.to_numeric(g["gaze_arm_lag_pct"], errors="coerce").notna().sum()),
            "n_trials": len(g),
            "human_mean": _f(h.get("mean")),
            "human_sd": _f(h.get("sd")),
            "conv_mean": _stat(g["gaze_arm_lag_conv_pct"], "mean"),
        }
        if scenario in LAG_SCENARIOS:
            r = per[scenario]
            like = like and None not in (mean, sd, r["human_mean"])
            like = like and abs(mean - r["human_mean"]) <= LAG_MEAN_PP and sd < LAG_SD_PP
    return per, like and all(s in per for s in LAG_SCENARIOS)


def summarise(
    table: pd.DataFrame,
    failure_classes: tuple[str, ...],
    control_period_s: float,
    human_lag: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Per method and scenario: n, success rate, failure counts, clearance, penetration, lag,
    timing, re-plan latency and compute; the real-time factor; and the done criteria of the CDS
    validation. ``control_period_s``: the controller's period, the budget of a re-plan;
    ``human_lag``: analysis.json's ``lag`` (per condition ``mean``, ``sd``), which the robot's
    gaze-arm lag is compared with (None: not compared, the criterion fails)."""
    out: dict[str, Any] = {"scenarios": {}}
    derived = table.assign(
        realtime_factor=_ratio(table["sim_time_s"], table["wall_time_s"]),
        realtime_factor_cpu=_ratio(table["sim_time_s"], table["cpu_time_s"]),
    )
    for (method, scenario), g in derived.groupby(["method", "scenario"], sort=False):
        fails = g["failure"].dropna()
        key = scenario if method == "cds" else f"{method}/{scenario}"
        out["scenarios"][key] = {
            "method": method,
            "n": len(g),
            "success_rate": float(g["success"].mean()),
            "failures": {c: int((fails == c).sum()) for c in failure_classes},
            **{name: _aggregate(g[col], how) for name, col, how in _SCENARIO_STATS},
        }
    ours = table[table["method"] == "cds"]
    per = [v for v in out["scenarios"].values() if v["method"] == "cds"]
    perturbed = ours[ours["scenario"].isin(PERTURBED)]
    latency = pd.to_numeric(perturbed["replan_after_detection_steps"], errors="coerce")
    jumped = pd.to_numeric(perturbed["jump_time_s"], errors="coerce").notna()
    rt, rt_cpu = derived["realtime_factor"], derived["realtime_factor_cpu"]
    # compute (CPU ms) of the re-plans during the reach (the perturbations), and of the first
    # plans, made before the motion starts (they include the via-point search)
    out["plan_compute_ms"] = {
        "worst": _stat(table["replan_ms_max"], "max"),
        "median": _stat(table["replan_ms_max"], "median"),
        "first_plan_worst": _stat(table["plan_ms_max"], "max"),
        "first_plan_median": _stat(table["plan_ms_max"], "median"),
        "control_period_ms": 1e3 * control_period_s,
    }
    out["realtime_factor"] = {
        "median": _stat(rt, "median"),
        "min": _stat(rt, "min"),
        "cpu_median": _stat(rt_cpu, "median"),
        "cpu_min": _stat(rt_cpu, "min"),
    }
    per_lag, lag_like = _lag_beside_human(ours, human_lag)
    out["gaze_arm_lag_pct"] = {
        "definition": "analysis.lag (gaze entry on the target / arm arrival, from the start)",
        "paper_human_free": pv.LAG_FREE.mean,
        "per_scenario": per_lag,
    }
    out["done"] = {
        "success_ge_90pct_every_scenario": bool(per) and all(v["success_rate"] >= 0.9 for v in per),
        "zero_obstacle_collisions": int((ours["failure"] == "obstacle_collision").sum()) == 0,
        # every perturbed trial must have jumped and re-planned within one control step of the
        # camera frame that showed the jump: a perturbed trial with no latency fails the check
        # (it was not perturbed, or never re-planned), and so does a run with none at all
        "every_perturbed_trial_perturbed": bool(len(perturbed)) and bool(jumped.all()),
        "replan_within_one_step": bool(len(perturbed))
        and bool(latency.notna().all())
        and bool((latency <= 1.0).all()),
        "realtime_factor_median_ge_3": (out["realtime_factor"]["median"] or 0.0) >= 3.0,
        "plan_compute_within_control_period": (out["plan_compute_ms"]["worst"] or math.inf)
        <= 1e3 * control_period_s,
        "gaze_lag_like_humans": lag_like,
    }
    out["n_trials"] = len(table)
    return out
