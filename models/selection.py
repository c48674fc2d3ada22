"""Model selection for SEDS: grid search with k-fold cross-validation over demonstrations.

As in Lukic et al. (section V): the number of Gaussians and the SEDS options (objective, maximum
number of iterations) are chosen by a grid search with 10-fold cross-validation on the RMSE
between recorded and reproduced trajectories. Folds split *demonstrations*, never samples; each
held-out demo is reproduced by integrating the learned DS from its first sample with its own dt
and length (in Euler sub-steps under :meth:`models.seds.SEDS.stable_dt`: a stiff DS would
diverge at the 40 ms sample step). With fewer demos than folds, the number of folds is the number
of demos (leave-one-demo-out).

Every (grid point, fold) fit is one :class:`FoldJob`; :func:`grid_search` runs them through a
``map_fn(fn, items) -> list`` (serial by default, or a process pool / Dask cluster), and a caller
with several data sets (the eye, arm and hand DS) can build the jobs of all of them with
:func:`fold_jobs`, run them in one map and summarise each with :func:`summarise_grid`.

Metrics (all "mean over samples of the RMS over dimensions"):
    trajectory RMSE  = mean_t sqrt(mean_d (x_hat_t - x_t)^2)          (position units)
    velocity RMSE    = mean_t sqrt(mean_d (f(x_t) - x_dot_t)^2)        (position units / s)
    direction error  = mean_t |1 - cos(f(x_t), x_dot_t)|   (samples with non-zero velocities)
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.seds import SEDS

__all__ = [
    "FoldJob",
    "SelectionResult",
    "cross_validate",
    "demo_arrays",
    "fold_jobs",
    "grid_points",
    "grid_search",
    "kfold",
    "moving_mask",
    "score_fold",
    "summarise_grid",
    "trajectory_rmse",
    "velocity_metrics",
]

Demo = tuple[np.ndarray, np.ndarray, float]
"""(pos (T, d), vel (T, d), dt) of one demonstration."""

MapFn = Callable[[Callable, Sequence], list]


def _serial(fn: Callable, items: Sequence) -> list:
    return [fn(x) for x in items]


def demo_arrays(demo: Any) -> Demo:
    """(pos (T, d), vel (T, d), dt) of a demo given as a mapping or an object with those fields."""
    get = demo.get if isinstance(demo, Mapping) else lambda k: getattr(demo, k, None)
    pos, vel, dt = get("pos"), get("vel"), get("dt")
    if pos is None or dt is None:
        raise ValueError("each demo needs 'pos' (T, d) and 'dt' (and optionally 'vel')")
    pos = np.asarray(pos, dtype=float)
    dt = float(dt)
    vel = np.gradient(pos, dt, axis=0) if vel is None else np.asarray(vel, dtype=float)
    if pos.ndim != 2 or vel.shape != pos.shape or pos.shape[0] < 2:
        raise ValueError(
            f"demo pos/vel must be (T >= 2, d) and equal; got {pos.shape}, {vel.shape}"
        )
    return pos, vel, dt


def trajectory_rmse(x_hat: np.ndarray, x: np.ndarray) -> float:
    """Mean over samples of the RMS over dimensions of x_hat - x (both (T, d))."""
    return float(np.mean(np.sqrt(np.mean((np.asarray(x_hat) - np.asarray(x)) ** 2, axis=1))))


def velocity_metrics(v_hat: np.ndarray, v: np.ndarray, min_speed: float = 1e-9) -> dict:
    """{"velocity_rmse", "direction_error"} of predicted v_hat against demonstrated v (n, d)."""
    v_hat, v = np.asarray(v_hat, dtype=float), np.asarray(v, dtype=float)
    nv, nh = np.linalg.norm(v, axis=1), np.linalg.norm(v_hat, axis=1)
    ok = (nv > min_speed) & (nh > 0)
    cos = np.sum(v_hat[ok] * v[ok], axis=1) / (nv[ok] * nh[ok])
    return {
        "velocity_rmse": trajectory_rmse(v_hat, v),
        "direction_error": float(np.mean(np.abs(1.0 - cos))) if ok.any() else float("nan"),
    }


def kfold(n_demos: int, n_folds: int, random_state: int) -> list[np.ndarray]:
    """Seeded k-fold split of demo indices, k = min(n_folds, n_demos) (at least 2)."""
    if n_demos < 2:
        raise ValueError(f"cross-validation needs at least 2 demonstrations, got {n_demos}")
    k = max(2, min(n_folds, n_demos))
    order = np.random.default_rng(random_state).permutation(n_demos)
    return [np.sort(f) for f in np.array_split(order, k)]


def grid_points(grid: Mapping[str, Sequence]) -> list[dict[str, Any]]:
    """Every combination of a grid, keys in sorted order (a fixed, reproducible order)."""
    if not grid:
        raise ValueError("the parameter grid is empty")
    keys = sorted(grid)
    return [dict(zip(keys, v, strict=True)) for v in itertools.product(*(grid[k] for k in keys))]


@dataclass(frozen=True)
class FoldJob:
    """One SEDS fit on the training demos of a fold, scored on its held-out demos."""

    params: dict[str, Any]
    fold: int
    train: tuple[Demo, ...]
    test: tuple[Demo, ...]
    attractor: np.ndarray | None = None
    tag: Any = None


MOVING_FRACTION = 0.2
"""A moving sample: speed over this fraction of its demonstration's peak speed (issue 13)."""


