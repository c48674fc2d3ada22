"""Stage ``train``: learn the CDS controller and the rest-posture model from the clean cohort.

Reads ``data/clean/trials.parquet`` and ``samples.parquet`` (kept trials, 25 Hz, motion onset to
grasp) and builds one demonstration per trial: ``xi_e`` (2,) gaze minus target (px), ``xi_a`` (3,)
palm minus target (m, table frame), ``xi_h`` (9,) hand DoF minus grasp configuration (rad), with
the preprocessing's spline velocities (per s). Then (Lukic et al., sections IV.B and V):

1. model selection per DS (eye, arm, hand): grid search over the number of Gaussians and the SEDS
   options with k-fold cross-validation over *trials* on the trajectory RMSE of the held-out
   trials reproduced from their first sample; every (DS, grid point, fold) fit is one item of
   ``map_fn``, so folds and grid points run in parallel;
2. the CDS (:class:`models.cds.CDS`) with the chosen K and options, on the CDS trials
   (``cds_conditions``, free reaches by default: the paper's obstacle reach is two free segments
   through a via point), cross-validated over the same folds: rollouts from the held-out trial
   starts must reach all three attractors; the gaze-arm lag of the rollouts is set beside the
   human lag of the same trials, measured with the same two definitions (5 % convergence times,
   and the analysis stage's fixation entry / quintic-tail arrival);
3. the rest-posture model ``P(q | x)`` (:class:`models.rest_posture.RestPostureModel`) on free AND
   obstacle trials, q = (trunk_pitch, trunk_yaw, shoulder_abduction, shoulder_flexion) in rad and
   x the palm position relative to the target, ``x = xi_a = palm - target`` (m, table-frame axes:
   x right, y away from the subject, z up; ``rest_posture.frame: target``), or the absolute palm
   position in the table frame (``frame: table``). The robot queries it with its own palm minus
   target, expressed in axes aligned with the table.

Outputs: ``<models>/cds.npz``, ``eye.npz``, ``arm.npz``, ``hand.npz``, ``coupling_ea.npz``,
``coupling_ah.npz``, ``rest_posture.npz`` (versioned npz, :mod:`models.model_io`),
``<models>/selection.json``, the metrics JSON and a Rerun view of every learned model.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from models.cds import CDS, CDSConfig, convergence_lag, convergence_time
from models.gmr import GMR
from models.model_io import save_model
from models.rest_posture import RestPostureModel
from models.seds import SEDS
from models.selection import trajectory_rmse, velocity_metrics
from stages.atomic import write_json

__all__ = [
    "PARTS",
    "REST_JOINTS",
    "SelectionConfig",
    "TrainConfig",
    "TrainConfigError",
    "build_demos",
    "fold_indices",
    "run",
    "train",
]

PARTS: dict[str, tuple[str, tuple[str, ...]]] = {
    "eye": ("xi_e", ("xi_e_u", "xi_e_v")),
    "arm": ("xi_a", ("xi_a_x", "xi_a_y", "xi_a_z")),
    "hand": ("xi_h", tuple(f"xi_h_{i}" for i in range(9))),
}
"""DS name -> (state name, sample columns); velocity columns insert ``_dot`` after the state."""

REST_JOINTS = ("trunk_pitch", "trunk_yaw", "shoulder_abduction", "shoulder_flexion")
"""IMU columns of the rest posture q, in the order of :data:`models.rest_posture.JOINT_NAMES`."""

_SEDS_KEYS = ("n_components", "objective", "max_iter", "tol", "stability_margin", "max_samples")


class TrainConfigError(ValueError):
    """A ``train`` parameter is unknown or out of range (the message names the key)."""


def _vel_cols(part: str) -> tuple[str, ...]:
    state, cols = PARTS[part]
    return tuple(c.replace(state, state + "_dot", 1) for c in cols)


@dataclass(frozen=True)
class SelectionConfig:
    """Grid search: ``n_folds`` folds over trials; ``grid`` maps SEDS options to candidates."""

    n_folds: int = 10
    grid: dict[str, list] = field(
        default_factory=lambda: {"n_components": [2, 4, 6], "objective": ["mse", "likelihood"]}
    )


@dataclass(frozen=True)
class TrainConfig:
    """Typed ``train:`` section of ``params.yaml`` (see :meth:`from_dict`).

    ``seds``: base SEDS options (grid points override them); ``cds``: :class:`CDSConfig` fields
    (the K, objective and max_iter of each DS are replaced by the selected ones);
    ``rest_posture``: ``n_components`` and ``frame`` (``target`` or ``table``);
    ``lag_rel_threshold``: convergence = norm under this fraction of the start norm;
    ``rollout_factor``: CDS rollouts last this many times the demo's duration;
    ``cds_conditions`` / ``rest_conditions``: trial conditions each model learns from.
    """

    seds: dict[str, Any] = field(
        default_factory=lambda: {
            "n_components": 6,
            "objective": "mse",
            "max_iter": 500,
            "tol": 1e-9,
            "stability_margin": 0.01,
            "max_samples": 2000,
        }
    )
    cds: CDSConfig = field(default_factory=CDSConfig)
    rest_components: int = 4
    rest_frame: str = "target"
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    lag_rel_threshold: float = 0.05
    fixation_threshold_px: float = 25.0
    rollout_factor: float = 30.0
    cds_conditions: tuple[str, ...] = ("free",)
    rest_conditions: tuple[str, ...] = ("free", "obstacle")
    seed: int = 0

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any]) -> TrainConfig:
        """Build from the YAML mapping; unknown keys and bad values raise TrainConfigError."""
        raw = dict(raw or {})
        known = {
            "seds", "cds", "rest_posture", "selection", "lag_rel_threshold",
            "fixation_threshold_px", "rollout_factor", "cds_conditions", "rest_conditions", "seed",
        }  # fmt: skip
        unknown = sorted(set(raw) - known)
        if unknown:
            raise TrainConfigError(f"train: unknown keys {unknown}; known: {sorted(known)}")
        base = cls()
        seds = dict(base.seds)
        for k, v in dict(raw.get("seds") or {}).items():
            if k not in _SEDS_KEYS:
                raise TrainConfigError(f"train.seds.{k}: unknown; known: {list(_SEDS_KEYS)}")
            seds[k] = v
        cds_raw = dict(raw.get("cds") or {})
        cds_fields = {f.name for f in fields(CDSConfig)}
        for k in cds_raw:
            if k not in cds_fields:
                raise TrainConfigError(f"train.cds.{k}: unknown; known: {sorted(cds_fields)}")
        cds = CDSConfig(**cds_raw)
        rest = dict(raw.get("rest_posture") or {})
        for k in rest:
            if k not in ("n_components", "frame"):
                raise TrainConfigError(
                    f"train.rest_posture.{k}: unknown; known: n_components, frame"
                )
        sel_raw = dict(raw.get("selection") or {})
        for k in sel_raw:
            if k not in ("n_folds", "grid"):
                raise TrainConfigError(f"train.selection.{k}: unknown; known: n_folds, grid")
        grid = dict(sel_raw.get("grid", SelectionConfig().grid))
        for k, v in grid.items():
            if k not in _SEDS_KEYS:
                raise TrainConfigError(f"train.selection.grid.{k}: not a SEDS option")
            if not isinstance(v, list | tuple) or len(v) == 0:
                raise TrainConfigError(f"train.selection.grid.{k}: must be a non-empty list")
        selection = SelectionConfig(
            n_folds=int(sel_raw.get("n_folds", 10)), grid={k: list(v) for k, v in grid.items()}
        )
        cfg = cls(
            seds=seds,
            cds=cds,
            rest_components=int(rest.get("n_components", base.rest_components)),
            rest_frame=str(rest.get("frame", base.rest_frame)),
            selection=selection,
            lag_rel_threshold=float(raw.get("lag_rel_threshold", base.lag_rel_threshold)),
            fixation_threshold_px=float(
                raw.get("fixation_threshold_px", base.fixation_threshold_px)
            ),
            rollout_factor=float(raw.get("rollout_factor", base.rollout_factor)),
            cds_conditions=tuple(raw.get("cds_conditions", base.cds_conditions)),
            rest_conditions=tuple(raw.get("rest_conditions", base.rest_conditions)),
            seed=int(raw.get("seed", base.seed)),
        )
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Range checks; raises TrainConfigError naming the key."""
        checks = [
            (self.selection.n_folds >= 2, "selection.n_folds", "must be >= 2"),
            (0 < self.lag_rel_threshold < 1, "lag_rel_threshold", "must be in (0, 1)"),
            (self.fixation_threshold_px > 0, "fixation_threshold_px", "must be > 0"),
            (self.rollout_factor >= 1, "rollout_factor", "must be >= 1"),
            (self.rest_components >= 1, "rest_posture.n_components", "must be >= 1"),
            (self.rest_frame in ("target", "table"), "rest_posture.frame", "target or table"),
            (len(self.cds_conditions) > 0, "cds_conditions", "not empty"),
            (len(self.rest_conditions) > 0, "rest_conditions", "not empty"),
            (self.seds.get("objective") in ("mse", "likelihood"), "seds.objective", "bad"),
        ]  # fmt: skip
        for ok, key, what in checks:
            if not ok:
                raise TrainConfigError(f"train.{key}: {what}")


