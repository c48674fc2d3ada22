"""Figures of the report. Plot functions take a matplotlib axis and data, and draw nothing else.

Fig. 2 of Lukic et al.: distances to the target (a: obstacle, b: free trials) and to the obstacle
(c) of the gaze and of the arm (hand centre) over the normalised time s in [0, 1] (onset to grasp).
Gaze distances are in px and arm distances in m, so each trial's distance is divided by its value
at s = 0 (1 = the starting distance, 0 = on the object); the figures show the mean over trials and
a band of +- 1 sd per condition.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
import pandas as pd

GAZE_COLOUR = "#d95f02"
ARM_COLOUR = "#1b9e77"
CONDITION_COLOURS = {"free": "#7570b3", "obstacle": "#e7298a"}


def distance_profiles(
    samples: pd.DataFrame, condition: str, reference: str = "target", n_points: int = 101
) -> dict[str, np.ndarray]:
    """Normalised gaze and arm distance to ``reference`` ("target" or "obstacle") on an s grid.

    Returns ``s`` (n_points,), ``gaze`` and ``arm`` (n_trials, n_points) normalised distances
    (NaN where a trial has no data, e.g. blinks), and their ``*_mean`` / ``*_sd`` over trials.
    """
    if reference not in ("target", "obstacle"):
        raise ValueError(f"reference must be 'target' or 'obstacle', got {reference!r}")
    grid = np.linspace(0.0, 1.0, n_points)
    sub = samples[samples["condition"] == condition]
    gaze_rows, arm_rows = [], []
    for _, g in sub.groupby("trial_id", sort=True):
        g = g.sort_values("s")
        s = g["s"].to_numpy(float)
        if reference == "target":
            dg = np.hypot(g["xi_e_u"].to_numpy(float), g["xi_e_v"].to_numpy(float))
            da = np.linalg.norm(g[["xi_a_x", "xi_a_y", "xi_a_z"]].to_numpy(float), axis=1)
        else:
            dg = np.hypot(
                g["gaze_obstacle_u"].to_numpy(float), g["gaze_obstacle_v"].to_numpy(float)
            )
            rel = g[["hand_x", "hand_y", "hand_z"]].to_numpy(float) - g[
                ["obstacle_x", "obstacle_y", "obstacle_z"]
            ].to_numpy(float)
            da = np.linalg.norm(rel, axis=1)
        rows = []
        for d in (dg, da):
            ok = np.isfinite(d)
            if ok.sum() < 2 or not np.isfinite(d[0]) or d[0] <= 0:
                rows.append(np.full(n_points, np.nan))
                continue
            r = np.interp(grid, s[ok], d[ok] / d[0])
            # blinks: no interpolation across gaps longer than two samples
            gaps = np.diff(s[ok]) > 2.5 * np.median(np.diff(s))
            for i in np.flatnonzero(gaps):
                r[(grid > s[ok][i]) & (grid < s[ok][i + 1])] = np.nan
            rows.append(r)
        gaze_rows.append(rows[0])
        arm_rows.append(rows[1])
    gaze = np.array(gaze_rows).reshape(-1, n_points)
    arm = np.array(arm_rows).reshape(-1, n_points)
    out = {"s": grid, "gaze": gaze, "arm": arm}
    for name, x in (("gaze", gaze), ("arm", arm)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN
            out[f"{name}_mean"] = np.nanmean(x, axis=0) if len(x) else np.full(n_points, np.nan)
            out[f"{name}_sd"] = np.nanstd(x, axis=0, ddof=1) if len(x) > 1 else np.zeros(n_points)
    return out


def plot_profiles(
    ax, profiles: Mapping[str, np.ndarray], title: str, lag_pct: float | None = None
) -> None:
    """Fig. 2 panel: mean +- sd band of the normalised gaze and arm distances over s."""
    s = profiles["s"]
    for name, colour, label in (("gaze", GAZE_COLOUR, "gaze"), ("arm", ARM_COLOUR, "arm")):
        m, sd = profiles[f"{name}_mean"], profiles[f"{name}_sd"]
        ax.plot(s, m, color=colour, lw=2, label=f"{label} (n={profiles[name].shape[0]})")
        ax.fill_between(s, m - sd, m + sd, color=colour, alpha=0.25, lw=0)
    if lag_pct is not None and np.isfinite(lag_pct):
        ax.axvline(lag_pct / 100.0, color="0.3", ls="--", lw=1, label=f"mean lag {lag_pct:.1f}%")
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.05, 1.3)
    ax.set_xlabel("normalised time s (onset to grasp)")
    ax.set_ylabel("distance / distance at onset")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)


def plot_lags(ax, lags: pd.DataFrame, column: str = "lag_target") -> None:
    """Per-trial lags (percent) by subject and condition, with the cell means."""
    subjects = sorted(lags["subject"].unique())
    width = 0.35
    rng = np.random.default_rng(0)  # fixed jitter, identical figures for identical data
    for k, cond in enumerate(("free", "obstacle")):
        for i, subj in enumerate(subjects):
            v = lags.loc[(lags["subject"] == subj) & (lags["condition"] == cond), column]
            v = v.dropna().to_numpy(float)
            x = i + (k - 0.5) * width
            ax.scatter(
                x + rng.uniform(-0.06, 0.06, len(v)),
                v,
                s=14,
                color=CONDITION_COLOURS[cond],
                alpha=0.7,
                label=cond if i == 0 else None,
            )
            if len(v):
                ax.hlines(v.mean(), x - 0.12, x + 0.12, color="k", lw=2)
    ax.set_xticks(range(len(subjects)), subjects)
    ax.set_ylabel("gaze at target, % of the arm's movement time")
    ax.set_title("Eye-arm lag per subject and condition")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")


def plot_truth(ax, est: Sequence[float], true: Sequence[float], conditions: Sequence[str]) -> None:
    """Estimated against true per-trial target lag (percent), with the identity line."""
    est, true = np.asarray(est, float), np.asarray(true, float)
    conditions = np.asarray(conditions)
    for cond, colour in CONDITION_COLOURS.items():
        m = conditions == cond
        ax.scatter(true[m], est[m], s=14, color=colour, label=cond, alpha=0.8)
    ok = np.isfinite(est) & np.isfinite(true)
    if ok.any():
        lo, hi = (
            float(min(est[ok].min(), true[ok].min())),
            float(max(est[ok].max(), true[ok].max())),
        )
        ax.plot([lo, hi], [lo, hi], color="0.3", lw=1, ls="--", label="identity")
    ax.set_xlabel("true lag (%)")
    ax.set_ylabel("estimated lag (%)")
    ax.set_title("Estimated vs generator truth")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def plot_effort(ax, effort: Mapping[str, Any]) -> None:
    """Mean +- sd joint amplitude per condition (rad); significant joints marked with '*'."""
    joints = list(effort["joints"])
    x = np.arange(len(joints))
    for k, cond in enumerate(("free", "obstacle")):
        m = [effort["joints"][j][f"{cond}_mean"] for j in joints]
        sd = [effort["joints"][j][f"{cond}_sd"] for j in joints]
        ax.bar(
            x + (k - 0.5) * 0.4,
            m,
            0.4,
            yerr=sd,
            color=CONDITION_COLOURS[cond],
            label=cond,
            capsize=2,
        )
    top = max(
        (
            effort["joints"][j]["obstacle_mean"] + effort["joints"][j]["obstacle_sd"]
            for j in joints
            if np.isfinite(effort["joints"][j]["obstacle_sd"])
        ),
        default=0,
    )
    for i, j in enumerate(joints):
        if effort["joints"][j]["differs"]:
            ax.text(i, 1.04 * top, "*", ha="center", va="bottom", fontsize=12)
    if top > 0:
        ax.set_ylim(0, 1.18 * top)
    ax.set_xticks(x, [j.replace("_", " ") for j in joints], rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("joint amplitude max - min (rad)")
    ax.set_title(f"Joint effort ({effort['test']}, Holm, * = differs)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")


def figure_png(draw, size: tuple[float, float] = (6.0, 4.0), dpi: int = 110) -> bytes:
    """Render ``draw(ax)`` on a fresh Agg figure and return the PNG bytes."""
    return panels_png([draw], size, dpi)


def panels_png(
    draws: Sequence[Callable[[Any], None]], size: tuple[float, float], dpi: int = 110
) -> bytes:
    """Render each ``draw(ax)`` on its own axis of one row of panels; the PNG bytes."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(draws), figsize=size, dpi=dpi, squeeze=False)
    try:
        for draw, ax in zip(draws, axes[0], strict=True):
            draw(ax)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", metadata={"Software": None})
        return buf.getvalue()
    finally:
        plt.close(fig)


