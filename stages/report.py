"""Stage ``report``: ``analysis.json`` + clean samples -> ``report.html`` and ``report.md``.

The figures (:func:`analysis.figures.report_figures`: Fig. 2 a-c profiles, lags per subject,
joint effort, estimated vs true lags) are PNGs embedded in one self-contained page
(:mod:`analysis.report`) that loads nothing from the network; a Markdown twin goes beside it.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from analysis.figures import report_figures
from analysis.report import render_html, render_markdown
from artifacts import write_text
from stages import StageError


@dataclass(frozen=True)
class ReportConfig:
    """``profile_points``: samples of the s grid of the Fig. 2 profiles."""

    profile_points: int

    def __post_init__(self) -> None:
        if not 11 <= self.profile_points <= 2001:
            raise ValueError(f"profile_points: must be in [11, 2001], got {self.profile_points}")


HELP = "the statistical report (HTML + Markdown)"
PARAMS = {"cfg": ("report", ReportConfig)}
USES_EXECUTOR = False


def run(
    analysis_path: Path | str, clean_dir: Path | str, out_dir: Path | str, cfg: ReportConfig
) -> tuple[Path, Path]:
    """Write ``report.html`` and ``report.md`` into ``out_dir``; returns their paths.

    ``lags.parquet`` is read from beside ``analysis.json`` when present (per-trial figures).
    """
    analysis_path, samples_path = Path(analysis_path), Path(clean_dir) / "samples.parquet"
    for path, stage in ((analysis_path, "analyze"), (samples_path, "preprocess")):
        if not path.is_file():
            raise StageError(f"{path}: missing (run the {stage} stage)")
    analysis = json.loads(analysis_path.read_text())
    samples = pd.read_parquet(samples_path)
    lags_path = analysis_path.with_name("lags.parquet")
    lags = pd.read_parquet(lags_path) if lags_path.is_file() else None
    figs = report_figures(analysis, samples, lags, cfg.profile_points)
    out_dir = Path(out_dir)
    html_path = write_text(out_dir / "report.html", render_html(analysis, figs))
    md_path = write_text(
        out_dir / "report.md", render_markdown(analysis, [c for _, c in figs.values()])
    )
    return html_path, md_path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--analysis", type=Path, default=Path("out/report/analysis.json"))
    p.add_argument("--clean", type=Path, default=Path("data/clean"))
    p.add_argument("--out", type=Path, default=Path("out/report"))


def main(args: argparse.Namespace, map_fn: Callable[[Callable, Sequence], list], cfg) -> int:
    html_path, md_path = run(args.analysis, args.clean, args.out, cfg)
    print(f"report: wrote {html_path} and {md_path}")
    return 0