# ------------------------------------------------------------------------------ demonstrations
def build_demos(samples: pd.DataFrame, trials: pd.DataFrame) -> list[dict[str, Any]]:
    """One demo per kept trial with complete states, in trial_id order.

    Each demo: trial_id, subject, condition, dt (s), t (T,), xi_e/xi_a/xi_h (T, d) and their
    ``_dot`` velocities, q (T, 4) rest joints (rad), hand (T, 3) and target (T, 3) (m).
    """
    kept = set(trials.loc[~trials["rejected"].astype(bool), "trial_id"].astype(str))
    demos = []
    for tid, g in samples.groupby("trial_id", sort=True):
        if str(tid) not in kept or len(g) < 4:
            continue
        g = g.sort_values("t")
        t = g["t"].to_numpy(float)
        demo: dict[str, Any] = {
            "trial_id": str(tid),
            "subject": str(g["subject"].iloc[0]),
            "condition": str(g["condition"].iloc[0]),
            "t": t,
            "dt": float(np.median(np.diff(t))),
        }
        for part, (state, cols) in PARTS.items():
            demo[state] = g[list(cols)].to_numpy(float)
            demo[state + "_dot"] = g[list(_vel_cols(part))].to_numpy(float)
        demo["q"] = g[list(REST_JOINTS)].to_numpy(float)
        demo["hand"] = g[["hand_x", "hand_y", "hand_z"]].to_numpy(float)
        demo["target"] = g[["target_x", "target_y", "target_z"]].to_numpy(float)
        arrays = [demo[k] for k in ("xi_e", "xi_e_dot", "xi_a", "xi_a_dot", "xi_h", "xi_h_dot")]
        if all(np.isfinite(a).all() for a in arrays) and np.isfinite(demo["q"]).all():
            demos.append(demo)
    return demos