def report_figures(
    analysis: Mapping[str, Any],
    samples: pd.DataFrame,
    lags: pd.DataFrame | None,
    profile_points: int,
) -> dict[str, tuple[bytes, str]]:
    """name -> (PNG bytes, caption) of every report figure, in display order."""
    figs: dict[str, tuple[bytes, str]] = {}
    lag = analysis.get("lag", {}) or {}
    panels = (
        (
            "fig2a",
            "obstacle",
            "target",
            "(a) obstacle trials: distance to the target",
            (lag.get("obstacle") or {}).get("mean"),
        ),
        (
            "fig2b",
            "free",
            "target",
            "(b) no-obstacle trials: distance to the target",
            (lag.get("free") or {}).get("mean"),
        ),
        ("fig2c", "obstacle", "obstacle", "(c) obstacle trials: distance to the obstacle", None),
    )
    for name, cond, ref, title, lag_pct in panels:
        if not (samples["condition"] == cond).any():
            continue
        prof = distance_profiles(samples, cond, ref, profile_points)
        png = figure_png(
            partial(plot_profiles, profiles=prof, title=title, lag_pct=lag_pct), size=(5.6, 3.8)
        )
        figs[name] = (
            png,
            f"Fig. 2{name[-1]}: {title}; mean ± sd over trials, gaze and arm "
            "distances normalised by their value at onset.",
        )
    if lags is not None and len(lags):
        figs["lags"] = (
            figure_png(partial(plot_lags, lags=lags), size=(5.6, 3.8)),
            "Gaze-to-target lag per trial (dots) and cell means (bars).",
        )
    if analysis.get("effort"):
        figs["effort"] = (
            figure_png(partial(plot_effort, effort=analysis["effort"]), size=(5.6, 3.8)),
            "Joint effort (amplitude max - min) per condition, mean ± sd.",
        )
    if lags is not None and "lag_target_true" in lags.columns:
        figs["truth"] = (
            figure_png(
                partial(
                    plot_truth,
                    est=lags["lag_target"],
                    true=lags["lag_target_true"],
                    conditions=lags["condition"],
                ),
                size=(5.6, 3.8),
            ),
            "Estimated against generator-true gaze-to-target lag per trial.",
        )
    return figs
