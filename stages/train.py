"""Stage ``train``: learn the CDS controller and the rest-posture model from the clean cohort.

Reads ``trials.parquet`` and ``samples.parquet``, runs the learning procedure
(:func:`learning.procedure.learn`: SEDS model selection by cross-validation, the CDS of
Algorithm 1, the rest posture ``P(q | x)``, their evaluation with the lag definition of
``analysis.lag``) and writes into ``--models``: ``cds.npz``, ``eye.npz``, ``arm.npz``,
``hand.npz``, ``coupling_ea.npz``, ``coupling_ah.npz``, ``rest_posture.npz`` (versioned npz,
:mod:`models.model_io`, no pickle), ``selection.json`` and ``evaluation.json`` (their wall-clock
fit times in ``--timing``/``train.json``, :mod:`artifacts.timing`); the metrics JSON; and the
Rerun view.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.lag import ConvergenceLag, LagParams
from artifacts import headline, write_csv, write_json
from artifacts.timing import split_timing
from learning.config import TrainConfig
from learning.evaluation import LagDefinitions
from learning.procedure import LearnedModels, learn
from models.model_io import save_model
from preprocessing.cohort import read_gaze, read_margins, read_tables
from stages import SideOutputs, StageError

HELP = "fit SEDS, the CDS, the rest-posture model; model selection"
PARAMS = {
    "cfg": ("train", TrainConfig),
    "lag": ("analysis.lag", LagParams),
    "convergence": ("analysis.convergence", ConvergenceLag),
}
USES_EXECUTOR = True
INPUTS = ("clean",)

MapFn = Callable[[Callable, Sequence], list]
CREATED_BY = "stages.train"
_DS_HEADLINE = ("K", "held_out.velocity_rmse", "held_out.direction_error",
                "held_out.direction_error_moving", "held_out.trajectory_rmse")  # fmt: skip
HEADLINE = (
    *(f"models.{part}.{key}" for part in ("eye", "arm", "hand") for key in _DS_HEADLINE),
    "models.rest_posture.held_out.rmse_rad",
    "cds.held_out_rollouts.all_reached", "cds.train_rollouts.all_reached",
    "cds.lag.rollout_held_out_analysis_pct", "cds.lag.human_analysis_pct",
    "cds.lag.rollout_held_out_conv_pct", "cds.lag.human_conv_pct",
    "cds.aperture.rollout_peak_fraction", "cds.aperture.human_peak_fraction",
)  # fmt: skip
"""The figures of the full evaluation (``evaluation.json`` beside the models) that go to the
DVC metrics: results only, so that ``dvc.lock`` is the same on every machine (the fit times are
in ``<timing>/train.json``)."""


def save_models(learned: LearnedModels, models_dir: Path | str) -> dict[str, Path]:
    """Every model file and ``selection.json``; returns name -> path."""
    d = Path(models_dir)
    model = learned.cds
    parts = {
        "cds": model,
        "eye": model.eye_,
        "arm": model.arm_,
        "hand": model.hand_,
        "coupling_ea": model.coupling_ea_,
        "coupling_ah": model.coupling_ah_,
        "rest_posture": learned.rest,
    }
    files = {k: save_model(d / f"{k}.npz", m, created_by=CREATED_BY) for k, m in parts.items()}
    files["selection"] = write_json(d / "selection.json", split_timing(learned.selection)[0])
    return files


def run(
    clean_dir: Path | str,
    models_dir: Path | str,
    cfg: TrainConfig,
    lag: LagDefinitions,
    side: SideOutputs,
    map_fn: MapFn | None = None,
) -> dict[str, Any]:
    """Read the clean tables, learn, write the models and their full evaluation
    (``evaluation.json``), the headline metrics, the CV curves and the view (``side``); returns
    the evaluation. Wall-clock times go to ``side.timing_dir(models_dir)``."""
    trials, samples = read_tables(clean_dir)
    try:
        learned = learn(
            samples, trials, cfg, lag, map_fn, read_margins(clean_dir), read_gaze(clean_dir)
        )
    except ValueError as exc:
        raise StageError(str(exc)) from None
    files = save_models(learned, models_dir)
    metrics = {
        **learned.metrics,
        "files": {k: str(v) for k, v in files.items()},
        "config": {"train": dataclasses.asdict(cfg), "lag": dataclasses.asdict(lag)},
    }
    kept, timed = split_timing(metrics)
    write_json(Path(models_dir) / "evaluation.json", kept)
    timing = {"evaluation": timed, "selection": split_timing(learned.selection)[1]}
    write_json(side.timing_dir(models_dir) / "train.json", timing)
    write_json(side.metrics, headline(kept, HEADLINE), sort_keys=False)
    if side.plots is not None:
        write_csv(cv_curves(learned.selection), Path(side.plots) / "cv_curves.csv")
    if side.rerun is not None:
        from views.train import write_train_view

        write_train_view(
            learned.cds, learned.rest, learned.demos, learned.rest_demos, learned.paths,
            cfg.rest_posture.frame, side.rerun,
        )  # fmt: skip
    return metrics


def cv_curves(selection: dict[str, Any]) -> pd.DataFrame:
    """One row per DS and grid point: the held-out trajectory RMSE over K (the DVC plot)."""
    rows = [
        {"ds": part, **r["params"], "mean_rmse": r["mean_rmse"], "std_rmse": r["std_rmse"]}
        for part, sel in selection["parts"].items()
        for r in sel["results"]
    ]
    return pd.DataFrame(rows)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--clean", type=Path, default=Path("data/clean"), help="clean tables folder")
    p.add_argument("--models", type=Path, default=Path("out/models"), help="model files folder")
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/train.json"))
    p.add_argument("--rerun", type=Path, default=None, help="write the models' .rrd view here")
    p.add_argument("--plots", type=Path, default=None, help="folder of the plot tables")
    p.add_argument(
        "--timing", type=Path, default=Path("out/timing"), help="folder of the wall-clock timings"
    )


def main(
    args: argparse.Namespace,
    map_fn: MapFn,
    cfg: TrainConfig,
    lag: LagParams,
    convergence: ConvergenceLag,
) -> int:
    lags = LagDefinitions(lag, convergence)
    m = run(args.clean, args.models, cfg, lags, SideOutputs.of(args), map_fn)
    lag_m = m["cds"]["lag"]
    print(
        f"train: models in {args.models}/; held-out CDS rollouts reach all attractors: "
        f"{m['cds']['held_out_rollouts']['all_reached']}; gaze-arm lag "
        f"{lag_m['rollout_held_out_conv_pct']:.1f} % (human {lag_m['human_conv_pct']:.1f} %)"
    )
    return 0
