"""Stage ``preprocess``: raw MCAP recordings -> clean, synchronised 25 Hz trials.

Every recording of ``--raw`` goes through :mod:`preprocessing` (spikes, gaps, smoothing, splines,
clocks, segmentation, glove calibration, states); writes ``trials.parquet`` (every trial, with the
reason of each rejection), ``samples.parquet`` (the kept trials), ``margins.parquet`` (their
samples before the onset and after the grasp, for the lag analysis) and ``gaze.parquet`` (their
gaze at the eye tracker's own samples, where the lag analysis places gaze entries) into
``--out``, the quality
figures (against the ground truth of synthetic recordings) and the Rerun view of the first
``rerun_trials`` trials.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from artifacts import write_json, write_parquet
from preprocessing import PreprocessConfig
from preprocessing.cohort import gaze_table, margin_table, metrics, process_paths, tables
from stages import StageError, add_paths

HELP = "clean, synchronise, segment and resample trials"
PARAMS = {"cfg": ("preprocess", PreprocessConfig)}
USES_EXECUTOR = True
INPUTS = ("raw",)

MapFn = Callable[[Callable, Sequence], list]
HEADLINE = (
    "clock_offset_error_ms",
    "spike_recall",
    "spike_false_positive_rate",
    "hand_rmse_ratio",
    "onset_error_ms",
    "grasp_error_ms",
)


def run(
    raw_dir: Path | str,
    out_dir: Path | str,
    metrics_path: Path | str,
    rerun_path: Path | str | None,
    cfg: PreprocessConfig,
    map_fn: MapFn | None = None,
) -> dict[str, Any]:
    """The whole stage: read ``raw_dir``, write the clean tables, metrics and Rerun view."""
    if not Path(raw_dir).is_dir():
        raise StageError(f"{raw_dir}: no such folder of recordings")
    results = process_paths([raw_dir], cfg, map_fn)
    trials, samples = tables(results, cfg)
    write_parquet(trials, Path(out_dir) / "trials.parquet")
    write_parquet(samples, Path(out_dir) / "samples.parquet")
    write_parquet(margin_table(results), Path(out_dir) / "margins.parquet")
    write_parquet(gaze_table(results), Path(out_dir) / "gaze.parquet")
    m = metrics(results)
    # the DVC metrics hold the scalar figures; rejections and their reasons are in trials.parquet
    write_json(metrics_path, {k: v for k, v in m.items() if not isinstance(v, dict | list)})
    if rerun_path is not None:
        from views.preprocess import write_preprocess_view

        write_preprocess_view(results, rerun_path)
    return m


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_paths(p, "raw")
    p.add_argument("--out", type=Path, default=Path("data/clean"), help="clean tables folder")
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/preprocess.json"))
    p.add_argument("--rerun", type=Path, default=None, help="write raw-vs-clean .rrd here")


def main(args: argparse.Namespace, map_fn: MapFn, cfg: PreprocessConfig) -> int:
    m = run(args.raw, args.out, args.metrics, args.rerun, cfg, map_fn)
    print(f"preprocess: kept {m['n_kept']} of {m['n_trials']} trials -> {args.out}/")
    for key in HEADLINE:
        if m.get(key) is not None:
            print(f"  {key}: {m[key]:.4g}")
    return 0
