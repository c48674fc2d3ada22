"""Figures of the learned models: CV curves, learned fields as streamlines, rollouts against
demonstrations. Plot functions take a matplotlib axis and data; the projection helpers are pure.

A field of more than two dimensions (arm: 3, hand: 9) is drawn on the plane through its
attractor spanned by the first two principal directions of the demonstrations (their positions
relative to the attractor); the velocities at the plane's points are projected onto it, so a
streamline shows where the field pushes a state *on that plane*, not a 3-D or 9-D trajectory.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

OBJECTIVE_COLOURS = {"mse": "#1b9e77", "likelihood": "#7570b3"}
GROUP_COLOURS = {"held out": "#d95f02", "training": "#1b9e77"}


def plane_basis(points: np.ndarray, attractor: np.ndarray) -> np.ndarray:
    """(2, d) orthonormal rows: the state axes for d = 2, else the first two principal
    directions of ``points - attractor`` (uncentred: the plane passes through the attractor)."""
    points = np.asarray(points, float)
    d = points.shape[1]
    if d < 2:
        raise ValueError(f"a field needs at least 2 dimensions to draw, got {d}")
    if d == 2:
        return np.eye(2)
    _, _, vt = np.linalg.svd(points - attractor, full_matrices=False)
    return vt[:2]


def field_slice(
    predict: Callable[[np.ndarray], np.ndarray],
    attractor: np.ndarray,
    basis: np.ndarray,
    extent: tuple[float, float, float, float],
    n: int,
) -> dict[str, np.ndarray]:
    """The field on an ``n`` x ``n`` grid of the plane ``attractor + u b0 + v b1``
    (``extent`` = u_lo, u_hi, v_lo, v_hi): ``u``, ``v`` (n,), ``du``, ``dv``, ``speed`` (n, n)
    (the projected velocity and the full speed)."""
    u = np.linspace(extent[0], extent[1], n)
    v = np.linspace(extent[2], extent[3], n)
    uu, vv = np.meshgrid(u, v)
    x = attractor + uu.reshape(-1, 1) * basis[0] + vv.reshape(-1, 1) * basis[1]
    xd = np.asarray(predict(x), float)
    proj = xd @ basis.T
    return {
        "u": u,
        "v": v,
        "du": proj[:, 0].reshape(n, n),
        "dv": proj[:, 1].reshape(n, n),
        "speed": np.linalg.norm(xd, axis=1).reshape(n, n),
    }


def extent_of(projected: Sequence[np.ndarray], margin: float = 0.15) -> tuple[float, ...]:
    """(u_lo, u_hi, v_lo, v_hi) around projected paths and the origin, with a margin."""
    pts = np.vstack([*projected, np.zeros((1, 2))])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = margin * np.maximum(hi - lo, 1e-12)
    return (lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1])


def plot_field(
    ax,
    field: Mapping[str, np.ndarray],
    paths: Sequence[np.ndarray],
    title: str,
    axes: tuple[str, str],
) -> None:
    """Streamlines of a projected field (coloured by speed), the projected demonstrations
    (grey) and the attractor (star, at the origin of the plane)."""
    speed = field["speed"]
    ax.streamplot(
        field["u"],
        field["v"],
        field["du"],
        field["dv"],
        color=np.log10(speed + 1e-12),
        cmap="viridis",
        density=1.1,
        linewidth=0.8,
        arrowsize=0.8,
    )
    for p in paths:
        ax.plot(p[:, 0], p[:, 1], color="0.35", lw=0.9, alpha=0.7)
        ax.plot(p[0, 0], p[0, 1], "o", color="0.35", ms=3)
    ax.plot(0, 0, "*", color="#e7298a", ms=14, mec="k", mew=0.6, zorder=4)
    ax.set_xlim(field["u"][0], field["u"][-1])
    ax.set_ylim(field["v"][0], field["v"][-1])
    _label(ax, axes, title, grid=False)


def plot_cv_curves(ax, results: Sequence[Mapping[str, Any]], best: Mapping[str, Any], title: str):
    """Held-out trajectory RMSE (mean ± sd over folds) against K, one line per objective (and
    max_iter); the chosen grid point circled."""
    lines: dict[str, list[tuple[float, float, float]]] = {}
    for r in results:
        p = r.get("params", {})
        key = f"{p.get('objective', '?')}, max_iter {p.get('max_iter', '?')}"
        lines.setdefault(key, []).append(
            (float(p.get("n_components", np.nan)), _f(r.get("mean_rmse")), _f(r.get("std_rmse")))
        )
    for key, pts in sorted(lines.items()):
        k, m, s = (np.array(x) for x in zip(*sorted(pts), strict=True))
        colour = OBJECTIVE_COLOURS.get(key.split(",")[0])
        ax.errorbar(k, m, yerr=s, marker="o", ms=4, capsize=3, label=key, color=colour)
    bk = best.get("n_components")
    for r in results:
        p = r.get("params", {})
        if all(p.get(x) == best.get(x) for x in ("n_components", "objective", "max_iter")):
            ax.plot([bk], [_f(r.get("mean_rmse"))], "o", ms=12, mfc="none", mec="k", mew=1.5)
    _label(ax, ("number of Gaussians K", "held-out trajectory RMSE"), title, legend=True)


def plot_rollout_paths(
    ax,
    demos: Sequence[np.ndarray],
    rollouts: Sequence[np.ndarray],
    groups: Sequence[str],
    title: str,
    axes: tuple[str, str],
) -> None:
    """2-D paths (already projected): demonstrations dashed, rollouts solid, coloured by group;
    the attractor at the origin."""
    seen = set()
    for demo, roll, g in zip(demos, rollouts, groups, strict=True):
        c = GROUP_COLOURS.get(g, "#555555")
        ax.plot(demo[:, 0], demo[:, 1], ls="--", color=c, lw=1, alpha=0.8)
        ax.plot(
            roll[:, 0],
            roll[:, 1],
            color=c,
            lw=1.6,
            label=f"CDS from {g} demos" if g not in seen else None,
        )
        seen.add(g)
    ax.plot(0, 0, "*", color="#e7298a", ms=12, mec="k", mew=0.6)
    ax.set_aspect("equal", adjustable="datalim")
    _label(ax, axes, title, legend=True)


def plot_rollout_norms(
    ax,
    demo_t: Sequence[np.ndarray],
    demo_norm: Sequence[np.ndarray],
    roll_t: Sequence[np.ndarray],
    roll_norm: Sequence[np.ndarray],
    groups: Sequence[str],
    title: str,
) -> None:
    """Normalised distance to the attractor over time: demonstrations dashed, rollouts solid,
    coloured by group."""
    for t, n, g in zip(demo_t, demo_norm, groups, strict=True):
        ax.plot(t, n / n[0], ls="--", color=GROUP_COLOURS.get(g, "0.5"), lw=0.9, alpha=0.8)
    top = 1.1
    for t, n, g in zip(roll_t, roll_norm, groups, strict=True):
        ax.plot(t, n / n[0], color=GROUP_COLOURS.get(g, "#555555"), lw=1.3)
    for n in (*demo_norm, *roll_norm):
        if len(n) and n[0] > 0:
            top = max(top, float(np.nanmax(n / n[0])))
    ax.set_ylim(-0.05, min(1.05 * top, 5.0))
    _label(ax, ("time since onset (s)", "‖ξ‖ / ‖ξ(0)‖"), title)


def _label(
    ax, axes: tuple[str, str], title: str, *, legend: bool = False, grid: bool = True
) -> None:
    """The figures' common dress: axis labels, title, and optionally the legend and a grid."""
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    ax.set_title(title, fontsize=10)
    if legend:
        ax.legend(fontsize=7)
    if grid:
        ax.grid(alpha=0.3)


def _f(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")
