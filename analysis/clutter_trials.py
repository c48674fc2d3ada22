"""Outcomes of the grasping-in-clutter experiment (Kroemer et al., section 3.2 and Fig. 6).

Per seed of scenes and per method: the number of trials, the success rate, each failure class
(count and share of the trials) beside the paper's, the robot-obstacle clearance and the trial
timing; the ablations; and the done criteria of the experiment (the ECVD-DMP succeeds in at
least the paper's share of the trials, with no obstacle collision, on every seed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from analysis import paper_values as pv


def _f(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def method_summary(g: pd.DataFrame, failures: Sequence[str]) -> dict[str, Any]:
    """Success, failure classes, clearance and timing of one method's trials."""
    n = len(g)
    fails = g["failure"].dropna()
    counts = {c: int((fails == c).sum()) for c in failures}
    sim = pd.to_numeric(g["sim_time_s"], errors="coerce")
    wall = pd.to_numeric(g["wall_time_s"], errors="coerce")
    clearance = pd.to_numeric(g["min_obstacle_clearance_m"], errors="coerce").dropna()
    return {
        "n": n,
        "n_success": int(g["success"].sum()),
        "success_rate": float(g["success"].mean()) if n else None,
        "failures": counts,
        "failure_rates": {c: (k / n if n else None) for c, k in counts.items()},
        "min_clearance_m_median": _f(clearance.median()) if len(clearance) else None,
        "sim_time_s_mean": _f(sim.mean()),
        "wall_time_s_mean": _f(wall.mean()),
    }


def paper_row(method: str) -> dict[str, Any] | None:
    """The paper's figures for a method (shares of the trials), None where it gives none."""
    if method not in pv.KROEMER_SUCCESS:
        return None
    out: dict[str, Any] = {"success_rate": pv.KROEMER_SUCCESS[method].mean / 100.0}
    for c, v in pv.KROEMER_FAILURES.get(method, {}).items():
        out[f"{c}_rate"] = v.mean / 100.0
    if method == "dmp":
        out["mostly"] = pv.KROEMER_DMP_MOSTLY
    out["n"] = pv.KROEMER_N_TRIALS
    return out


def summarise(
    table: pd.DataFrame,
    failures: Sequence[str],
    methods: Sequence[str],
    ablations: Sequence[str],
    proposed: str = "ecvd_dmp",
) -> dict[str, Any]:
    """The metrics of the experiment (module docstring) from its trials table."""
    out: dict[str, Any] = {"seeds": {}, "ablations": {}, "paper": {}}
    for seed, gs in table.groupby("seed", sort=True):
        key = str(int(seed))
        out["seeds"][key] = {
            m: method_summary(gs[gs["method"] == m], failures)
            for m in methods
            if (gs["method"] == m).any()
        }
        abl = {
            m: method_summary(gs[gs["method"] == m], failures)
            for m in ablations
            if (gs["method"] == m).any()
        }
        if abl:
            out["ablations"][key] = abl
    for m in methods:
        row = paper_row(m)
        if row is not None:
            out["paper"][m] = row
    target = pv.KROEMER_SUCCESS[proposed].mean / 100.0
    per_seed = {seed: s[proposed] for seed, s in out["seeds"].items() if proposed in s}
    out["done"] = {
        "target_success_rate": target,
        "per_seed": {
            seed: {
                "success_rate": s["success_rate"],
                "obstacle_collisions": s["failures"].get("obstacle_collision", 0),
                "ok": (s["success_rate"] or 0.0) >= target - 1e-9
                and s["failures"].get("obstacle_collision", 0) == 0,
            }
            for seed, s in per_seed.items()
        },
    }
    out["done"]["all_seeds_ok"] = bool(per_seed) and all(
        v["ok"] for v in out["done"]["per_seed"].values()
    )
    sim = pd.to_numeric(table["sim_time_s"], errors="coerce")
    wall = pd.to_numeric(table["wall_time_s"], errors="coerce")
    out["timing"] = {
        "n_trials": len(table),
        "trial_wall_s_mean": _f(wall.mean()),
        "trial_sim_s_mean": _f(sim.mean()),
        "real_time_factor": _f(sim.sum() / wall.sum()) if wall.sum() > 0 else None,
    }
    return out
