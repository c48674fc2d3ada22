"""Safety distance: the minimum hand-obstacle distance in obstacle trials (m).

d_safety of a trial = min_t ||hand(t) - obstacle(t)|| over the clean trial, refined below the
sampling grid by a parabola through the three samples around the minimum
(:func:`analysis.lag.closest_approach_time`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis.lag import closest_approach_time


def min_obstacle_distance(samples: pd.DataFrame) -> pd.DataFrame:
    """One row per obstacle trial: trial_id, subject, d_min (m) and t_min (s since onset)."""
    rows = []
    for tid, g in samples.groupby("trial_id", sort=True):
        obstacle = g[["obstacle_x", "obstacle_y", "obstacle_z"]].to_numpy(float)
        if not np.isfinite(obstacle).all(axis=1).any():
            continue
        hand = g[["hand_x", "hand_y", "hand_z"]].to_numpy(float)
        t_min, d_min = closest_approach_time(
            g["t"].to_numpy(float), np.linalg.norm(hand - obstacle, axis=1)
        )
        rows.append(
            {"trial_id": tid, "subject": g["subject"].iloc[0], "d_min": d_min, "t_min": t_min}
        )
    return pd.DataFrame(rows, columns=["trial_id", "subject", "d_min", "t_min"])


def safety_summary(d: pd.DataFrame) -> dict[str, float]:
    """Mean and sd (ddof=1) of the per-trial minimum distance (m), its min and the trial count."""
    x = d["d_min"].dropna().to_numpy(float)
    return {
        "mean": float(x.mean()) if len(x) else float("nan"),
        "sd": float(x.std(ddof=1)) if len(x) > 1 else float("nan"),
        "min": float(x.min()) if len(x) else float("nan"),
        "n": len(x),
    }
