"""Model selection for SEDS: grid search with k-fold cross-validation over demonstrations.

As in Lukic et al. (section V): the number of Gaussians and the SEDS options (objective, maximum
number of iterations) are chosen by a grid search with 10-fold cross-validation on the RMSE
between recorded and reproduced trajectories. Folds split *demonstrations*, never samples; each
held-out demo is reproduced by integrating the learned DS from its first sample with its own dt
and length. With fewer demos than folds, the number of folds is the number of demos
(leave-one-demo-out).

Metrics (all "mean over samples of the RMS over dimensions"):
    trajectory RMSE  = mean_t sqrt(mean_d (x_hat_t - x_t)^2)          (position units)
    velocity RMSE    = mean_t sqrt(mean_d (f(x_t) - x_dot_t)^2)        (position units / s)
    direction error  = mean_t |1 - cos(f(x_t), x_dot_t)|   (samples with non-zero velocities)
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from models.seds import SEDS

__all__ = [
    "DEFAULT_GRID",
    "SelectionResult",
    "cross_validate",
    "demo_arrays",
    "grid_search",
    "trajectory_rmse",
    "velocity_metrics",
]

DEFAULT_GRID: dict[str, list] = {
    "n_components": [2, 4, 6],
    "objective": ["mse", "likelihood"],
    "max_iter": [100, 300],
}


def demo_arrays(demo) -> tuple[np.ndarray, np.ndarray, float]:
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


def _folds(n_demos: int, n_folds: int, random_state: int) -> list[np.ndarray]:
    k = max(2, min(n_folds, n_demos))
    order = np.random.default_rng(random_state).permutation(n_demos)
    return [np.sort(f) for f in np.array_split(order, k)]


def cross_validate(
    demos: Sequence,
    params: Mapping,
    *,
    n_folds: int = 10,
    attractor: np.ndarray | None = None,
    random_state: int = 0,
    estimator: Callable[..., SEDS] = SEDS,
) -> dict:
    """k-fold CV over demos of ``estimator(**params)``: trajectory RMSE of held-out demos."""
    if len(demos) < 2:
        raise ValueError("cross-validation needs at least 2 demonstrations")
    arrays = [demo_arrays(d) for d in demos]
    fold_rmse, fold_vel, fit_times = [], [], []
    for test_idx in _folds(len(arrays), n_folds, random_state):
        train = [a for i, a in enumerate(arrays) if i not in set(test_idx.tolist())]
        X = np.vstack([a[0] for a in train])
        V = np.vstack([a[1] for a in train])
        t0 = time.perf_counter()
        model = estimator(**{"random_state": random_state, **params}).fit(X, V, attractor=attractor)
        fit_times.append(time.perf_counter() - t0)
        for i in test_idx:
            pos, vel, dt = arrays[i]
            fold_rmse.append(trajectory_rmse(model.rollout(pos[0], dt, len(pos) - 1), pos))
            fold_vel.append(velocity_metrics(model.predict(pos), vel)["velocity_rmse"])
    return {
        "params": dict(params),
        "mean_rmse": float(np.mean(fold_rmse)),
        "std_rmse": float(np.std(fold_rmse)),
        "demo_rmse": [float(r) for r in fold_rmse],
        "mean_velocity_rmse": float(np.mean(fold_vel)),
        "mean_fit_time_s": float(np.mean(fit_times)),
    }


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


def grid_search(
    demos: Sequence,
    param_grid: Mapping[str, Sequence] | None = None,
    *,
    n_folds: int = 10,
    attractor: np.ndarray | None = None,
    random_state: int = 0,
    estimator: Callable[..., SEDS] = SEDS,
) -> SelectionResult:
    """Exhaustive grid search (default :data:`DEFAULT_GRID`), lowest mean trajectory RMSE wins."""
    grid = dict(DEFAULT_GRID if param_grid is None else param_grid)
    if not grid:
        raise ValueError("param_grid is empty")
    keys = sorted(grid)
    rows = []
    for values in itertools.product(*(grid[k] for k in keys)):
        params = dict(zip(keys, values, strict=True))
        rows.append(
            cross_validate(
                demos,
                params,
                n_folds=n_folds,
                attractor=attractor,
                random_state=random_state,
                estimator=estimator,
            )
        )
    best = min(rows, key=lambda r: r["mean_rmse"])
    return SelectionResult(
        results=rows,
        best_params=best["params"],
        best_score=best["mean_rmse"],
        n_folds=max(2, min(n_folds, len(demos))),
    )
