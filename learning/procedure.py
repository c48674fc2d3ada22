"""The learning procedure of the train stage (Lukic et al., sections IV.B and V), in named steps.

1. :func:`select_seds`: per DS (eye, arm, hand), a grid search over the SEDS options with k-fold
   cross-validation over *trials*, on the trajectory RMSE of the held-out trials reproduced from
   their first sample; every (DS, grid point, fold) fit is one item of ``map_fn``.
2. :func:`fit_cds`: the CDS (:class:`models.cds.CDS`) with the chosen options on the CDS trials
   (``cds_conditions``, free reaches by default: the paper's obstacle reach is two free segments
   through a via-point), cross-validated over the same folds (rollouts from the held-out starts
   must reach all three attractors), then fitted on all of them.
3. :func:`fit_rest_posture`: ``P(q | x)`` (:class:`models.rest_posture.RestPostureModel`) on free
   AND obstacle trials, q the rest joints (rad), x the palm relative to the target (m, table
   axes; ``rest_posture.frame``).
4. :func:`model_metrics`: the figures of every model, the lags beside the human ones.

:func:`learn` runs them all and returns a :class:`LearnedModels`; the stage writes the files.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from analysis import paper_values as pv
from analysis.lag import trial_lags
from learning.config import TrainConfig
from learning.demos import PARTS, build_demos, part_demos, rest_xy
from learning.evaluation import (
    CdsJob,
    LagDefinitions,
    ds_velocity_metrics,
    human_lags,
    mean,
    rest_posture_cv,
    rollout_summary,
)
from learning.evaluation import fit_cds as fit_cds_job
from models.cds import CDS, CDSConfig
from models.rest_posture import RestPostureModel
from models.selection import (
    fold_jobs,
    grid_points,
    kfold,
    score_fold,
    summarise_grid,
)
from recording.vocabulary import REST_JOINTS

MapFn = Callable[[Callable, Sequence], list]


def _serial(fn: Callable, items: Sequence, **_: Any) -> list:
    return [fn(x) for x in items]


def _failed_fold(job: Any, failure: Any) -> dict[str, Any]:
    """The score of a SEDS fold fit that gave no result: NaN everywhere, never chosen."""
    nan = {k: float("nan") for k in ("velocity_rmse", "direction_error", "direction_error_moving")}
    return {
        "tag": job.tag,
        "params": job.params,
        "fold": job.fold,
        "test_rmse": [float("nan")] * len(job.test),
        "train": nan,
        "test": nan,
        "fit_time_s": float("nan"),
        "stable": False,
        "failed": f"{failure.kind}: {failure.message}",
    }


def _failed_cds(job: CdsJob, failure: Any) -> dict[str, Any]:
    if job.fold is None:
        raise RuntimeError(f"the final CDS fit failed: {failure.kind}: {failure.message}")
    nan = {"eye_arm": float("nan"), "arm_hand": float("nan")}
    return {
        "fold": job.fold,
        "fit_time_s": float("nan"),
        "rollouts": [],
        "coupling_train": nan,
        "coupling_test": nan,
        "failed": f"{failure.kind}: {failure.message}",
    }


@dataclass
class LearnedModels:
    """What :func:`learn` produces: the models, the selection record and the metrics."""

    cds: CDS
    rest: RestPostureModel
    selection: dict[str, Any]
    metrics: dict[str, Any]
    demos: list[dict[str, Any]]
    rest_demos: list[dict[str, Any]]
    paths: list[Any]


def _split(demos: Sequence[dict], folds: Sequence[np.ndarray], i: int) -> tuple[tuple, tuple]:
    held = set(folds[i].tolist())
    return (
        tuple(d for j, d in enumerate(demos) if j not in held),
        tuple(demos[j] for j in folds[i]),
    )


def select_seds(
    demos: Sequence[dict], folds: Sequence[np.ndarray], cfg: TrainConfig, map_fn: MapFn
) -> dict[str, Any]:
    """Step 1: the grid search of every DS in one map; returns the selection record."""
    points = grid_points(cfg.selection.grid.as_dict())
    base = dataclasses.asdict(cfg.seds)
    jobs = [
        job
        for part in PARTS
        for job in fold_jobs(
            part_demos(demos, part),
            points,
            folds,
            base_params=base,
            random_state=cfg.seed,
            tag=part,
        )
    ]
    t0 = time.perf_counter()
    scores = map_fn(
        score_fold, jobs, keys=lambda j: f"{j.tag}/{j.params}/fold{j.fold}", on_failure=_failed_fold
    )
    selection: dict[str, Any] = {
        "metric": "trajectory_rmse",
        "n_folds": len(folds),
        "folds": [[demos[i]["trial_id"] for i in f] for f in folds],
        "grid": cfg.selection.grid.as_dict(),
        "base": base,
        "parts": {},
        "selection_time_s": time.perf_counter() - t0,
    }
    for part in PARTS:
        res = summarise_grid([s for s in scores if s["tag"] == part], points, len(folds))
        selection["parts"][part] = {
            "state": PARTS[part][0],
            "best_params": {**base, **res.best_params},
            "best_score": res.best_score,
            "results": res.results,
        }
    return selection


def cds_config(cfg: TrainConfig, selection: Mapping[str, Any]) -> CDSConfig:
    """The CDS hyper-parameters: the couplings' options and the chosen SEDS options per DS."""
    chosen = {p: selection["parts"][p]["best_params"] for p in PARTS}
    return CDSConfig(
        **dataclasses.asdict(cfg.cds),
        tol=cfg.seds.tol,
        stability_margin=cfg.seds.stability_margin,
        max_samples=cfg.seds.max_samples,
        **{f"{p}_components": int(chosen[p]["n_components"]) for p in PARTS},
        **{f"{p}_objective": str(chosen[p]["objective"]) for p in PARTS},
        **{f"{p}_max_iter": int(chosen[p]["max_iter"]) for p in PARTS},
    )


