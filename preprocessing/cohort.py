"""The preprocessing of a whole cohort: every recording through :func:`preprocess_trial`, the two
clean tables, and the quality figures (scored against the ground truth of synthetic recordings).

``process_paths`` runs the trials through ``map_fn`` (in parallel; results come back in file
order, so parallel equals serial). An unreadable recording becomes a rejected row with the
reader's error as its reason.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from recording.errors import RecordingError
from recording.reader import list_recordings, read_recording
from recording.vocabulary import DEVICES

from .config import PreprocessConfig
from .trial import TRIAL_COLUMNS, TrialResult, preprocess_trial, rejected_row, sample_columns

MapFn = Callable[[Callable, Sequence], list]


def _process(item: tuple[str, bool], cfg: PreprocessConfig) -> TrialResult:
    path, with_view = item
    try:
        rec = read_recording(path)
    except RecordingError as exc:
        return TrialResult(row=rejected_row(path, str(exc)), samples=None)
    return preprocess_trial(rec, cfg, with_view=with_view)


def process_paths(
    paths: Sequence[Path | str], cfg: PreprocessConfig, map_fn: MapFn | None = None
) -> list[TrialResult]:
    """Per-trial results of every recording (files or folders), in file order. A trial whose
    processing fails in the executor (an exception, a wall-clock limit, a lost worker) becomes a
    rejected row naming the failure."""
    files = list_recordings(paths)
    items = [(str(p), i < cfg.rerun_trials) for i, p in enumerate(files)]
    fn = functools.partial(_process, cfg=cfg)
    if map_fn is None:
        return [fn(x) for x in items]
    return map_fn(fn, items, keys=lambda it: Path(it[0]).name, on_failure=_failed_trial)


def _failed_trial(item: tuple[str, bool], failure: Any) -> TrialResult:
    return TrialResult(
        row=rejected_row(item[0], f"{failure.kind}: {failure.message}"), samples=None
    )


def _max_abs(values: list[float]) -> float | None:
    v = np.abs(np.asarray([x for x in values if x is not None and np.isfinite(x)], float))
    return float(v.max()) if v.size else None


def metrics(results: list[TrialResult]) -> dict[str, Any]:
    """Quality figures of a run; against the ground truth where recordings carry it."""
    rows = [r.row for r in results]
    out: dict[str, Any] = {
        "n_trials": len(rows),
        "n_kept": int(sum(not r["rejected"] for r in rows)),
        "n_rejected": int(sum(bool(r["rejected"]) for r in rows)),
        "rejected": {r["trial_id"]: r["reason"] for r in rows if r["rejected"]},
        "n_spikes_removed": int(sum(int(r["n_spikes_removed"]) for r in rows)),
        "max_gap_s": _max_abs([r["max_gap_s"] for r in rows]),
        "sync_residual_ms_max": _max_abs([r["sync_residual_ms"] for r in rows]),
        "n_sync_xcorr": int(sum(r["sync_method"] == "xcorr" for r in rows)),
    }
    truths = [r.truth for r in results if r.truth is not None]
    if not truths:
        return out
    kept = [t for t in truths if not t["rejected"]]
    tp = sum(t["spikes_tp"] for t in truths)
    fn = sum(t["spikes_fn"] for t in truths)
    fp = sum(t["spikes_fp"] for t in truths)
    clean = sum(t["clean_samples"] for t in truths)
    off = [
        t.get(f"offset_error_ms_{d}")
        for t in kept
        for d in DEVICES
        if t.get(f"clock_method_{d}") == "pulses"
    ]
    off_x = [
        t.get(f"offset_error_ms_{d}")
        for t in kept
        for d in DEVICES
        if t.get(f"clock_method_{d}") == "xcorr"
    ]
    n = sum(t.get("hand_n", 0) for t in kept)
    sse_raw = sum(t.get("hand_sse_raw", 0.0) for t in kept)
    sse_clean = sum(t.get("hand_sse_clean", 0.0) for t in kept)
    out.update(
        {
            "clock_offset_error_ms": _max_abs(off),
            "clock_offset_error_ms_xcorr": _max_abs(off_x),
            "drift_error_ppm": _max_abs(
                [t.get(f"drift_error_ppm_{d}") for t in kept for d in DEVICES]
            ),
            "spike_recall": tp / (tp + fn) if tp + fn else None,
            "spike_false_positive_rate": fp / clean if clean else None,
            "n_true_spikes": int(tp + fn),
            "hand_rmse_raw_mm": float(np.sqrt(sse_raw / n) * 1e3) if n else None,
            "hand_rmse_clean_mm": float(np.sqrt(sse_clean / n) * 1e3) if n else None,
            "hand_rmse_ratio": float(np.sqrt(sse_raw / sse_clean)) if sse_clean > 0 else None,
            "onset_error_ms": _max_abs([t.get("onset_error_ms") for t in kept]),
            "onset_error_ms_mean": float(np.mean([t["onset_error_ms"] for t in kept]))
            if kept
            else None,
            "grasp_error_ms": _max_abs([t.get("grasp_error_ms") for t in kept]),
        }
    )
    return out


def tables(results: list[TrialResult]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The trials table (every trial) and the samples table (kept trials)."""
    trials = pd.DataFrame([r.row for r in results], columns=list(TRIAL_COLUMNS))
    trials = trials.astype(
        {
            "trial": "int64",
            "n_samples": "int64",
            "partial": bool,
            "rejected": bool,
            "n_spikes_removed": "int64",
        }
    )
    parts = [r.samples for r in results if r.samples is not None]
    samples = (
        pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=sample_columns())
    )
    return trials, samples


def preprocess_paths(
    paths: Sequence[Path | str], cfg: PreprocessConfig, map_fn: MapFn | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, Any]]:
    """(trials_df, samples_df, metrics) of the recordings in ``paths``."""
    results = process_paths(paths, cfg, map_fn)
    trials, samples = tables(results)
    return trials, samples, metrics(results)


def read_tables(clean_dir: Path | str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(trials, samples) of a clean folder written by :func:`tables` and the preprocess stage."""
    clean_dir = Path(clean_dir)
    for name in ("trials.parquet", "samples.parquet"):
        if not (clean_dir / name).is_file():
            raise FileNotFoundError(f"{clean_dir / name}: missing (run the preprocess stage)")
    return (
        pd.read_parquet(clean_dir / "trials.parquet"),
        pd.read_parquet(clean_dir / "samples.parquet"),
    )