def moving_mask(velocities: Sequence[np.ndarray], fraction: float = MOVING_FRACTION) -> np.ndarray:
    """The moving samples of demonstrations, stacked: ``||v|| > fraction * max ||v||`` within
    each demo's velocities (T_i, d) -> bool (sum T_i,). Fixations, whose measured velocity is
    noise, drop out, so the direction error over these is the one that says how the DS moves."""
    out = []
    for v in velocities:
        speed = np.linalg.norm(np.asarray(v, dtype=float), axis=1)
        out.append(speed > fraction * speed.max())
    return np.concatenate(out) if out else np.zeros(0, dtype=bool)


def _velocity_scores(model: SEDS, demos: Sequence[Demo]) -> dict[str, float]:
    """Velocity RMSE and direction error over all samples, and the direction error over the
    moving samples (:func:`moving_mask`) as ``direction_error_moving``."""
    if not demos:
        return {"velocity_rmse": math.nan, "direction_error": math.nan,
                "direction_error_moving": math.nan}  # fmt: skip
    pos = np.vstack([d[0] for d in demos])
    vel = np.vstack([d[1] for d in demos])
    pred = model.predict(pos)
    mov = moving_mask([d[1] for d in demos])
    out = velocity_metrics(pred, vel)
    out["direction_error_moving"] = velocity_metrics(pred[mov], vel[mov])["direction_error"]
    return out


def reproduce(model: SEDS, x0: np.ndarray, dt: float, n_steps: int) -> np.ndarray:
    """The DS integrated from x0 (d,) for ``n_steps`` samples ``dt`` apart -> (n_steps + 1, d),
    in Euler sub-steps no longer than :meth:`SEDS.stable_dt`."""
    n_sub = max(1, math.ceil(dt / model.stable_dt()))
    return model.rollout(x0, dt / n_sub, n_sub * n_steps)[::n_sub]


def score_fold(job: FoldJob) -> dict[str, Any]:
    """Fit ``SEDS(**job.params)`` on the fold's training demos; held-out trajectory RMSE of each
    test demo, velocity scores on both sides, fit time and the stability of the result."""
    t0 = time.perf_counter()
    model = SEDS(**job.params).fit(
        np.vstack([d[0] for d in job.train]),
        np.vstack([d[1] for d in job.train]),
        attractor=job.attractor,
    )
    fit_time = time.perf_counter() - t0
    rmse = [
        trajectory_rmse(reproduce(model, pos[0], dt, len(pos) - 1), pos) for pos, _, dt in job.test
    ]
    return {
        "tag": job.tag,
        "params": job.params,
        "fold": job.fold,
        "test_rmse": rmse,
        "train": _velocity_scores(model, job.train),
        "test": _velocity_scores(model, job.test),
        "fit_time_s": fit_time,
        "stable": model.is_stable(),
    }


def fold_jobs(
    demos: Sequence[Any],
    points: Sequence[Mapping[str, Any]],
    folds: Sequence[np.ndarray],
    *,
    base_params: Mapping[str, Any] | None = None,
    random_state: int = 0,
    attractor: np.ndarray | None = None,
    tag: Any = None,
) -> list[FoldJob]:
    """One job per (grid point, fold); ``params = {**base_params, **point, random_state}``."""
    arrays = [demo_arrays(d) for d in demos]
    jobs = []
    for p in points:
        params = {**(base_params or {}), **p, "random_state": random_state}
        for i, test_idx in enumerate(folds):
            test = set(test_idx.tolist())
            train = tuple(a for j, a in enumerate(arrays) if j not in test)
            jobs.append(
                FoldJob(params, i, train, tuple(arrays[j] for j in test_idx), attractor, tag)
            )
    return jobs


