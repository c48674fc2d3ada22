"""Stage ``train_dmp``: the grasping DMPs of Kroemer et al. learned from the clean human cohort.

Reads ``trials.parquet`` and ``samples.parquet``, builds one demonstration per kept trial of
the configured conditions (:func:`learning.dmp_demos.grasp_demos`: the hand path in the robot's
axes, its approach direction, the finger opening in the iCub motors' closure), learns the
transport and finger DMPs of both DMP methods by locally weighted regression
(:func:`learning.dmp_demos.fit_primitives`) and writes into ``--models``

* ``dmp_standard.npz``: the standard DMPs (fixed axes, ``a = g - y0``);
* ``dmp_ecvd.npz``: the DMPs of the ECVD method (the supervisor's task frame, its amplitude);

(versioned npz with a JSON header, :mod:`models.model_io`, no pickle) and the metrics JSON
(demonstrations, how well each model reproduces them).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from artifacts import write_json
from learning.dmp_demos import TrainDmpConfig, fit_primitives, grasp_demos, reproduction_errors
from models.model_io import save_model
from preprocessing.cohort import read_tables
from sim.robot.hand import MOTOR_RANGES
from stages import StageError, add_paths

HELP = "learn the transport and finger DMPs of the grasping experiment from the cohort"
PARAMS = {"cfg": ("train_dmp", TrainDmpConfig)}
USES_EXECUTOR = False
CREATED_BY = "stages.train_dmp"
#: model name -> file in the models folder (read by the validate_dmp stage)
FILES = {"standard": "dmp_standard.npz", "ecvd": "dmp_ecvd.npz"}


def run(
    clean_dir: Path | str, models_dir: Path | str, metrics_path: Path | str, cfg: TrainDmpConfig
) -> dict[str, Any]:
    """Read, learn, write the two model files and the metrics; returns the metrics."""
    trials, samples = read_tables(clean_dir)
    try:
        demos = grasp_demos(samples, trials, cfg.demos, MOTOR_RANGES)
        models = fit_primitives(demos, cfg.primitives)
    except ValueError as exc:
        raise StageError(f"train_dmp: {exc}") from None
    files = {
        k: save_model(Path(models_dir) / FILES[k], m, created_by=CREATED_BY)
        for k, m in models.items()
    }
    ecvd = models["ecvd"]
    metrics = {
        "n_demos": len(demos),
        "trials": [d["trial_id"] for d in demos],
        "tau_s": ecvd.tau_,
        "alpha_x": ecvd.alpha_x_,
        "reproduction": reproduction_errors(demos, models),
        "transport_goal_task_frame_m": ecvd.transport_.g_,
        "unscaled_task_dims": ecvd.transport_.unscaled_dims_,
        "finger_opening_start": float(ecvd.fingers_.y0_[0]),
        "finger_opening_goal": float(ecvd.fingers_.g_[0]),
        "files": {k: str(v) for k, v in files.items()},
        "config": dataclasses.asdict(cfg),
    }
    write_json(metrics_path, metrics)
    return metrics


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_paths(p, "clean", "models")
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/train_dmp.json"))


def main(
    args: argparse.Namespace, map_fn: Callable[[Callable, Sequence], list], cfg: TrainDmpConfig
) -> int:
    m = run(args.clean, args.models, args.metrics, cfg)
    rep = m["reproduction"]
    print(
        f"train_dmp: {m['n_demos']} demonstrations, tau {m['tau_s']:.2f} s; reproduction RMS "
        + ", ".join(f"{k} {1e3 * v['transport_rms_m']:.1f} mm" for k, v in rep.items())
    )
    print(f"train_dmp: wrote {', '.join(m['files'].values())} and {args.metrics}")
    return 0