def fold_indices(n: int, n_folds: int, seed: int) -> list[np.ndarray]:
    """Seeded k-fold split of n trials (k = min(n_folds, n), at least 2)."""
    if n < 2:
        raise ValueError(f"cross-validation needs at least 2 trials, got {n}")
    k = max(2, min(n_folds, n))
    order = np.random.default_rng(seed).permutation(n)
    return [np.sort(f) for f in np.array_split(order, k)]


def _stack(demos: Sequence[Mapping], key: str) -> np.ndarray:
    return np.vstack([d[key] for d in demos])


def _vel_scores(model, demos: Sequence[Mapping], state: str) -> dict[str, float]:
    if not demos:
        return {"velocity_rmse": math.nan, "direction_error": math.nan}
    return velocity_metrics(model.predict(_stack(demos, state)), _stack(demos, state + "_dot"))


# -------------------------------------------------------------------------------- work items
def _seds_cv_item(item: tuple) -> dict[str, Any]:
    """One (DS, grid point, fold) SEDS fit: held-out trajectory RMSE and velocity scores."""
    part, params, fold, train_d, test_d, seed = item
    state = PARTS[part][0]
    t0 = time.perf_counter()
    model = SEDS(**{**params, "random_state": seed}).fit(
        _stack(train_d, state), _stack(train_d, state + "_dot")
    )
    fit_time = time.perf_counter() - t0
    # Euler sub-steps under 0.5 / max ||A_k|| (a stiff DS diverges at the 40 ms sample step)
    rmse = []
    for d in test_d:
        n_sub = max(1, math.ceil(d["dt"] / _stable_dt(model, np.inf, 1)))
        path = model.rollout(d[state][0], d["dt"] / n_sub, n_sub * (len(d[state]) - 1))
        rmse.append(trajectory_rmse(path[::n_sub], d[state]))
    sym = model.A_ + model.A_.transpose(0, 2, 1)
    return {
        "part": part,
        "params": params,
        "fold": fold,
        "test_rmse": rmse,
        "train": _vel_scores(model, train_d, state),
        "test": _vel_scores(model, test_d, state),
        "fit_time_s": fit_time,
        "stable": bool(np.all(np.linalg.eigvalsh(sym) < 0)),
    }


def _lag_pair(t: np.ndarray, xi_e: np.ndarray, xi_a: np.ndarray, rel: float, fix_px: float):
    """(5 % convergence lag, analysis-style lag) in % of the arm's time; see module docstring."""
    from analysis.lag import LagParams, arm_arrival_time, first_entry_time

    dt = float(t[1] - t[0])
    conv = convergence_lag(xi_e, xi_a, dt, rel)
    p = LagParams(fixation_threshold_px=fix_px)
    t_g = first_entry_time(t, np.linalg.norm(xi_e, axis=1), fix_px, p.min_dwell_s)
    t_a = arm_arrival_time(t, xi_a, p.arm_method, p.arm_tail_fraction, p.arm_speed_fraction)
    paper = 100.0 * t_g / t_a if t_a > 0 and math.isfinite(t_g) else math.nan
    return conv, paper


def _rollouts(model: CDS, demos: Sequence[Mapping], factor: float, rel: float, fix_px: float):
    """Roll the CDS out from each demo's start for ``factor`` times its duration."""
    rows, paths = [], []
    for d in demos:
        n = math.ceil(factor * (len(d["xi_e"]) - 1))
        r = model.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], d["dt"], n)
        ends = [float(np.linalg.norm(x[-1])) for x in (r.xi_e, r.xi_a, r.xi_h)]
        # lags on the demo's own duration horizon x 3, where the arm has arrived in practice
        conv, paper = _lag_pair(r.t, r.xi_e, r.xi_a, rel, fix_px)
        t_e = convergence_time(r.xi_e, d["dt"], rel)
        t_a = convergence_time(r.xi_a, d["dt"], rel)
        t_h = convergence_time(r.xi_h, d["dt"], rel)
        T = len(d["xi_a"]) - 1
        m = min(T, n) + 1
        rows.append(
            {
                "trial_id": d["trial_id"],
                "end_norm_eye": ends[0],
                "end_norm_arm": ends[1],
                "end_norm_hand": ends[2],
                "reached_eye": ends[0] <= model.eye_tol_,
                "reached_arm": ends[1] <= model.arm_tol_,
                "reached_hand": ends[2] <= model.hand_tol_,
                "t_eye_s": t_e,
                "t_arm_s": t_a,
                "t_hand_s": t_h,
                "lag_conv_pct": conv,
                "lag_analysis_pct": paper,
                "rmse_eye": trajectory_rmse(r.xi_e[:m], d["xi_e"][:m]),
                "rmse_arm": trajectory_rmse(r.xi_a[:m], d["xi_a"][:m]),
                "rmse_hand": trajectory_rmse(r.xi_h[:m], d["xi_h"][:m]),
            }
        )
        paths.append(r)
    return rows, paths


