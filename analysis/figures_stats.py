"""Figures of the statistics beyond the paper: interval (forest) plots. Plot functions take a
matplotlib axis and data, and draw nothing else."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def plot_intervals(
    ax,
    labels: Sequence[str],
    estimates: Sequence[float],
    lows: Sequence[float],
    highs: Sequence[float],
    colours: Sequence[str],
    title: str,
    xlabel: str,
    points: Mapping[int, Sequence[float]] | None = None,
    reference: float | None = None,
) -> None:
    """One row per interval (top to bottom in the order given): estimate and [low, high];
    ``points`` (row -> values) draws small dots beside a row (e.g. per-subject means);
    ``reference`` a dashed vertical line (e.g. zero effect)."""
    y = np.arange(len(labels))[::-1].astype(float)
    for i, (est, lo, hi, c) in enumerate(zip(estimates, lows, highs, colours, strict=True)):
        if np.isfinite(lo) and np.isfinite(hi):
            ax.hlines(y[i], lo, hi, color=c, lw=2.5)
        ax.plot([est], [y[i]], "o", color=c, ms=7, zorder=3)
        for v in (points or {}).get(i, ()):
            ax.plot([v], [y[i] - 0.22], "|", color=c, ms=8, alpha=0.8)
    if reference is not None:
        ax.axvline(reference, color="0.4", ls="--", lw=1)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_ylim(-0.7, len(labels) - 0.3)
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="x")
