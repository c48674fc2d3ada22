"""Stage ``preprocess``: raw MCAP recordings -> clean, synchronised 25 Hz trials.

``preprocess_paths(paths, cfg, map_fn)`` runs ``stages.preprocessing.preprocess_trial`` over the
recordings (in parallel through ``map_fn``; results come back in file order, so parallel equals
serial) and returns the trials table, the samples table and the quality metrics (scored against
the ground truth of synthetic recordings). ``run(...)`` also writes ``trials.parquet``,
``samples.parquet`` (temporary name, then rename), the metrics JSON and the Rerun view of the
first ``cfg.rerun_trials`` kept trials, raw against cleaned on one master-clock timeline.
"""

from __future__ import annotations

import argparse
import functools
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stages.atomic import write_json, write_parquet
from stages.ingest import RecordingError, list_recordings, read_recording
from stages.preprocessing import (
    PreprocessConfig,
    TrialResult,
    preprocess_trial,
    rejected_row,
    sample_columns,
)
from stages.preprocessing.config import DEVICES
from stages.preprocessing.trial import TRIAL_COLUMNS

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
    """Per-trial results of every recording (files or folders), in file order."""
    files = list_recordings(paths)
    items = [(str(p), i < cfg.rerun_trials) for i, p in enumerate(files)]
    fn = functools.partial(_process, cfg=cfg)
    return (map_fn or (lambda f, xs: [f(x) for x in xs]))(fn, items)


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


def write_rerun(results: list[TrialResult], path: Path | str) -> Path:
    """Raw against cleaned signals of the trials with a view, on one ``master_time`` timeline."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    stream = rr.RecordingStream("reach_grasp_preprocess", recording_id="preprocess")
    stream.save(tmp)
    stream.log(
        "/",
        rr.TextDocument(
            "Preprocessing: raw (device samples mapped to the master "
            "clock) against cleaned (spline) signals"
        ),
        static=True,
    )
    for r in results:
        if r.view is None:
            continue
        v = r.view
        root = f"/{v['trial_id']}"
        for name, s in v["series"].items():
            for kind, tk, yk in (("raw", "t_raw", "raw"), ("cleaned", "t_clean", "clean")):
                ok = np.isfinite(s[yk])
                stream.send_columns(
                    f"{root}/{name}/{kind}",
                    indexes=[rr.TimeColumn("master_time", duration=s[tk][ok])],
                    columns=rr.Scalars.columns(scalars=s[yk][ok]),
                )
            if len(s["spikes"]):
                stream.send_columns(
                    f"{root}/{name}/spikes",
                    indexes=[rr.TimeColumn("master_time", duration=s["spikes"])],
                    columns=rr.Scalars.columns(scalars=s["spike_values"]),
                )
        for event in ("t_onset", "t_grasp"):
            stream.set_time("master_time", duration=float(v[event]))
            stream.log(f"{root}/events", rr.TextLog(event[2:]))
    stream.flush()
    stream.disconnect()
    os.replace(tmp, path)
    return path


def run(
    raw_dir: Path | str,
    out_dir: Path | str,
    metrics_path: Path | str,
    rerun_path: Path | str | None,
    cfg_dict: dict[str, Any] | None,
    map_fn: MapFn | None = None,
) -> dict[str, Any]:
    """The whole stage: read ``raw_dir``, write the clean tables, metrics and Rerun view."""
    cfg = PreprocessConfig.from_dict(cfg_dict)
    results = process_paths([raw_dir], cfg, map_fn)
    trials, samples = tables(results)
    out_dir = Path(out_dir)
    write_parquet(trials, out_dir / "trials.parquet")
    write_parquet(samples, out_dir / "samples.parquet")
    m = metrics(results)
    write_json(metrics_path, m)
    if rerun_path is not None:
        write_rerun(results, rerun_path)
    return m


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m stages.preprocess --raw data/raw --out data/clean ...`` (serial)."""
    import yaml

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--raw", type=Path, default=Path("data/raw"))
    p.add_argument("--out", type=Path, default=Path("data/clean"))
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/preprocess.json"))
    p.add_argument("--rerun", type=Path, default=Path("out/rerun/preprocess.rrd"))
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    args = p.parse_args(argv)
    params = yaml.safe_load(args.params.read_text()) if args.params.is_file() else {}
    m = run(args.raw, args.out, args.metrics, args.rerun, (params or {}).get("preprocess"))
    print(f"preprocess: {m['n_kept']} of {m['n_trials']} trials kept")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
