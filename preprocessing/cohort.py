"""The preprocessing of a whole cohort: every recording through :func:`preprocess_trial`, the two
clean tables, and the quality figures (scored against the ground truth of synthetic recordings).

``process_paths`` runs the trials through ``map_fn`` (in parallel; results come back in file
order, so parallel equals serial). An unreadable recording becomes a rejected row with the
reader's error as its reason.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from recording.errors import RecordingError
from recording.reader import list_recordings, read_recording
from recording.vocabulary import DEVICES

from .config import PreprocessConfig, ReachFitConfig
from .segmentation import LOGNORMAL, pooled_sd
from .trial import (
    GAZE_COLUMNS,
    MIN_JERK_START,
    TRIAL_COLUMNS,
    TrialResult,
    preprocess_trial,
    rejected_row,
    sample_columns,
)

MapFn = Callable[[Callable, Sequence], list]


Item = tuple[str, bool, float | None, float | None]
"""A trial to process: (path, with the view, the subject's start shape, its end shape)."""


def _process(item: Item, cfg: PreprocessConfig) -> TrialResult:
    path, with_view, start_shape, end_shape = item
    try:
        rec = read_recording(path)
    except RecordingError as exc:
        return TrialResult(row=rejected_row(path, str(exc)), samples=None)
    return preprocess_trial(rec, cfg, with_view, start_shape, end_shape)


def process_paths(
    paths: Sequence[Path | str], cfg: PreprocessConfig, map_fn: MapFn | None = None
) -> list[TrialResult]:
    """Per-trial results of every recording (files or folders), in file order. A trial whose
    processing fails in the executor (an exception, a wall-clock limit, a lost worker) becomes a
    rejected row naming the failure.

    Two passes: the second re-runs the trials of each subject whose reaches start with another
    shape than minimum jerk (:func:`choose_onset_shapes`), with the onset of that shape (a
    lognormal's of the sd pooled over the lognormal subjects' trials of the condition,
    :func:`pooled_onset_sds`); with
    minimum-jerk subjects only it re-runs nothing."""
    files = list_recordings(paths)
    items: list[Item] = [(str(p), i < cfg.rerun_trials, None, None) for i, p in enumerate(files)]
    results = _map(items, cfg, map_fn)
    shapes = choose_onset_shapes(results, cfg.segmentation.reach_fit)
    sds = pooled_onset_sds(results, shapes)
    redo = [
        i
        for i, r in enumerate(results)
        if not r.row["rejected"] and shapes.get(r.row["subject"], MIN_JERK_START) != MIN_JERK_START
    ]
    if redo:
        rows = [results[i].row for i in redo]
        again = _map(
            [
                (*items[i][:2], shapes[r["subject"]], sds.get(r["condition"]))
                for i, r in zip(redo, rows, strict=True)
            ],
            cfg,
            map_fn,
        )
        for i, r in zip(redo, again, strict=True):
            r.onset_evidence = results[i].onset_evidence
            r.onset_sd_evidence = results[i].onset_sd_evidence
            results[i] = r
    for r in results:
        r.row["onset_start_shape"] = shapes.get(r.row["subject"], np.nan)
    return results


def _map(items: list, cfg: PreprocessConfig, map_fn: MapFn | None) -> list[TrialResult]:
    fn = functools.partial(_process, cfg=cfg)
    if map_fn is None:
        return [fn(x) for x in items]
    return map_fn(fn, items, keys=lambda it: Path(it[0]).name, on_failure=_failed_trial)


def choose_onset_shapes(results: list[TrialResult], fit: ReachFitConfig) -> dict[str, float]:
    """The start shape of each subject's reaches: the candidate of ``fit.candidates`` whose
    beta-bell (or lognormal) head fits leave the least residual over all the subject's kept
    trials (the evidence of :func:`preprocessing.trial._refine_onset`, in units of the noise
    variance). One trial's 3 mm noise hardly tells a linear start (shape 2) from a minimum-jerk
    one (3) or a flatter one, yet the wrong shape moves the onset by 20-70 ms; a subject's
    reaches start one way, so the evidence is pooled. Minimum jerk is kept unless another shape
    fits better by ``fit.shape_margin`` per trial. Empty with one candidate."""
    shapes = fit.candidates
    if len(shapes) < 2:
        return {}
    pooled: dict[str, list[dict[float, float]]] = {}
    for r in results:
        if r.row["rejected"] or len(r.onset_evidence) != len(shapes):
            continue
        pooled.setdefault(r.row["subject"], []).append(r.onset_evidence)
    out = {}
    for subject, ev in pooled.items():
        total = {a: float(sum(e[a] for e in ev)) for a in shapes}
        best = min(total, key=total.get)
        gain = total.get(MIN_JERK_START, np.inf) - total[best]
        out[subject] = best if gain > fit.shape_margin * len(ev) else MIN_JERK_START
    return out


def pooled_onset_sds(results: list[TrialResult], shapes: dict[str, float]) -> dict[str, float]:
    """The log-time sd of the lognormal reaches of each condition: the one that fits best all
    the kept trials of the condition whose subject's start shape is the lognormal's
    (``segmentation.LOGNORMAL``; :func:`preprocessing.segmentation.pooled_sd` of their
    ``onset_sd_evidence``). Per condition: reaches around an obstacle (the via-point model)
    come out with another sd than free ones (0.34-0.37 against 0.38-0.41 in every subject of
    three synthetic cohorts of 8 trials a condition). Over the subjects: one subject's trials of
    a condition pin the sd only with many of them (one or two trials: 0.49 and 0.56 where the
    condition's pool gives 0.41), and the sd moves the onset by about 10 ms per 0.05."""
    pooled: dict[str, list[dict[float, float]]] = {}
    for r in results:
        subject = r.row["subject"]
        if shapes.get(subject) == LOGNORMAL and not r.row["rejected"] and r.onset_sd_evidence:
            pooled.setdefault(r.row["condition"], []).append(r.onset_sd_evidence)
    return {c: pooled_sd(p) for c, p in pooled.items()}


def _failed_trial(item: Item, failure: Any) -> TrialResult:
    return TrialResult(
        row=rejected_row(item[0], f"{failure.kind}: {failure.message}"), samples=None
    )


def _max_abs(values: list[float]) -> float | None:
    v = np.abs(np.asarray([x for x in values if x is not None and np.isfinite(x)], float))
    return float(v.max()) if v.size else None


def flag_kind(flag: str) -> str:
    """A flag without its numbers and device, to count flags of one kind across trials."""
    text = re.sub(r"^(gaze|imu|glove|stereo)( \(.*?\))?: ", "", flag)
    return re.sub(r"[-+]?\d+(\.\d+)?", "#", text)


def metrics(results: list[TrialResult]) -> dict[str, Any]:
    """Quality figures of a run; against the ground truth where recordings carry it."""
    rows = [r.row for r in results]
    kept_rows = [r for r in rows if not r["rejected"]]
    kinds: dict[str, int] = {}
    for r in rows:
        for f in filter(None, str(r["flags"]).split("; ")):
            kinds[flag_kind(f)] = kinds.get(flag_kind(f), 0) + 1
    out: dict[str, Any] = {
        "n_trials": len(rows),
        "n_kept": len(kept_rows),
        "n_rejected": int(sum(bool(r["rejected"]) for r in rows)),
        "rejected": {r["trial_id"]: r["reason"] for r in rows if r["rejected"]},
        "flags": dict(sorted(kinds.items())),
        "n_spikes_removed": int(sum(int(r["n_spikes_removed"]) for r in rows)),
        "max_gap_s": _max_abs([r["max_gap_s"] for r in rows]),
        "sync_residual_ms_max": _max_abs([r["sync_residual_ms"] for r in rows]),
        "sync_residual_ms_max_kept": _max_abs([r["sync_residual_ms"] for r in kept_rows]),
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
            "grasp_error_ms_fallback": _max_abs(
                [t.get("grasp_error_ms") for t in kept if t.get("grasp_fallback")]
            ),
            "n_grasp_fallback": int(sum(bool(t.get("grasp_fallback")) for t in kept)),
        }
    )
    return out


