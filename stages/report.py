"""Stage ``report``: every output of the pipeline -> ``report.html`` and ``report.md``.

Reads whatever exists of: ``analysis.json`` and ``lags.parquet`` (analyze), the clean tables and
``out/metrics/preprocess.json`` (preprocess), ``selection.json``, ``evaluation.json`` and the eye,
arm, hand and CDS model files (train), every ``<experiment>.parquet`` and its summary in the
robot-trials folder (validate, the DMP experiment) and, with ``--bench``, the benchmark results
(:func:`analysis.report_inputs.read_inputs`); the demonstrations for the model figures come from
:func:`learning.demos.build_demos`. The sections (:mod:`analysis.report_sections`) become one
self-contained page (:mod:`analysis.report`: base64 PNG figures, inline style, nothing remote,
every data string escaped) and its Markdown twin. A missing input leaves a note in its section.
The banner's cohort facts come from ``params.yaml`` ``source`` and ``record``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from analysis.report import render_html, render_markdown
from analysis.report_inputs import ReportInputs, ReportPaths, read_inputs
from analysis.report_sections import ReportConfig, build_report
from artifacts import write_json, write_text
from sim.human import CohortConfig
from stages import add_paths


@dataclass(frozen=True)
class SourceConfig:
    """``params.yaml`` ``source``: the raw recordings folder and the synthetic cohorts that the
    record stage generates into it (cohort name -> params section)."""

    raw: str
    generate: dict[str, str]


HELP = "the report of everything (HTML + Markdown)"
PARAMS = {
    "cfg": ("report", ReportConfig),
    "source": ("source", SourceConfig),
    "cohort": ("record", CohortConfig),
}
USES_EXECUTOR = False


def with_demos(inp: ReportInputs) -> ReportInputs:
    """The inputs with the demonstrations of the clean tables (for the model figures)."""
    from learning.demos import build_demos

    if inp.samples is None or inp.trials is None:
        return inp
    try:
        demos = build_demos(inp.samples, inp.trials)
    except (KeyError, ValueError) as exc:  # clean tables without the state columns
        problems = {**inp.problems, "demonstrations": f"{type(exc).__name__}: {exc}"}
        return dataclasses.replace(inp, problems=problems)
    return dataclasses.replace(inp, demos=demos)


def _subtitle(inp: ReportInputs) -> str:
    n = (inp.analysis or {}).get("n_trials", {}) or {}
    parts = [f"{n['analysed']} human trials analysed"] if "analysed" in n else []
    parts += [f"robot experiments: {', '.join(inp.experiments)}"] if inp.experiments else []
    missing = [k for k, (p, _) in inp.paths.files().items() if not p.is_file()]
    parts += [f"missing inputs: {', '.join(missing)}"] if missing else []
    return "; ".join(parts)


def contents(sections: Sequence[Any], inp: ReportInputs) -> dict[str, Any]:
    """What the report is made of: its sections and the sha256 of every result it read (None:
    missing), not the machine timings it shows. The DVC output of the report stage: a fresh
    clone has none, so ``dvc repro`` writes the report; the pages themselves show timings and
    are not hashed (``dvc.yaml``'s header)."""
    files = {}
    for label, (path, _) in inp.paths.files().items():
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
        files[label] = {"path": path.as_posix(), "sha256": digest}
    trials = sorted(Path(inp.paths.trials).glob("*.parquet")) if inp.paths.trials else []
    for path in trials:
        files[f"trials/{path.name}"] = {
            "path": path.as_posix(),
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        }
    return {"sections": [s.title for s in sections], "inputs": files}


def run(
    paths: ReportPaths, out_dir: Path | str, cfg: ReportConfig, cohort: dict[str, Any] | None
) -> tuple[Path, Path, ReportInputs]:
    """Read the inputs, build the sections, write ``report.html``, ``report.md`` and
    ``contents.json`` (:func:`contents`)."""
    inp = with_demos(read_inputs(paths, cohort))
    banner, sections = build_report(inp, cfg)
    sub = _subtitle(inp)
    out_dir = Path(out_dir)
    html_path = write_text(
        out_dir / "report.html", render_html(sections, subtitle=sub, banner=banner)
    )
    md_path = write_text(
        out_dir / "report.md", render_markdown(sections, subtitle=sub, banner=banner)
    )
    write_json(out_dir / "contents.json", contents(sections, inp))
    return html_path, md_path, inp


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--analysis",
        type=Path,
        default=Path("out/report/analysis.json"),
        help="analysis.json (lags.parquet beside it)",
    )
    add_paths(p, "clean")
    p.add_argument("--preprocess-metrics", type=Path, default=Path("out/metrics/preprocess.json"))
    add_paths(p, "models", "trials")
    p.add_argument(
        "--bench",
        type=Path,
        default=None,
        help="benchmark results folder (out/bench; not a DVC input: machine timings)",
    )
    p.add_argument(
        "--timing",
        type=Path,
        default=None,
        help="the trials' wall-clock timings folder (out/timing; default: not shown)",
    )
    p.add_argument("--out", type=Path, default=Path("out/report"), help="output folder")


def main(
    args: argparse.Namespace,
    map_fn: Callable[[Callable, Sequence], list],
    cfg: ReportConfig,
    source: SourceConfig,
    cohort: CohortConfig,
) -> int:
    paths = ReportPaths(
        analysis=args.analysis,
        clean=args.clean,
        preprocess_metrics=args.preprocess_metrics,
        models=args.models,
        trials=args.trials,
        bench=args.bench,
        timing=args.timing,
    )
    facts = {"source": dataclasses.asdict(source), "record": dataclasses.asdict(cohort)}
    html_path, md_path, inp = run(paths, args.out, cfg, facts)
    for label, (path, stage) in paths.files().items():
        if not path.is_file():
            print(f"report: no {label} ({path}; run the {stage} stage): its section says so")
    for path, why in inp.problems.items():
        print(f"report: could not read {path}: {why}")
    print(f"report: wrote {html_path} and {md_path}")
    return 0
