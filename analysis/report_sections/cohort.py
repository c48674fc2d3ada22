"""Section: the cohort and the quality of its preprocessing. Recordings per subject and
condition, the rejected and flagged ones with their reasons (``trials.parquet``), and the
preprocessing's figures against the ground truth (``out/metrics/preprocess.json``)."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import pandas as pd

from analysis.figures import panels_png
from analysis.figures_robot import plot_distribution
from analysis.report import Figure, Heading, Section, Text, missing, table
from analysis.report_sections._format import num

TITLE = "Cohort and data quality"

METRIC_LABELS = {
    "n_trials": ("recordings", "d"),
    "n_kept": ("kept", "d"),
    "n_rejected": ("rejected", "d"),
    "clock_offset_error_ms": ("clock offset error vs truth (ms)", ".3f"),
    "clock_offset_error_ms_xcorr": ("clock offset error, cross-correlation sync (ms)", ".3f"),
    "drift_error_ppm": ("clock drift error vs truth (ppm)", ".1f"),
    "sync_residual_ms_max": ("largest sync-pulse residual (ms)", ".3f"),
    "n_sync_xcorr": ("trials synchronised by cross-correlation", "d"),
    "onset_error_ms": ("motion-onset error vs truth, largest (ms)", ".2f"),
    "onset_error_ms_mean": ("motion-onset error vs truth, mean (ms)", ".2f"),
    "grasp_error_ms": ("grasp-time error vs truth (ms)", ".3g"),
    "hand_rmse_raw_mm": ("hand position RMSE vs truth, raw (mm)", ".2f"),
    "hand_rmse_clean_mm": ("hand position RMSE vs truth, cleaned (mm)", ".2f"),
    "hand_rmse_ratio": ("raw / cleaned hand RMSE", ".2f"),
    "n_true_spikes": ("spikes planted by the generator", "d"),
    "n_spikes_removed": ("samples removed as spikes", "d"),
    "spike_recall": ("spike recall", ".4f"),
    "spike_false_positive_rate": ("spike false-positive rate", ".4f"),
    "max_gap_s": ("longest bridged gap (s)", ".3f"),
}
"""Labels and formats of the known preprocess metrics; other keys are shown as they are."""


def metric_rows(metrics: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for key, value in metrics.items():
        label, spec = METRIC_LABELS.get(key, (key, ".4g"))
        if isinstance(value, Mapping):
            value = "; ".join(f"{k}: {v}" for k, v in value.items()) or "none"
            spec = ""
        rows.append([label, key, num(value, spec) if spec else str(value)])
    return rows


def cell_rows(trials: pd.DataFrame) -> list[list[str]]:
    """Per subject and condition: recordings, kept, rejected, partial, mean duration."""
    t = trials.assign(
        rejected=trials.get("rejected", False).astype(bool),
        partial=trials.get("partial", False).astype(bool),
    )
    rows = []
    for (subj, cond), g in t.groupby(["subject", "condition"], sort=True):
        kept = g[~g["rejected"]]
        dur = pd.to_numeric(kept.get("duration_s", pd.Series(dtype=float)), errors="coerce")
        gap = pd.to_numeric(kept.get("max_gap_s", pd.Series(dtype=float)), errors="coerce")
        rows.append(
            [
                str(subj),
                str(cond),
                num(len(g), "d"),
                num(len(kept), "d"),
                num(int(g["rejected"].sum()), "d"),
                num(int(g["partial"].sum()), "d"),
                num(float(dur.mean()) if dur.notna().any() else None, ".3f"),
                num(float(gap.max()) if gap.notna().any() else None, ".3f"),
            ]
        )
    return rows


def flagged_rows(trials: pd.DataFrame) -> list[list[str]]:
    """Recordings rejected, partial or flagged, with the reason and the flags."""
    rej = trials.get("rejected", pd.Series(False, index=trials.index)).astype(bool)
    part = trials.get("partial", pd.Series(False, index=trials.index)).astype(bool)
    flags = trials.get("flags", pd.Series("", index=trials.index)).fillna("").astype(str)
    sel = trials[rej | part | (flags != "")]
    return [
        [
            str(r.get("trial_id", "")),
            str(r.get("subject", "")),
            str(r.get("condition", "")),
            "rejected"
            if bool(r.get("rejected", False))
            else "partial"
            if bool(r.get("partial", False))
            else "kept",
            str(r.get("reason", "") or ""),
            str(r.get("flags", "") or ""),
        ]
        for _, r in sel.sort_values("trial_id").iterrows()
    ]


def _durations_figure(trials: pd.DataFrame) -> Figure | None:
    kept = trials[~trials.get("rejected", False).astype(bool)]
    if "duration_s" not in kept.columns or kept.empty:
        return None
    groups = [
        (f"{s} / {c}", pd.to_numeric(g["duration_s"], errors="coerce").to_numpy(float))
        for (s, c), g in kept.groupby(["subject", "condition"], sort=True)
    ]
    draw = partial(
        plot_distribution,
        groups=groups,
        title="Clean trial duration (onset to grasp)",
        xlabel="duration (s)",
    )
    return Figure(
        "durations",
        panels_png([draw], size=(6.0, 1.4 + 0.32 * len(groups))),
        "Duration of each kept trial, from motion onset to grasp, per subject and condition.",
    )


def _trial_blocks(trials: pd.DataFrame) -> list:
    rej = trials.get("rejected", pd.Series(False, index=trials.index)).astype(bool)
    subjects = trials["subject"].astype(str).nunique() if "subject" in trials else 0
    conds = sorted(trials["condition"].astype(str).unique()) if "condition" in trials else []
    blocks: list = [
        Text(
            f"{len(trials)} recordings of {subjects} subjects in conditions {', '.join(conds)}: "
            f"{int((~rej).sum())} kept, {int(rej.sum())} rejected by preprocessing."
        ),
        table(
            [
                "subject",
                "condition",
                "recordings",
                "kept",
                "rejected",
                "partial",
                "mean duration (s)",
                "longest gap (s)",
            ],
            cell_rows(trials),
            left=2,
        ),
        Heading("Rejected and flagged recordings"),
    ]
    flagged = flagged_rows(trials)
    if flagged:
        blocks.append(
            table(["trial", "subject", "condition", "status", "reason", "flags"], flagged, left=6)
        )
    else:
        blocks.append(Text("No recording was rejected, partial or flagged."))
    fig = _durations_figure(trials)
    return [*blocks, fig] if fig is not None else blocks


def cohort_section(
    trials: pd.DataFrame | None,
    preprocess: Mapping[str, Any] | None,
    trials_path: object,
    metrics_path: object,
) -> Section:
    blocks: list = []
    if trials is None:
        blocks.append(missing("trial table", trials_path, "preprocess"))
    else:
        blocks += _trial_blocks(trials)
    blocks.append(Heading("Preprocessing quality (against the generator's truth when synthetic)"))
    if preprocess is None:
        blocks.append(missing("preprocessing metrics", metrics_path, "preprocess"))
    else:
        blocks.append(table(["quantity", "key", "value"], metric_rows(preprocess), left=2))
    return Section("cohort", TITLE, tuple(blocks))