def choose_arrivals(trials: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """``trials`` with each kept trial's ``t_arrival_s`` and ``arrival_end`` set from the end
    shape of its subject's reaches (:func:`preprocessing.trial._arrival`).

    One trial's raw samples hardly tell a smooth end (zero velocity and acceleration, as after a
    minimum-jerk or beta-bell deceleration) from a stop against the object at a few per cent of
    the peak speed, yet the wrong shape moves the arrival by 100-200 ms. A subject's reaches end
    one way, so the evidence is pooled: the sum of the trials' ``arrival_stop_chi2`` against the
    chi-square quantile ``1 - alpha`` with 3 degrees of freedom per trial. Above it the
    subject's arrivals are the stop fits, else the smooth ones. A trial whose chosen fit failed
    (on its search bound; flagged by the trial) has NaN."""
    from scipy.stats import chi2

    out = trials.copy()
    kept = ~out["rejected"].astype(bool)
    for _, idx in out[kept].groupby("subject", sort=False).groups.items():
        c = out.loc[idx, "arrival_stop_chi2"].to_numpy(float)
        c = c[np.isfinite(c)]
        stop = c.size > 0 and float(c.sum()) > float(chi2.ppf(1.0 - alpha, 3 * c.size))
        end = "stop" if stop else "smooth"
        out.loc[idx, "t_arrival_s"] = out.loc[idx, f"t_arrival_{end}_s"].to_numpy(float)
        out.loc[idx, "arrival_end"] = end
    return out


def tables(results: list[TrialResult], cfg: PreprocessConfig) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The trials table (every trial; the arrival end shapes chosen per subject,
    :func:`choose_arrivals`) and the samples table (kept trials)."""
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
    trials = choose_arrivals(trials, cfg.segmentation.arrival_fit.stop_alpha)
    parts = [r.samples for r in results if r.samples is not None]
    samples = (
        pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=sample_columns())
    )
    return trials, samples


def margin_table(results: list[TrialResult]) -> pd.DataFrame:
    """The margins of the kept trials (``margins.parquet``: the samples' columns, rows before
    the onset with t < 0 and after the grasp)."""
    parts = [r.margins for r in results if r.margins is not None and r.samples is not None]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=sample_columns())


def gaze_table(results: list[TrialResult]) -> pd.DataFrame:
    """The gaze of the kept trials at the eye tracker's own samples (``gaze.parquet``,
    :data:`preprocessing.trial.GAZE_COLUMNS`), over the span of their samples and margins."""
    parts = [r.gaze for r in results if r.gaze is not None and r.samples is not None]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=GAZE_COLUMNS)


def read_gaze(clean_dir: Path | str) -> pd.DataFrame | None:
    """``gaze.parquet`` of a clean folder, or None when the folder has none (older runs)."""
    path = Path(clean_dir) / "gaze.parquet"
    return pd.read_parquet(path) if path.is_file() else None


def read_margins(clean_dir: Path | str) -> pd.DataFrame | None:
    """``margins.parquet`` of a clean folder, or None when the folder has none (older runs)."""
    path = Path(clean_dir) / "margins.parquet"
    return pd.read_parquet(path) if path.is_file() else None


def preprocess_paths(
    paths: Sequence[Path | str], cfg: PreprocessConfig, map_fn: MapFn | None = None
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, Any]]:
    """(trials_df, samples_df, metrics) of the recordings in ``paths``."""
    results = process_paths(paths, cfg, map_fn)
    trials, samples = tables(results, cfg)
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