def _coupling_rmse(model: CDS, demos: Sequence[Mapping]) -> dict[str, float]:
    """RMSE of the couplings' E[slave | Psi] against the demos' slave states."""
    if not demos:
        return {"eye_arm": math.nan, "arm_hand": math.nan}
    xe, xa, xh = (_stack(demos, k) for k in ("xi_e", "xi_a", "xi_h"))
    pe = np.linalg.norm(xe, axis=1, keepdims=True)
    pa = np.linalg.norm(xa, axis=1, keepdims=True)
    return {
        "eye_arm": trajectory_rmse(model.coupling_ea_.predict(pe), xa),
        "arm_hand": trajectory_rmse(model.coupling_ah_.predict(pa), xh),
    }


def _cds_item(item: tuple) -> dict[str, Any]:
    """One CDS fit (a CV fold, or fold None = all trials) and its rollouts."""
    cds_cfg, fold, train_d, test_d, seed, factor, rel, fix_px = item
    t0 = time.perf_counter()
    model = CDS(cds_cfg, random_state=seed).fit(train_d)
    fit_time = time.perf_counter() - t0
    out: dict[str, Any] = {"fold": fold, "fit_time_s": fit_time}
    eval_d = test_d if fold is not None else train_d
    out["rollouts"], paths = _rollouts(model, eval_d, factor, rel, fix_px)
    out["coupling_train"] = _coupling_rmse(model, train_d)
    out["coupling_test"] = _coupling_rmse(model, test_d)
    if fold is None:
        out["model"] = model
        out["paths"] = paths
    return out


# ------------------------------------------------------------------------------------ helpers
def _grid_points(grid: Mapping[str, Sequence]) -> list[dict[str, Any]]:
    keys = sorted(grid)
    return [dict(zip(keys, v, strict=True)) for v in itertools.product(*(grid[k] for k in keys))]


def _mean(xs) -> float:
    xs = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return float(np.mean(xs)) if xs else math.nan


def _rest_xy(demos: Sequence[Mapping], frame: str) -> tuple[np.ndarray, np.ndarray]:
    x = _stack(demos, "xi_a") if frame == "target" else _stack(demos, "hand")
    return x, _stack(demos, "q")


def _human_lags(demos: Sequence[Mapping], rel: float, fix_px: float) -> dict[str, Any]:
    conv, paper = zip(
        *(_lag_pair(d["t"], d["xi_e"], d["xi_a"], rel, fix_px) for d in demos), strict=True
    )
    return {
        "lag_conv_pct_mean": _mean(conv),
        "lag_conv_pct_sd": float(np.nanstd(conv)),
        "lag_analysis_pct_mean": _mean(paper),
        "lag_analysis_pct_sd": float(np.nanstd(paper)),
    }


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _write_json(path: Path, data: dict) -> None:
    write_json(path, _jsonable(data))


def _serial_map(fn, items):
    return [fn(x) for x in items]


