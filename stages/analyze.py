"""Stage ``analyze``: clean trials -> eye-arm lag, two-way ANOVA, joint effort, safety distance.

Reads ``trials.parquet``, ``samples.parquet`` and ``margins.parquet`` (stage ``preprocess``)
and, for synthetic cohorts, the generator's ground truth from the raw files' metadata; analyses them
(:func:`analysis.cohort_analysis.analyze`) and writes into ``--out``:

* ``analysis.json``: nested figures (``lag.free.mean``, ``anova.subject.p``, ...);
* ``lags.parquet``: one row per analysed trial, with the true values beside the estimates when
  known;
* ``d_safety.json``: the human safety distance alone (``mean_m``, ``sd_m``, ``n_trials``), and
  ``human_lag.json``: the gaze-arm lag per condition alone (``free``, ``obstacle``: ``mean``,
  ``sd``, ``n``), the figures the robot trials use (the via-point distance; the lag the robot's
  is compared with), so that they rerun only when these change.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.lag import LagParams
from analysis.truth import read_truths
from artifacts import headline, json_ready, write_csv, write_json, write_parquet
from preprocessing.cohort import read_gaze, read_margins, read_tables
from stages import StageError, add_paths

HELP = "eye-arm lag, two-way ANOVA, joint effort, safety distance"
PARAMS = {"lag": ("analysis.lag", LagParams), "stats": ("analysis.stats", StatsConfig)}
USES_EXECUTOR = False

HEADLINE = (
    "n_trials.analysed", "n_trials.rejected", "n_trials.lag_undetected",
    "lag.free.mean", "lag.free.sd", "lag.free.duration_cv_pct",
    "lag.obstacle.mean", "lag.obstacle.sd", "lag.obstacle.duration_cv_pct",
    "lag.to_obstacle.mean", "lag.to_obstacle.sd",
    "anova.subject.F", "anova.subject.p", "anova.obstacle.F", "anova.obstacle.p",
    "anova.interaction.p", "anova.shapiro.p", "anova.levene.p",
    "d_safety.mean", "d_safety.sd", "truth.lag_error_pp_max", "truth.lag_error_pp_max_cell",
)  # fmt: skip
"""The figures of ``analysis.json`` that go to the DVC metrics (``--metrics``)."""


def run(
    clean_dir: Path | str,
    out_dir: Path | str,
    lag: LagParams,
    stats: StatsConfig,
    raw_dir: Path | str | None = None,
    metrics_path: Path | str | None = None,
    plots_dir: Path | str | None = None,
) -> dict[str, Any]:
    """Read the clean tables (and truth), analyse, write the outputs; the headline figures to
    ``metrics_path`` and the per-trial lags as a plot table into ``plots_dir``."""
    trials, samples = read_tables(clean_dir)
    margins, gaze = read_margins(clean_dir), read_gaze(clean_dir)
    try:
        result, lags = analyze(
            trials, samples, lag, stats, read_truths(trials, raw_dir), margins=margins, gaze=gaze
        )
    except ValueError as exc:
        raise StageError(f"analyze: {exc}") from None
    result = json_ready(result)
    out_dir = Path(out_dir)
    write_json(out_dir / "analysis.json", result, sort_keys=False)
    write_parquet(lags, out_dir / "lags.parquet")
    ds = result["d_safety"]
    write_json(
        out_dir / "d_safety.json", {"mean_m": ds["mean"], "sd_m": ds["sd"], "n_trials": ds["n"]}
    )
    human_lag = {
        c: {k: result["lag"][c][k] for k in ("mean", "sd", "n")}
        for c in ("free", "obstacle")
        if c in result["lag"]
    }
    write_json(out_dir / "human_lag.json", human_lag)
    if metrics_path is not None:
        write_json(metrics_path, headline(result, HEADLINE), sort_keys=False)
    if plots_dir is not None:
        cols = ["trial_id", "subject", "condition", "lag_target"]
        write_csv(lags[cols].sort_values("trial_id"), Path(plots_dir) / "lags.csv")
    return result


def summary_lines(result: Mapping[str, Any]) -> list[str]:
    """Short human-readable summary of an analysis (for the CLI)."""
    lag, an = result["lag"], result["anova"]

    def f(x: Any, spec: str = ".2f") -> str:
        return "n/a" if x is None else format(x, spec)

    free, obst = lag.get("free", {}), lag.get("obstacle", {})
    lines = [
        f"lag free {f(free.get('mean'))} +- {f(free.get('sd'))} %, obstacle "
        f"{f(obst.get('mean'))} +- {f(obst.get('sd'))} %, to obstacle "
        f"{f(lag['to_obstacle'].get('mean'))} %",
        f"ANOVA subject F={f(an['subject']['F'])} p={f(an['subject']['p'], '.4f')}; obstacle "
        f"F={f(an['obstacle']['F'])} p={f(an['obstacle']['p'], '.4f')}",
        f"d_safety {f(result['d_safety']['mean'], '.3f')} +- "
        f"{f(result['d_safety']['sd'], '.3f')} m; joints that differ: "
        + (", ".join(result["effort"]["joints_differ"]) or "none"),
    ]
    if "truth" in result:
        lines.append(
            f"truth: largest per-subject lag error {f(result['truth']['lag_error_pp_max'])} pp"
        )
    return lines


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_paths(p, "clean")
    p.add_argument(
        "--raw", type=Path, default=None, help="raw MCAP folder (truth of synthetic cohorts)"
    )
    p.add_argument("--out", type=Path, default=Path("out/report"), help="output folder")
    p.add_argument("--metrics", type=Path, default=None, help="headline figures (DVC metrics)")
    add_paths(p, "plots")


def main(
    args: argparse.Namespace,
    map_fn: Callable[[Callable, Sequence], list],
    lag: LagParams,
    stats: StatsConfig,
) -> int:
    result = run(args.clean, args.out, lag, stats, args.raw, args.metrics, args.plots)
    for line in summary_lines(result):
        print(f"analyze: {line}")
    print(f"analyze: wrote {Path(args.out) / 'analysis.json'}, d_safety.json and human_lag.json")
    return 0
