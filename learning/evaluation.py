"""How well the learned models reproduce the humans: CDS rollouts, lags, couplings, postures.

Both lag definitions come from ``params.yaml`` ``analysis``: the *convergence* lag
(``analysis.convergence``: gaze time over arm time, each the first time the norm falls under a
fraction of its start norm) and the *analysis* lag (``analysis.lag`` (gaze entry under the fixation
threshold for ``min_dwell_s``, over the arm's arrival by the quintic-tail fit;
:func:`analysis.lag.target_lag`). Human and model reaches are measured by the same functions.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from analysis.lag import ConvergenceLag, LagParams, target_lag
from learning.demos import PARTS, rest_xy, stack
from models.cds import CDS, CDSConfig, CDSRollout, convergence_lag, convergence_time
from models.rest_posture import RestPostureModel
from models.selection import moving_mask, trajectory_rmse, velocity_metrics


def mean(xs: Any) -> float:
    """Mean of the finite values (NaN when there are none)."""
    vals = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return float(np.mean(vals)) if vals else math.nan


@dataclass(frozen=True)
class LagDefinitions:
    """Both lag definitions: the analysis's (``analysis.lag``) and the convergence one
    (``analysis.convergence``)."""

    analysis: LagParams
    convergence: ConvergenceLag


def lag_pair(
    t: np.ndarray, xi_e: np.ndarray, xi_a: np.ndarray, lag: LagDefinitions, n_analysis: int = 0
) -> tuple[float, float]:
    """(convergence lag, analysis lag) of one reach, in % of the arm's time; the analysis lag
    over the first ``n_analysis`` samples (0: all)."""
    conv = convergence_lag(xi_e, xi_a, float(t[1] - t[0]), lag.convergence.fraction)
    m = n_analysis or len(t)
    return conv, target_lag(t[:m], xi_e[:m], xi_a[:m], lag.analysis)["lag_target"]


def analysis_window(xi_a: np.ndarray, arm_tol: float, n_demo: int) -> int:
    """Samples of a rollout the analysis lag sees: up to the model's grasp (the arm within its
    tolerance, where Algorithm 1 stops it) and as many samples of rest after it as the
    demonstration has (``n_demo``). The arm-arrival tail fit needs the hand at rest after the
    arrival, as the human margins give it; over the whole rollout (``rollout_factor`` times the
    demonstration) its search grid is too coarse and lands on its bound."""
    at = np.flatnonzero(np.linalg.norm(xi_a, axis=1) <= arm_tol)
    return min(len(xi_a), (int(at[0]) if at.size else len(xi_a)) + n_demo)


def human_lags(
    demos: Sequence[Mapping], lag: LagDefinitions, analysis: pd.Series | None = None
) -> dict[str, float]:
    """Mean and sd of both lags over the human demonstrations. ``analysis``: the analysis lag
    per trial id as the analyze stage measures it (with the margins of the clean trials), used
    instead of the demos' own for the analysis definition."""
    conv, ana = zip(*(lag_pair(d["t"], d["xi_e"], d["xi_a"], lag) for d in demos), strict=True)
    if analysis is not None:
        ana = tuple(float(analysis.get(d["trial_id"], np.nan)) for d in demos)
    return {
        "lag_conv_pct_mean": mean(conv),
        "lag_conv_pct_sd": float(np.nanstd(conv)),
        "lag_analysis_pct_mean": mean(ana),
        "lag_analysis_pct_sd": float(np.nanstd(ana)),
    }


def rollouts(
    model: CDS, demos: Sequence[Mapping], factor: float, lag: LagDefinitions
) -> tuple[list[dict[str, Any]], list[CDSRollout]]:
    """Roll the CDS out from each demo's start for ``factor`` times its duration: one row per
    demo (end norms, attractors reached, convergence times, both lags, RMSE over the demo's own
    duration) and the rollouts."""
    rows, paths = [], []
    rel = lag.convergence.fraction
    for d in demos:
        n = math.ceil(factor * (len(d["xi_e"]) - 1))
        r = model.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], d["dt"], n)
        ends = [float(np.linalg.norm(x[-1])) for x in (r.xi_e, r.xi_a, r.xi_h)]
        window = analysis_window(r.xi_a, model.arm_tol_, len(d["xi_a"]))
        conv, ana = lag_pair(r.t, r.xi_e, r.xi_a, lag, window)
        m = min(len(d["xi_a"]) - 1, n) + 1
        rows.append(
            {
                "trial_id": d["trial_id"],
                "end_norm_eye": ends[0],
                "end_norm_arm": ends[1],
                "end_norm_hand": ends[2],
                "reached_eye": ends[0] <= model.eye_tol_,
                "reached_arm": ends[1] <= model.arm_tol_,
                "reached_hand": ends[2] <= model.hand_tol_,
                "t_eye_s": convergence_time(r.xi_e, d["dt"], rel),
                "t_arm_s": convergence_time(r.xi_a, d["dt"], rel),
                "t_hand_s": convergence_time(r.xi_h, d["dt"], rel),
                "lag_conv_pct": conv,
                "lag_analysis_pct": ana,
                "rmse_eye": trajectory_rmse(r.xi_e[:m], d["xi_e"][:m]),
                "rmse_arm": trajectory_rmse(r.xi_a[:m], d["xi_a"][:m]),
                "rmse_hand": trajectory_rmse(r.xi_h[:m], d["xi_h"][:m]),
            }
        )
        paths.append(r)
    return rows, paths