def fit_cds(
    demos: Sequence[dict],
    folds: Sequence[np.ndarray],
    config: CDSConfig,
    cfg: TrainConfig,
    lag: LagDefinitions,
    map_fn: MapFn,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Step 2: the CV folds and the final fit in one map; returns (fold results, final)."""
    jobs = [
        CdsJob(config, i, *_split(demos, folds, i), cfg.seed, cfg.rollout_factor, lag)
        for i in range(len(folds))
    ]
    jobs.append(CdsJob(config, None, tuple(demos), (), cfg.seed, cfg.rollout_factor, lag))
    results = map_fn(fit_cds_job, jobs, keys=lambda j: f"cds/fold{j.fold}", on_failure=_failed_cds)
    return results[:-1], results[-1]


def fit_rest_posture(
    demos: Sequence[dict], cfg: TrainConfig
) -> tuple[RestPostureModel, dict[str, Any]]:
    """Step 3: ``P(q | x)`` cross-validated over its own folds, then fitted on all trials."""
    rp = cfg.rest_posture
    folds = kfold(len(demos), cfg.selection.n_folds, cfg.seed)
    _, cv_test = rest_posture_cv(demos, folds, rp.n_components, rp.frame, cfg.seed)
    t0 = time.perf_counter()
    x, q = rest_xy(demos, rp.frame)
    model = RestPostureModel(rp.n_components, random_state=cfg.seed).fit(x, q)
    fit_time = time.perf_counter() - t0
    train = np.sqrt(np.mean((model.predict(x) - q) ** 2, axis=0))
    return model, {
        "K": rp.n_components,
        "frame": rp.frame,
        "joints": list(REST_JOINTS),
        "n_trials": len(demos),
        "fit_time_s": fit_time,
        "train": {"rmse_rad": float(np.mean(train)), "rmse_per_joint_rad": train},
        "held_out": {
            "rmse_rad": float(np.mean(cv_test)),
            "rmse_per_joint_rad": np.mean(cv_test, axis=0),
        },
    }


def _ds_metrics(
    model: CDS,
    demos: Sequence[dict],
    selection: Mapping,
    train_rows: Sequence[Mapping],
    folds_res: Sequence[Mapping[str, Any]],
) -> dict[str, Any]:
    """Per DS: the chosen options, the final fit, its training figures, the held-out figures of
    model selection (``held_out``, ``cv_train``: a SEDS of the chosen options alone) and of
    the CDS's own DS in its cross-validation folds (``cds_held_out``: for a gated eye, the field
    times the gate at the human's phase)."""
    out: dict[str, Any] = {}
    train_vel = ds_velocity_metrics(model, demos)
    cv = [r["velocity_test"] for r in folds_res if "velocity_test" in r]
    for part, (state, _) in PARTS.items():
        ds = model.eye_field_ if part == "eye" else getattr(model, f"{part}_")
        chosen = selection["parts"][part]
        best = min(
            chosen["results"],
            key=lambda r: math.inf if math.isnan(r["mean_rmse"]) else r["mean_rmse"],
        )
        out[part] = {
            "state": state,
            "K": int(ds.n_components_),
            "objective": chosen["best_params"]["objective"],
            "max_iter": int(chosen["best_params"]["max_iter"]),
            "fit_time_s": float(ds.fit_time_),
            "n_iter": int(ds.n_iter_),
            "stable": ds.is_stable(),
            "lyapunov": ds.lyapunov,
            "max_eig_lyapunov": ds.max_eig_lyapunov(),  # of P A_k + A_k^T P: the condition in use
            "max_eig_sym_A": ds.max_eig_sym_A(),  # Euclidean V; may be > 0 with a learned P
            "train": {
                **train_vel[part],
                "trajectory_rmse": mean(r[f"rmse_{part}"] for r in train_rows),
            },
            "held_out": {
                "velocity_rmse": best["test_velocity_rmse"],
                "direction_error": best["test_direction_error"],
                "direction_error_moving": best["test_direction_error_moving"],
                "trajectory_rmse": best["mean_rmse"],
            },
            "cv_train": {
                "velocity_rmse": best["train_velocity_rmse"],
                "direction_error": best["train_direction_error"],
                "direction_error_moving": best["train_direction_error_moving"],
            },
            "cds_held_out": {k: mean(c[part][k] for c in cv) for k in train_vel[part]},
        }
    return out


def model_metrics(
    model: CDS,
    demos: Sequence[dict],
    selection: Mapping[str, Any],
    folds_res: Sequence[Mapping[str, Any]],
    final: Mapping[str, Any],
    lag: LagDefinitions,
    human_analysis: pd.Series | None = None,
) -> dict[str, Any]:
    """Step 4: the figures of the three DS, the couplings and the CDS, lags beside the human's.
    ``human_analysis``: the analyze stage's lag per demo trial (%), when the clean tables are at
    hand; otherwise the demos' own lag is used."""
    per_model = _ds_metrics(model, demos, selection, final["rollouts"], folds_res)
    for name, key in (("coupling_ea", "eye_arm"), ("coupling_ah", "arm_hand")):
        per_model[name] = {
            "K": len(getattr(model, f"{name}_").priors_),
            "train": {"rmse": final["coupling_train"][key]},
            "held_out": {"rmse": mean(r["coupling_test"][key] for r in folds_res)},
        }
    held = [r for res in folds_res for r in res["rollouts"]]
    human = human_lags(demos, lag, human_analysis)
    cds = {
        "tolerances": {"eye": model.eye_tol_, "arm": model.arm_tol_, "hand": model.hand_tol_},
        "fit_time_s": final["fit_time_s"],
        "held_out_rollouts": rollout_summary(held),
        "train_rollouts": rollout_summary(final["rollouts"]),
        "lag": {
            "definition": (
                "gaze time in % of the arm's, from motion onset; conv: norms under "
                f"{lag.convergence.fraction:g} x start norm; analysis: gaze entry under "
                f"{lag.analysis.fixation_threshold_px:g} px for {lag.analysis.min_dwell_s:g} s / "
                f"{lag.analysis.arm_method} "
                "arm arrival (params analysis.lag, as the analyze stage)"
            ),
            "rollout_held_out_conv_pct": mean(r["lag_conv_pct"] for r in held),
            "rollout_held_out_analysis_pct": mean(r["lag_analysis_pct"] for r in held),
            "human_conv_pct": human["lag_conv_pct_mean"],
            "human_analysis_pct": human["lag_analysis_pct_mean"],
            "human": human,
            "paper_human_pct": {"free": pv.LAG_FREE.mean, "obstacle": pv.LAG_OBSTACLE.mean},
        },
    }
    return {"models": per_model, "cds": cds}


def learn(
    samples: pd.DataFrame,
    trials: pd.DataFrame,
    cfg: TrainConfig,
    lag: LagDefinitions,
    map_fn: MapFn | None = None,
    margins: pd.DataFrame | None = None,
    gaze: pd.DataFrame | None = None,
) -> LearnedModels:
    """Select, fit and evaluate every model from the clean tables (steps 1-4). ``margins``
    (``margins.parquet``) give the human lag the hand at rest after the grasp and ``gaze``
    (``gaze.parquet``) the eye tracker's samples, as in the analyze stage."""
    t_start = time.perf_counter()
    map_fn = map_fn or _serial
    demos_all = build_demos(samples, trials)
    demos = [d for d in demos_all if d["condition"] in cfg.cds_conditions]
    rest_demos = [d for d in demos_all if d["condition"] in cfg.rest_conditions]
    if len(demos) < 2 or len(rest_demos) < 2:
        raise ValueError(
            f"train: need at least 2 clean trials for the CDS ({cfg.cds_conditions}: "
            f"{len(demos)}) and the rest posture ({cfg.rest_conditions}: {len(rest_demos)})"
        )
    folds = kfold(len(demos), cfg.selection.n_folds, cfg.seed)
    selection = select_seds(demos, folds, cfg, map_fn)
    t0 = time.perf_counter()
    folds_res, final = fit_cds(demos, folds, cds_config(cfg, selection), cfg, lag, map_fn)
    cds_time = time.perf_counter() - t0
    model: CDS = final["model"]
    rest, rest_metrics = fit_rest_posture(rest_demos, cfg)
    ids = {d["trial_id"] for d in demos}
    human_analysis = trial_lags(
        samples[samples["trial_id"].isin(ids)], trials, lag.analysis, margins, gaze
    ).set_index("trial_id")["lag_target"]
    metrics = model_metrics(model, demos, selection, folds_res, final, lag, human_analysis)
    metrics["models"]["rest_posture"] = rest_metrics
    metrics = {
        "n_trials": {"cds": len(demos), "rest_posture": len(rest_demos), "all": len(demos_all)},
        "cds_conditions": list(cfg.cds_conditions),
        "n_folds": len(folds),
        **metrics,
        "timing_s": {
            "selection": selection["selection_time_s"],
            "cds_cv_and_fit": cds_time,
            "total": time.perf_counter() - t_start,
        },
    }
    return LearnedModels(model, rest, selection, metrics, demos, rest_demos, final["paths"])