# -------------------------------------------------------------------------------------- stage
def train(
    samples: pd.DataFrame,
    trials: pd.DataFrame,
    cfg: TrainConfig,
    out_dir: Path | str,
    map_fn: Callable[[Callable, list], list] | None = None,
    rerun_path: Path | str | None = None,
) -> dict[str, Any]:
    """Select, fit and save every model; returns the metrics dict (also written by :func:`run`).

    ``out_dir`` receives the model files and ``selection.json``; ``map_fn(fn, items)`` runs the
    independent fits (default: serial); ``rerun_path`` (optional) gets the Rerun view.
    """
    t_start = time.perf_counter()
    map_fn = map_fn or _serial_map
    out_dir = Path(out_dir)
    demos_all = build_demos(samples, trials)
    demos = [d for d in demos_all if d["condition"] in cfg.cds_conditions]
    rest_demos = [d for d in demos_all if d["condition"] in cfg.rest_conditions]
    if len(demos) < 2 or len(rest_demos) < 2:
        raise ValueError(
            f"train: need at least 2 clean trials for the CDS ({cfg.cds_conditions}: "
            f"{len(demos)}) and the rest posture ({cfg.rest_conditions}: {len(rest_demos)})"
        )
    folds = fold_indices(len(demos), cfg.selection.n_folds, cfg.seed)

    def split(fi):
        test = set(folds[fi].tolist())
        return [d for i, d in enumerate(demos) if i not in test], [demos[i] for i in folds[fi]]

    # 1. grid search per DS, one item per (DS, grid point, fold)
    points = _grid_points(cfg.selection.grid)
    items = [
        (part, {**cfg.seds, **p}, fi, *split(fi), cfg.seed)
        for part in PARTS
        for p in points
        for fi in range(len(folds))
    ]
    t0 = time.perf_counter()
    cv = map_fn(_seds_cv_item, items)
    selection_time = time.perf_counter() - t0
    selection: dict[str, Any] = {
        "metric": "trajectory_rmse",
        "n_folds": len(folds),
        "folds": [[demos[i]["trial_id"] for i in f] for f in folds],
        "grid": cfg.selection.grid,
        "base": cfg.seds,
        "parts": {},
    }
    chosen: dict[str, dict[str, Any]] = {}
    cv_rows: dict[str, list[dict]] = {}
    for part in PARTS:
        rows = []
        for p in points:
            res = [r for r in cv if r["part"] == part and r["params"] == {**cfg.seds, **p}]
            rmse = [x for r in res for x in r["test_rmse"]]
            rows.append(
                {
                    "params": p,
                    "mean_rmse": _mean(rmse),
                    "std_rmse": float(np.std(rmse)),
                    "train_velocity_rmse": _mean(r["train"]["velocity_rmse"] for r in res),
                    "train_direction_error": _mean(r["train"]["direction_error"] for r in res),
                    "test_velocity_rmse": _mean(r["test"]["velocity_rmse"] for r in res),
                    "test_direction_error": _mean(r["test"]["direction_error"] for r in res),
                    "mean_fit_time_s": _mean(r["fit_time_s"] for r in res),
                    "all_stable": all(r["stable"] for r in res),
                }
            )
        best = min(rows, key=lambda r: math.inf if math.isnan(r["mean_rmse"]) else r["mean_rmse"])
        chosen[part] = {**cfg.seds, **best["params"]}
        cv_rows[part] = rows
        selection["parts"][part] = {
            "state": PARTS[part][0],
            "best_params": chosen[part],
            "best_score": best["mean_rmse"],
            "results": rows,
        }

    # 2. CDS with the chosen SEDS options: CV folds + the final fit on all CDS trials
    cds_cfg = replace(
        cfg.cds,
        tol=float(cfg.seds["tol"]),
        stability_margin=float(cfg.seds["stability_margin"]),
        max_samples=int(cfg.seds["max_samples"]),
        **{f"{p}_components": int(chosen[p]["n_components"]) for p in PARTS},
        **{f"{p}_objective": str(chosen[p]["objective"]) for p in PARTS},
        **{f"{p}_max_iter": int(chosen[p]["max_iter"]) for p in PARTS},
    )
    rc = (cfg.seed, cfg.rollout_factor, cfg.lag_rel_threshold, cfg.fixation_threshold_px)
    cds_items = [(cds_cfg, fi, *split(fi), *rc) for fi in range(len(folds))]
    cds_items.append((cds_cfg, None, demos, [], *rc))
    t0 = time.perf_counter()
    cds_res = map_fn(_cds_item, cds_items)
    cds_time = time.perf_counter() - t0
    final = cds_res[-1]
    model: CDS = final["model"]
    held = [r for res in cds_res[:-1] for r in res["rollouts"]]
    train_roll = final["rollouts"]

    # 3. rest posture P(q | x): CV over free + obstacle trials, then all of them
    rest_folds = fold_indices(len(rest_demos), cfg.selection.n_folds, cfg.seed)
    rest_cv_train, rest_cv_test = [], []
    for f in rest_folds:
        test = set(f.tolist())
        tr = [d for i, d in enumerate(rest_demos) if i not in test]
        te = [rest_demos[i] for i in f]
        rp = RestPostureModel(cfg.rest_components, random_state=cfg.seed).fit(
            *_rest_xy(tr, cfg.rest_frame)
        )
        for ds, acc in ((tr, rest_cv_train), (te, rest_cv_test)):
            x, q = _rest_xy(ds, cfg.rest_frame)
            acc.append(np.sqrt(np.mean((rp.predict(x) - q) ** 2, axis=0)))
    t0 = time.perf_counter()
    x_all, q_all = _rest_xy(rest_demos, cfg.rest_frame)
    rest = RestPostureModel(cfg.rest_components, random_state=cfg.seed).fit(x_all, q_all)
    rest_fit = time.perf_counter() - t0
    rest_train = np.sqrt(np.mean((rest.predict(x_all) - q_all) ** 2, axis=0))

    # 4. files
    created = "stages.train"
    files = {"cds": save_model(out_dir / "cds.npz", model, created_by=created)}
    for part in PARTS:
        files[part] = save_model(
            out_dir / f"{part}.npz", getattr(model, f"{part}_"), created_by=created
        )
    files["coupling_ea"] = save_model(
        out_dir / "coupling_ea.npz", model.coupling_ea_, created_by=created
    )
    files["coupling_ah"] = save_model(
        out_dir / "coupling_ah.npz", model.coupling_ah_, created_by=created
    )
    files["rest_posture"] = save_model(out_dir / "rest_posture.npz", rest, created_by=created)
    selection["selection_time_s"] = selection_time
    _write_json(out_dir / "selection.json", selection)

    # 5. metrics
    human = _human_lags(demos, cfg.lag_rel_threshold, cfg.fixation_threshold_px)
    per_model: dict[str, Any] = {}
    for part in PARTS:
        ds: SEDS = getattr(model, f"{part}_")
        state = PARTS[part][0]
        best = min(cv_rows[part], key=lambda r: r["mean_rmse"])
        sym = ds.A_ + ds.A_.transpose(0, 2, 1)
        per_model[part] = {
            "state": state,
            "K": int(ds.n_components_),
            "objective": chosen[part]["objective"],
            "max_iter": int(chosen[part]["max_iter"]),
            "fit_time_s": float(ds.fit_time_),
            "n_iter": int(ds.n_iter_),
            "stable": bool(np.all(np.linalg.eigvalsh(sym) < 0)),
            "max_eig_sym_A": float(np.max(np.linalg.eigvalsh(sym))),
            "train": {
                **_vel_scores(ds, demos, state),
                "trajectory_rmse": _mean(r[f"rmse_{part}"] for r in train_roll),
            },
            "held_out": {
                "velocity_rmse": best["test_velocity_rmse"],
                "direction_error": best["test_direction_error"],
                "trajectory_rmse": best["mean_rmse"],
            },
            "cv_train": {
                "velocity_rmse": best["train_velocity_rmse"],
                "direction_error": best["train_direction_error"],
            },
        }
    for name, key in (("coupling_ea", "eye_arm"), ("coupling_ah", "arm_hand")):
        g: GMR = getattr(model, f"{name}_")
        per_model[name] = {
            "K": len(g.priors_),
            "train": {"rmse": final["coupling_train"][key]},
            "held_out": {"rmse": _mean(r["coupling_test"][key] for r in cds_res[:-1])},
        }
    per_model["rest_posture"] = {
        "K": cfg.rest_components,
        "frame": cfg.rest_frame,
        "joints": list(REST_JOINTS),
        "n_trials": len(rest_demos),
        "fit_time_s": rest_fit,
        "train": {"rmse_rad": float(np.mean(rest_train)), "rmse_per_joint_rad": rest_train},
        "held_out": {
            "rmse_rad": float(np.mean(rest_cv_test)),
            "rmse_per_joint_rad": np.mean(rest_cv_test, axis=0),
        },
    }

    def roll_summary(rows):
        return {
            "n": len(rows),
            "all_reached": all(
                r["reached_eye"] and r["reached_arm"] and r["reached_hand"] for r in rows
            ),
            "reached_eye": int(sum(r["reached_eye"] for r in rows)),
            "reached_arm": int(sum(r["reached_arm"] for r in rows)),
            "reached_hand": int(sum(r["reached_hand"] for r in rows)),
            "max_end_norm": {p: max(r[f"end_norm_{p}"] for r in rows) for p in PARTS},
            "lag_conv_pct_mean": _mean(r["lag_conv_pct"] for r in rows),
            "lag_analysis_pct_mean": _mean(r["lag_analysis_pct"] for r in rows),
            "t_arm_s_mean": _mean(r["t_arm_s"] for r in rows),
            "trajectory_rmse": {p: _mean(r[f"rmse_{p}"] for r in rows) for p in PARTS},
        }

    metrics: dict[str, Any] = {
        "n_trials": {"cds": len(demos), "rest_posture": len(rest_demos), "all": len(demos_all)},
        "cds_conditions": list(cfg.cds_conditions),
        "n_folds": len(folds),
        "models": per_model,
        "cds": {
            "tolerances": {"eye": model.eye_tol_, "arm": model.arm_tol_, "hand": model.hand_tol_},
            "fit_time_s": final["fit_time_s"],
            "held_out_rollouts": roll_summary(held),
            "train_rollouts": roll_summary(train_roll),
            "lag": {
                "definition": (
                    "gaze convergence time in % of the arm's, from motion onset; conv: norms "
                    f"under {cfg.lag_rel_threshold:g} x start norm; analysis: gaze entry under "
                    f"{cfg.fixation_threshold_px:g} px / quintic-tail arm arrival (stage analyze)"
                ),
                "rollout_held_out_conv_pct": _mean(r["lag_conv_pct"] for r in held),
                "rollout_held_out_analysis_pct": _mean(r["lag_analysis_pct"] for r in held),
                "human_conv_pct": human["lag_conv_pct_mean"],
                "human_analysis_pct": human["lag_analysis_pct_mean"],
                "human": human,
                "paper_human_pct": {"free": 46.69, "obstacle": 44.45},
            },
        },
        "timing_s": {
            "selection": selection_time,
            "cds_cv_and_fit": cds_time,
            "total": time.perf_counter() - t_start,
        },
        "files": {k: str(v) for k, v in files.items()},
    }
    if rerun_path is not None:
        write_train_view(model, rest, demos, rest_demos, final["paths"], cfg, rerun_path)
    return metrics