def rollout_summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Attractors reached, end norms, lags and RMSE over a set of rollouts."""
    return {
        "n": len(rows),
        "all_reached": all(
            r["reached_eye"] and r["reached_arm"] and r["reached_hand"] for r in rows
        ),
        "reached_eye": int(sum(r["reached_eye"] for r in rows)),
        "reached_arm": int(sum(r["reached_arm"] for r in rows)),
        "reached_hand": int(sum(r["reached_hand"] for r in rows)),
        "max_end_norm": {p: max(r[f"end_norm_{p}"] for r in rows) for p in PARTS},
        "lag_conv_pct_mean": mean(r["lag_conv_pct"] for r in rows),
        "lag_analysis_pct_mean": mean(r["lag_analysis_pct"] for r in rows),
        "lag_defined": {
            k: int(sum(math.isfinite(r[f"lag_{k}_pct"]) for r in rows))
            for k in ("analysis", "conv")
        },
        "t_arm_s_mean": mean(r["t_arm_s"] for r in rows),
        "trajectory_rmse": {p: mean(r[f"rmse_{p}"] for r in rows) for p in PARTS},
    }


def coupling_rmse(model: CDS, demos: Sequence[Mapping]) -> dict[str, float]:
    """RMSE of the couplings' E[slave | Psi] against the demos' slave states."""
    if not demos:
        return {"eye_arm": math.nan, "arm_hand": math.nan}
    xe, xa, xh = (stack(demos, k) for k in ("xi_e", "xi_a", "xi_h"))
    pe = np.linalg.norm(xe, axis=1, keepdims=True)
    pa = np.linalg.norm(xa, axis=1, keepdims=True)
    return {
        "eye_arm": trajectory_rmse(model.coupling_ea_.predict(pe), xa),
        "arm_hand": trajectory_rmse(model.coupling_ah_.predict(pa), xh),
    }


def ds_velocities(model: CDS, part: str, demos: Sequence[Mapping]) -> np.ndarray:
    """One DS of the CDS alone at the demos' states (n_samples, d): its field, times the gate at
    the demo's phase for a gated eye (the phase runs from each demo's first sample)."""
    state = PARTS[part][0]
    X = stack(demos, state)
    if part == "eye" and model.gated:
        t = np.concatenate([np.arange(len(d[state])) * d["dt"] for d in demos])
        return model.eye_.predict(X, model.eye_.phase(t))
    return getattr(model, f"{part}_").predict(X)


def ds_velocity_metrics(model: CDS, demos: Sequence[Mapping]) -> dict[str, dict[str, float]]:
    """Per DS (:func:`ds_velocities`) against the demos' velocities: ``velocity_rmse``,
    ``direction_error`` over all samples and ``direction_error_moving`` over the moving ones
    (:func:`models.selection.moving_mask`)."""
    out = {}
    for part, (state, _) in PARTS.items():
        vel = [d[state + "_dot"] for d in demos]
        pred, v = ds_velocities(model, part, demos), np.vstack(vel)
        mov = moving_mask(vel)
        out[part] = velocity_metrics(pred, v)
        out[part]["direction_error_moving"] = velocity_metrics(pred[mov], v[mov])["direction_error"]
    return out


@dataclass(frozen=True)
class CdsJob:
    """One CDS fit: a cross-validation fold (``fold`` int) or the final fit (``fold`` None, which
    is evaluated on its own training demos and returns the model and its rollouts)."""

    config: CDSConfig
    fold: int | None
    train: tuple[Mapping, ...]
    test: tuple[Mapping, ...]
    seed: int
    rollout_factor: float
    lag: LagDefinitions


def fit_cds(job: CdsJob) -> dict[str, Any]:
    """Fit the CDS of one job, roll it out and score its couplings (a ``map_fn`` item)."""
    t0 = time.perf_counter()
    model = CDS(job.config, random_state=job.seed).fit(job.train)
    out: dict[str, Any] = {"fold": job.fold, "fit_time_s": time.perf_counter() - t0}
    evaluated = job.test if job.fold is not None else job.train
    out["rollouts"], paths = rollouts(model, evaluated, job.rollout_factor, job.lag)
    out["coupling_train"] = coupling_rmse(model, job.train)
    out["coupling_test"] = coupling_rmse(model, job.test)
    if job.fold is not None:
        out["velocity_test"] = ds_velocity_metrics(model, job.test)
    if job.fold is None:
        out["model"] = model
        out["paths"] = paths
    return out


def rest_posture_cv(
    demos: Sequence[Mapping], folds: Sequence[np.ndarray], n_components: int, frame: str, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint RMSE (rad) of ``P(q | x)`` on the training and the held-out demos of each fold,
    as (n_folds, 4) arrays."""
    train_rmse, test_rmse = [], []
    for f in folds:
        held = set(f.tolist())
        tr = [d for i, d in enumerate(demos) if i not in held]
        te = [demos[i] for i in f]
        model = RestPostureModel(n_components, random_state=seed).fit(*rest_xy(tr, frame))
        for part, acc in ((tr, train_rmse), (te, test_rmse)):
            x, q = rest_xy(part, frame)
            acc.append(np.sqrt(np.mean((model.predict(x) - q) ** 2, axis=0)))
    return np.asarray(train_rmse), np.asarray(test_rmse)
