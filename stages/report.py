"""Stage ``report``: analysis.json + clean samples -> out/report/report.html and report.md.

The figures (Fig. 2 a-c profiles, lags per subject, joint effort, estimated vs true lags) are
drawn with matplotlib's Agg backend and embedded in the page as base64 PNG; the page loads
nothing from the network.

Usage: ``python -m stages.report --analysis out/report/analysis.json --clean data/clean
--out out/report [--params params.yaml]``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd

from analysis import figures as fg
from analysis.report import render_html, render_markdown
from stages.analyze import AnalysisConfigError, load_config
from stages.atomic import atomic_path


def make_figures(
    analysis: Mapping[str, Any],
    samples: pd.DataFrame,
    lags: pd.DataFrame | None,
    profile_points: int = 101,
) -> dict[str, tuple[bytes, str]]:
    """name -> (PNG bytes, caption) of every report figure, in display order."""
    figs: dict[str, tuple[bytes, str]] = {}
    lag = analysis.get("lag", {}) or {}
    panels = (
        (
            "fig2a",
            "obstacle",
            "target",
            "(a) obstacle trials: distance to the target",
            (lag.get("obstacle") or {}).get("mean"),
        ),
        (
            "fig2b",
            "free",
            "target",
            "(b) no-obstacle trials: distance to the target",
            (lag.get("free") or {}).get("mean"),
        ),
        ("fig2c", "obstacle", "obstacle", "(c) obstacle trials: distance to the obstacle", None),
    )
    for name, cond, ref, title, lag_pct in panels:
        if not (samples["condition"] == cond).any():
            continue
        prof = fg.distance_profiles(samples, cond, ref, profile_points)
        png = fg.figure_png(
            partial(fg.plot_profiles, profiles=prof, title=title, lag_pct=lag_pct), size=(5.6, 3.8)
        )
        figs[name] = (
            png,
            f"Fig. 2{name[-1]}: {title}; mean ± sd over trials, gaze and arm "
            "distances normalised by their value at onset.",
        )
    if lags is not None and len(lags):
        figs["lags"] = (
            fg.figure_png(partial(fg.plot_lags, lags=lags), size=(5.6, 3.8)),
            "Gaze-to-target lag per trial (dots) and cell means (bars).",
        )
    if analysis.get("effort"):
        figs["effort"] = (
            fg.figure_png(partial(fg.plot_effort, effort=analysis["effort"]), size=(5.6, 3.8)),
            "Joint effort (amplitude max - min) per condition, mean ± sd.",
        )
    if lags is not None and "lag_target_true" in lags.columns:
        figs["truth"] = (
            fg.figure_png(
                partial(
                    fg.plot_truth,
                    est=lags["lag_target"],
                    true=lags["lag_target_true"],
                    conditions=lags["condition"],
                ),
                size=(5.6, 3.8),
            ),
            "Estimated against generator-true gaze-to-target lag per trial.",
        )
    return figs


def run(
    analysis_path: Path | str,
    clean_dir: Path | str,
    out_dir: Path | str,
    profile_points: int = 101,
) -> tuple[Path, Path]:
    """Write ``report.html`` and ``report.md`` into ``out_dir``; returns their paths.

    ``lags.parquet`` is read from beside ``analysis.json`` when present (per-trial figures).
    """
    analysis_path, clean_dir, out_dir = Path(analysis_path), Path(clean_dir), Path(out_dir)
    if not analysis_path.is_file():
        raise FileNotFoundError(f"{analysis_path}: missing (run the analyze stage)")
    analysis = json.loads(analysis_path.read_text())
    samples_path = clean_dir / "samples.parquet"
    if not samples_path.is_file():
        raise FileNotFoundError(f"{samples_path}: missing (run the preprocess stage)")
    samples = pd.read_parquet(samples_path)
    lags_path = analysis_path.with_name("lags.parquet")
    lags = pd.read_parquet(lags_path) if lags_path.is_file() else None
    figs = make_figures(analysis, samples, lags, profile_points)
    page = render_html(analysis, figs)
    md = render_markdown(analysis, [c for _, c in figs.values()])
    html_path, md_path = out_dir / "report.html", out_dir / "report.md"
    for path, text in ((html_path, page), (md_path, md)):
        with atomic_path(path) as tmp:
            tmp.write_text(text, encoding="utf-8")
    return html_path, md_path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="report", description=__doc__.splitlines()[0])
    p.add_argument("--analysis", type=Path, default=Path("out/report/analysis.json"))
    p.add_argument("--clean", type=Path, default=Path("data/clean"))
    p.add_argument("--out", type=Path, default=Path("out/report"))
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = load_config(args.params)
        html_path, md_path = run(args.analysis, args.clean, args.out, cfg.profile_points)
    except (AnalysisConfigError, FileNotFoundError, ValueError) as exc:
        print(f"report: {exc}", file=sys.stderr)
        return 2
    print(f"report: wrote {html_path} and {md_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
