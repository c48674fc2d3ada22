"""Demonstrations for learning, from the clean tables of the preprocess stage.

One demonstration per kept trial (``data/clean/samples.parquet``, 25 Hz, motion onset to grasp):
``xi_e`` (T, 2) gaze minus target (px), ``xi_a`` (T, 3) palm minus its place at the grasp (m,
table frame: the arm's attractor is where this hand grasped, not the target's centre, which a
palm cannot reach), ``xi_h`` (T, 9) hand DoF minus the grasp configuration (rad), each with its
spline velocity
``<state>_dot`` (per s); ``q`` (T, 4) the rest joints (rad,
:data:`recording.vocabulary.REST_JOINTS`); ``hand`` and ``target`` (T, 3) positions (m).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from recording.vocabulary import REST_JOINTS

PARTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "eye": ("xi_e", ("xi_e_u", "xi_e_v")),
    "arm": ("xi_a", ("xi_a_x", "xi_a_y", "xi_a_z")),
    "hand": ("xi_h", tuple(f"xi_h_{i}" for i in range(9))),
}
"""DS name -> (state name, sample columns); velocity columns insert ``_dot`` after the state."""

Demo = dict[str, Any]


def velocity_columns(part: str) -> tuple[str, ...]:
    """Sample columns of the velocity of one DS's state (``xi_e_dot_u``, ...)."""
    state, cols = PARTS[part]
    return tuple(c.replace(state, state + "_dot", 1) for c in cols)


def kept_trials(
    samples: pd.DataFrame, trials: pd.DataFrame, conditions: Sequence[str] | None = None
) -> Iterator[tuple[str, pd.DataFrame, np.ndarray]]:
    """(trial_id, samples sorted by time, t (s)) of each kept trial (of ``conditions``, or all)
    with at least 4 samples, in trial_id order."""
    kept = trials.loc[~trials["rejected"].astype(bool)]
    if conditions is not None:
        kept = kept.loc[kept["condition"].isin(conditions)]
    ids = set(kept["trial_id"].astype(str))
    for tid, g in samples.groupby("trial_id", sort=True):
        if str(tid) not in ids or len(g) < 4:
            continue
        g = g.sort_values("t")
        yield str(tid), g, g["t"].to_numpy(float)


def build_demos(samples: pd.DataFrame, trials: pd.DataFrame) -> list[Demo]:
    """One demo per kept trial with complete, finite states, in trial_id order.

    Each demo: trial_id, subject, condition, dt (s), t (T,), xi_e/xi_a/xi_h (T, d) and their
    ``_dot`` velocities, q (T, 4) rest joints (rad), hand (T, 3) and target (T, 3) (m).
    """
    demos = []
    for tid, g, t in kept_trials(samples, trials):
        demo: Demo = {
            "trial_id": str(tid),
            "subject": str(g["subject"].iloc[0]),
            "condition": str(g["condition"].iloc[0]),
            "t": t,
            "dt": float(np.median(np.diff(t))),
        }
        for part, (state, cols) in PARTS.items():
            demo[state] = g[list(cols)].to_numpy(float)
            demo[state + "_dot"] = g[list(velocity_columns(part))].to_numpy(float)
        demo["q"] = g[list(REST_JOINTS)].to_numpy(float)
        demo["hand"] = g[["hand_x", "hand_y", "hand_z"]].to_numpy(float)
        demo["target"] = g[["target_x", "target_y", "target_z"]].to_numpy(float)
        demo["xi_a"] = demo["xi_a"] - demo["xi_a"][-1]
        arrays = [demo[k] for k in ("xi_e", "xi_e_dot", "xi_a", "xi_a_dot", "xi_h", "xi_h_dot")]
        if all(np.isfinite(a).all() for a in arrays) and np.isfinite(demo["q"]).all():
            demos.append(demo)
    return demos


def stack(demos: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """The samples of ``key`` of every demo, stacked (n_samples, d)."""
    return np.vstack([d[key] for d in demos])


def part_demos(demos: Sequence[Mapping[str, Any]], part: str) -> list[dict[str, Any]]:
    """The demos of one DS as ``{"pos", "vel", "dt"}`` (the form of :mod:`models.selection`)."""
    state = PARTS[part][0]
    return [{"pos": d[state], "vel": d[state + "_dot"], "dt": d["dt"]} for d in demos]


def rest_xy(demos: Sequence[Mapping[str, Any]], frame: str) -> tuple[np.ndarray, np.ndarray]:
    """(x (n, 3), q (n, 4)) of the rest-posture model: x = palm - target (``frame="target"``)
    or the palm in the table frame (``"table"``)."""
    hand = stack(demos, "hand")
    x = hand - stack(demos, "target") if frame == "target" else hand
    return x, stack(demos, "q")