# --------------------------------------------------------------------------------- Rerun view
_DATA, _GAUSS, _STREAM, _REPRO, _DEMO = (
    [150, 150, 150],
    [255, 140, 0],
    [80, 160, 255],
    [0, 210, 90],
    [230, 230, 230],
)


def _ellipse(mu: np.ndarray, cov: np.ndarray, n_sd: float = 2.0, n: int = 48) -> np.ndarray:
    """Closed (n+1, 2) outline of the n_sd-sigma ellipse of a 2D Gaussian."""
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return mu + n_sd * np.c_[np.cos(a), np.sin(a)] @ np.linalg.cholesky(cov).T


def _ellipsoids(mu: np.ndarray, cov: np.ndarray, n_sd: float = 2.0) -> dict[str, np.ndarray]:
    """Centres, half sizes and xyzw quaternions of n_sd-sigma ellipsoids of (K, 3) Gaussians."""
    from scipy.spatial.transform import Rotation

    lam, V = np.linalg.eigh(cov)
    V = V * np.where(np.linalg.det(V) < 0, -1.0, 1.0)[:, None, None]
    return {
        "centers": mu,
        "half_sizes": n_sd * np.sqrt(np.maximum(lam, 0.0)),
        "quaternions": Rotation.from_matrix(V).as_quat(),
    }