def _mean(xs: Any) -> float:
    vals = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return float(np.mean(vals)) if vals else math.nan


@dataclass(frozen=True)
class SelectionResult:
    """Grid-search results: one row per parameter combination, and the best one."""

    results: list[dict]
    best_params: dict
    best_score: float
    n_folds: int
    metric: str = "trajectory_rmse"
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-able form (for out/models/selection.json)."""
        return {
            "metric": self.metric,
            "n_folds": self.n_folds,
            "best_params": self.best_params,
            "best_score": self.best_score,
            "results": self.results,
            **self.extra,
        }


def summarise_grid(
    scores: Sequence[Mapping[str, Any]], points: Sequence[Mapping[str, Any]], n_folds: int
) -> SelectionResult:
    """One row per grid point from the fold scores of :func:`score_fold`; the best point has
    the lowest mean held-out trajectory RMSE (the first of the grid order on ties). A score
    marked ``failed`` (a fit that gave no result) makes its point's RMSE NaN: never chosen."""
    rows = []
    for p in points:
        res = [r for r in scores if all(r["params"].get(k) == v for k, v in p.items())]
        rmse = [x for r in res for x in r["test_rmse"]]
        failed = [r["failed"] for r in res if r.get("failed")]
        rows.append(
            {
                "params": dict(p),
                "mean_rmse": math.nan if failed else _mean(rmse),
                "failed_folds": failed,
                "std_rmse": float(np.std(rmse)),
                "demo_rmse": [float(x) for x in rmse],
                "train_velocity_rmse": _mean(r["train"]["velocity_rmse"] for r in res),
                "train_direction_error": _mean(r["train"]["direction_error"] for r in res),
                "test_velocity_rmse": _mean(r["test"]["velocity_rmse"] for r in res),
                "test_direction_error": _mean(r["test"]["direction_error"] for r in res),
                "train_direction_error_moving": _mean(
                    r["train"].get("direction_error_moving") for r in res
                ),
                "test_direction_error_moving": _mean(
                    r["test"].get("direction_error_moving") for r in res
                ),
                "mean_fit_time_s": _mean(r["fit_time_s"] for r in res),
                "all_stable": all(r["stable"] for r in res),
            }
        )
    best = min(rows, key=lambda r: math.inf if math.isnan(r["mean_rmse"]) else r["mean_rmse"])
    return SelectionResult(rows, best["params"], best["mean_rmse"], n_folds)


def grid_search(
    demos: Sequence[Any],
    param_grid: Mapping[str, Sequence],
    *,
    n_folds: int = 10,
    base_params: Mapping[str, Any] | None = None,
    attractor: np.ndarray | None = None,
    random_state: int = 0,
    map_fn: MapFn | None = None,
) -> SelectionResult:
    """Exhaustive grid search over SEDS options; lowest mean held-out trajectory RMSE wins.

    ``demos``: mappings or objects with ``pos`` (T, d), ``dt`` and optionally ``vel``;
    ``map_fn(fn, items) -> list`` runs the (point, fold) fits (default: serially)."""
    points = grid_points(param_grid)
    folds = kfold(len(demos), n_folds, random_state)
    jobs = fold_jobs(
        demos, points, folds, base_params=base_params, random_state=random_state,
        attractor=attractor,
    )  # fmt: skip
    return summarise_grid((map_fn or _serial)(score_fold, jobs), points, len(folds))


def cross_validate(
    demos: Sequence[Any],
    params: Mapping[str, Any],
    *,
    n_folds: int = 10,
    attractor: np.ndarray | None = None,
    random_state: int = 0,
    map_fn: MapFn | None = None,
) -> dict[str, Any]:
    """k-fold CV of one SEDS setting: the grid-search row of ``params`` alone."""
    grid = {k: [v] for k, v in params.items()}
    res = grid_search(
        demos, grid, n_folds=n_folds, attractor=attractor, random_state=random_state,
        map_fn=map_fn,
    )  # fmt: skip
    return res.results[0]
