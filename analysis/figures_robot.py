"""Figures of the robot trials and the benchmarks. Plot functions take a matplotlib axis and
data, and draw nothing else."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.ticker import FuncFormatter, NullFormatter

SUCCESS_COLOUR = "#1b9e77"
FAILURE_COLOURS = ("#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d", "#666666")


def plot_outcomes(
    ax, labels: Sequence[str], success: Sequence[int], failures: Mapping[str, Sequence[int]]
) -> None:
    """Horizontal stacked bars per (method, scenario): successes, then each failure class."""
    y = np.arange(len(labels))[::-1]
    left = np.asarray(success, float)
    ax.barh(y, left, color=SUCCESS_COLOUR, label="success")
    for (cls, counts), colour in zip(sorted(failures.items()), FAILURE_COLOURS * 3, strict=False):
        c = np.asarray(counts, float)
        if c.sum() == 0:
            continue
        ax.barh(y, c, left=left, color=colour, label=cls.replace("_", " "))
        left = left + c
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("trials")
    ax.set_title("Outcome per method and scenario", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3, axis="x")


def plot_distribution(
    ax,
    groups: Sequence[tuple[str, Sequence[float]]],
    title: str,
    xlabel: str,
    lines: Mapping[str, float] | None = None,
) -> None:
    """One row per group: the values as dots (seeded jitter) with their median as a bar;
    ``lines``: labelled vertical reference lines."""
    rng = np.random.default_rng(0)  # fixed jitter: identical figures for identical data
    y = np.arange(len(groups))[::-1]
    for yi, (_, vals) in zip(y, groups, strict=True):
        v = np.asarray(vals, float)
        v = v[np.isfinite(v)]
        if not len(v):
            continue
        ax.plot(v, yi + rng.uniform(-0.15, 0.15, len(v)), "o", ms=3.5, alpha=0.7, color="#1f78b4")
        ax.vlines(np.median(v), yi - 0.3, yi + 0.3, color="k", lw=2)
    for (label, x), ls in zip((lines or {}).items(), ("--", ":", "-."), strict=False):
        ax.axvline(x, color="#c0392b", ls=ls, lw=1, label=label)
    ax.set_yticks(y, [g for g, _ in groups], fontsize=8)
    ax.set_ylim(-0.7, len(groups) - 0.3)
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    if lines:
        ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="x")


def plot_ratios(ax, labels: Sequence[str], ratios: Sequence[float], title: str) -> None:
    """Horizontal bars of ours / peer on a log axis, with the parity line at 1."""
    r = np.asarray(ratios, float)
    y = np.arange(len(labels))[::-1]
    ax.barh(y, r, color=np.where(r <= 1, "#1b9e77", "#d95f02"))
    ax.axvline(1.0, color="0.3", lw=1)
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_yticks(y, labels, fontsize=7)
    ax.set_xlabel("ratio ours / peer (log)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3, axis="x", which="both")