def _stable_dt(ds: SEDS, horizon_s: float = 6.0, n_steps: int = 600) -> float:
    """Euler step (s) for streamlines: horizon / n_steps, under 0.5 / max_k ||A_k||_2."""
    return min(horizon_s / n_steps, 0.5 / float(np.max(np.linalg.norm(ds.A_, ord=2, axis=(1, 2)))))


def _top2(X: np.ndarray) -> list[int]:
    return sorted(np.argsort(np.var(X, axis=0))[-2:].tolist())


def train_blueprint():
    """Tabs: one view per learned model, and the CDS reproductions over time."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Tabs(
            rrb.Spatial2DView(name="eye DS xi_e (px)", origin="/eye"),
            rrb.Spatial3DView(name="arm DS xi_a (m)", origin="/arm"),
            rrb.Spatial2DView(name="hand DS xi_h (rad, 2 main DoF)", origin="/hand"),
            rrb.Spatial2DView(name="eye-arm coupling (normalised)", origin="/coupling_ea"),
            rrb.Spatial2DView(name="arm-hand coupling (normalised)", origin="/coupling_ah"),
            rrb.Spatial2DView(name="rest posture q | x (m, rad)", origin="/rest_posture"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="CDS ||xi_e|| (px)", origin="/cds/eye"),
                rrb.TimeSeriesView(name="CDS ||xi_a|| (m)", origin="/cds/arm"),
                rrb.TimeSeriesView(name="CDS ||xi_h|| (rad)", origin="/cds/hand"),
                name="CDS reproductions",
            ),
        ),
        collapse_panels=True,
    )


def _log_ds_2d(stream, root: str, ds: SEDS, X: np.ndarray, dims: list[int], repro: list) -> None:
    import rerun as rr

    d = ds.n_dims_
    stream.log(
        f"{root}/data",
        rr.Points2D(X[:, dims], colors=[_DATA], radii=[0.5 if d == 2 else 0.004]),
        static=True,
    )
    cov = ds.covariances_[:, dims][:, :, dims]
    mu = ds.means_[:, dims]
    stream.log(
        f"{root}/gaussians",
        rr.LineStrips2D([_ellipse(m, c) for m, c in zip(mu, cov, strict=True)], colors=[_GAUSS]),
        static=True,
    )
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = hi - lo
    if d == 2:  # velocity field on a grid over the data's box, arrows scaled to 1/20 of the box
        g = np.stack(
            np.meshgrid(
                *(np.linspace(lo[i] - 0.2 * span[i], hi[i] + 0.2 * span[i], 15) for i in range(2))
            ),
            -1,
        ).reshape(-1, 2)
        v = ds.predict(g)
        v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12) * 0.05 * span.max()
        stream.log(
            f"{root}/field", rr.Arrows2D(vectors=v, origins=g, colors=[_STREAM]), static=True
        )
    # streamlines of the DS alone from starts around the data (projected), and CDS reproductions
    rng = np.random.default_rng(0)
    starts = lo + rng.uniform(-0.2, 1.2, size=(12, d)) * span
    dt = _stable_dt(ds)
    lines = ds.rollout(starts, dt, 600).transpose(1, 0, 2)[:, :, dims]
    stream.log(f"{root}/streamlines", rr.LineStrips2D(list(lines), colors=[_STREAM]), static=True)
    stream.log(
        f"{root}/reproductions",
        rr.LineStrips2D([r[:, dims] for r in repro], colors=[_REPRO]),
        static=True,
    )
    stream.log(
        f"{root}/attractor",
        rr.Points2D([ds.attractor_[dims]], colors=[[255, 0, 0]], radii=[2.0 if d == 2 else 0.01]),
        static=True,
    )


def write_train_view(
    model: CDS,
    rest: RestPostureModel,
    demos: Sequence[Mapping],
    rest_demos: Sequence[Mapping],
    paths: Sequence,
    cfg: TrainConfig,
    path: Path | str,
) -> Path:
    """Write ``path`` (.rrd): every learned model with its data, Gaussians (2 sigma), velocity
    field or streamlines and reproductions, and the CDS rollouts over time; with a blueprint."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    stream = rr.RecordingStream("reach_grasp_train", recording_id="train")
    stream.save(tmp, default_blueprint=train_blueprint())
    stream.log(
        "/",
        rr.TextDocument(
            "Learned models (stage train). Gaussians: 2-sigma outlines; blue: DS streamlines "
            "from random starts or the velocity field; green: CDS reproductions from the trial "
            "starts; grey: "
            "data. Couplings are drawn with each axis divided by its data range. Rest posture: "
            f"x = {'palm - target' if cfg.rest_frame == 'target' else 'palm'} (m, table frame)."
        ),
        static=True,
    )
    xe, xa, xh = (_stack(demos, k) for k in ("xi_e", "xi_a", "xi_h"))
    _log_ds_2d(stream, "/eye", model.eye_, xe, [0, 1], [r.xi_e for r in paths])
    _log_ds_2d(stream, "/hand", model.hand_, xh, _top2(xh), [r.xi_h for r in paths])
    # arm in 3D
    arm = model.arm_
    stream.log("/arm/data", rr.Points3D(xa, colors=[_DATA], radii=[0.002]), static=True)
    stream.log(
        "/arm/gaussians",
        rr.Ellipsoids3D(
            **_ellipsoids(arm.means_[:, :3], arm.covariances_[:, :3, :3]),
            colors=[_GAUSS],
            fill_mode="majorwireframe",
        ),
        static=True,
    )
    lo, hi = xa.min(axis=0), xa.max(axis=0)
    starts = lo + np.random.default_rng(0).uniform(-0.2, 1.2, size=(16, 3)) * (hi - lo)
    lines = arm.rollout(starts, _stable_dt(arm), 600).transpose(1, 0, 2)
    stream.log("/arm/streamlines", rr.LineStrips3D(list(lines), colors=[_STREAM]), static=True)
    stream.log(
        "/arm/reproductions", rr.LineStrips3D([r.xi_a for r in paths], colors=[_REPRO]), static=True
    )
    stream.log(
        "/arm/attractor",
        rr.Points3D([arm.attractor_], colors=[[255, 0, 0]], radii=[0.008]),
        static=True,
    )
    # couplings: (Psi, main slave dim), normalised by the data ranges
    for root, g, master, slave in (
        ("/coupling_ea", model.coupling_ea_, xe, xa),
        ("/coupling_ah", model.coupling_ah_, xa, xh),
    ):
        psi = np.linalg.norm(master, axis=1)
        j = int(np.argmax(np.var(slave, axis=0)))
        scale = np.array([np.ptp(psi) or 1.0, np.ptp(slave[:, j]) or 1.0])
        pts = np.c_[psi, slave[:, j]] / scale
        stream.log(f"{root}/data", rr.Points2D(pts, colors=[_DATA], radii=[0.004]), static=True)
        idx = [0, 1 + j]
        mu = g.means_[:, idx] / scale
        cov = g.covariances_[:, idx][:, :, idx] / np.outer(scale, scale)
        stream.log(
            f"{root}/gaussians",
            rr.LineStrips2D(
                [_ellipse(m, c) for m, c in zip(mu, cov, strict=True)], colors=[_GAUSS]
            ),
            static=True,
        )
        grid = np.linspace(0.0, psi.max() * 1.1, 200)
        reg = g.predict(grid[:, None])[:, j]
        stream.log(
            f"{root}/regression",
            rr.LineStrips2D([np.c_[grid, reg] / scale], colors=[_STREAM]),
            static=True,
        )
    # rest posture: each joint against the dominant hand coordinate, data and E[q | x] on the data
    x, q = _rest_xy(rest_demos, cfg.rest_frame)
    i = int(np.argmax(np.var(x, axis=0)))
    q_hat = rest.predict(x)
    palette = [[255, 99, 71], [65, 105, 225], [50, 205, 50], [238, 130, 238]]
    for jn, name in enumerate(REST_JOINTS):
        stream.log(
            f"/rest_posture/{name}/data",
            rr.Points2D(np.c_[x[:, i], q[:, jn]], colors=[palette[jn]], radii=[0.002]),
            static=True,
        )
        order = np.argsort(x[:, i])
        stream.log(
            f"/rest_posture/{name}/E_q_given_x",
            rr.Points2D(
                np.c_[x[order, i], q_hat[order, jn]], colors=[[255, 255, 255]], radii=[0.0015]
            ),
            static=True,
        )
        mu = rest.gmr_.means_[:, [i, 3 + jn]]
        cov = rest.gmr_.covariances_[:, [i, 3 + jn]][:, :, [i, 3 + jn]]
        stream.log(
            f"/rest_posture/{name}/gaussians",
            rr.LineStrips2D(
                [_ellipse(m, c) for m, c in zip(mu, cov, strict=True)], colors=[palette[jn]]
            ),
            static=True,
        )
    # CDS reproductions vs demos over time (first 6 trials)
    for d, r in list(zip(demos, paths, strict=True))[:6]:
        for part, key in (("eye", "xi_e"), ("arm", "xi_a"), ("hand", "xi_h")):
            for kind, arr, t in (("cds", getattr(r, key), r.t), ("human", d[key], d["t"])):
                stream.send_columns(
                    f"/cds/{part}/{d['trial_id']}/{kind}",
                    indexes=[rr.TimeColumn("t", duration=t)],
                    columns=rr.Scalars.columns(scalars=np.linalg.norm(arr, axis=1)),
                )
    stream.flush()
    stream.disconnect()
    tmp.replace(path)
    return path


def run(
    clean_dir: Path | str,
    models_dir: Path | str,
    metrics_path: Path | str,
    rerun_path: Path | str | None,
    cfg: TrainConfig,
    map_fn: Callable[[Callable, list], list] | None = None,
) -> dict[str, Any]:
    """Read the clean tables, :func:`train`, write the metrics JSON; returns the metrics."""
    clean_dir = Path(clean_dir)
    for name in ("trials.parquet", "samples.parquet"):
        if not (clean_dir / name).is_file():
            raise FileNotFoundError(
                f"train: {clean_dir / name} not found; run `pipeline preprocess`"
            )
    trials = pd.read_parquet(clean_dir / "trials.parquet")
    samples = pd.read_parquet(clean_dir / "samples.parquet")
    metrics = train(samples, trials, cfg, models_dir, map_fn, rerun_path)
    metrics["config"] = {**asdict(cfg), "cds": asdict(cfg.cds)}
    _write_json(Path(metrics_path), metrics)
    return metrics
