"""What the report reads: every input file, each optional, read into one :class:`ReportInputs`.

The report is built from what exists: an absent file leaves its field ``None`` and its section
says which file is missing and which stage writes it; a file that exists but cannot be read is
recorded in ``problems`` with the reason, and treated as absent. Nothing here computes.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

MODEL_PARTS = ("eye", "arm", "hand")


@dataclass(frozen=True)
class ReportPaths:
    """Where the inputs are: ``analysis`` (``analysis.json``; ``lags.parquet`` beside it),
    ``clean`` (``trials.parquet``, ``samples.parquet``), ``preprocess_metrics``, ``models``
    (``selection.json``, ``evaluation.json``, ``eye|arm|hand|cds.npz``), ``trials``
    (``<experiment>.parquet`` and ``<experiment>_summary.json``) and ``bench``
    (``*.json``; None: benchmarks not requested)."""

    analysis: Path
    clean: Path
    preprocess_metrics: Path
    models: Path
    trials: Path
    bench: Path | None

    def files(self) -> dict[str, tuple[Path, str]]:
        """label -> (path, the stage that writes it), for the inputs table."""
        m, c = self.models, self.clean
        out = {
            "analysis": (self.analysis, "analyze"),
            "lags": (self.analysis.with_name("lags.parquet"), "analyze"),
            "trials": (c / "trials.parquet", "preprocess"),
            "samples": (c / "samples.parquet", "preprocess"),
            "preprocess": (self.preprocess_metrics, "preprocess"),
            "selection": (m / "selection.json", "train"),
            "evaluation": (m / "evaluation.json", "train"),
            **{p: (m / f"{p}.npz", "train") for p in (*MODEL_PARTS, "cds")},
        }
        return out


@dataclass(frozen=True)
class Experiment:
    """The robot trials of one experiment: one row per trial, and its summary (or None)."""

    name: str
    table: pd.DataFrame
    summary: Mapping[str, Any] | None
    path: Path


@dataclass(frozen=True)
class ReportInputs:
    """Everything the sections draw from; None where the input is absent or unreadable."""

    paths: ReportPaths
    analysis: Mapping[str, Any] | None = None
    lags: pd.DataFrame | None = None
    trials: pd.DataFrame | None = None
    samples: pd.DataFrame | None = None
    preprocess: Mapping[str, Any] | None = None
    selection: Mapping[str, Any] | None = None
    evaluation: Mapping[str, Any] | None = None
    fields: Mapping[str, Any] = field(default_factory=dict)
    cds: Any = None
    demos: Sequence[Mapping[str, Any]] | None = None
    experiments: Mapping[str, Experiment] = field(default_factory=dict)
    bench: Mapping[str, Sequence[Mapping[str, Any]]] | None = None
    cohort: Mapping[str, Any] | None = None
    problems: Mapping[str, str] = field(default_factory=dict)


def _json(path: Path) -> Any:
    return json.loads(path.read_text())


def _reader(path: Path):
    if path.suffix == ".parquet":
        return pd.read_parquet
    if path.suffix == ".npz":
        from models.model_io import load_model

        return load_model
    return _json


def _read(path: Path, problems: dict[str, str]) -> Any:
    """The file's content, or None (absent; or unreadable, with the reason in ``problems``)."""
    if not path.is_file():
        return None
    try:
        return _reader(path)(path)
    except Exception as exc:  # any reader's error: the report goes on without this input
        problems[str(path)] = f"{type(exc).__name__}: {exc}".splitlines()[0][:300]
        return None


def _experiments(trials_dir: Path, problems: dict[str, str]) -> dict[str, Experiment]:
    out = {}
    for path in sorted(trials_dir.glob("*.parquet")) if trials_dir.is_dir() else []:
        table = _read(path, problems)
        if table is None:
            continue
        summary = _read(path.with_name(f"{path.stem}_summary.json"), problems)
        out[path.stem] = Experiment(path.stem, table, summary, path)
    return out


def _bench(bench_dir: Path | None, problems: dict[str, str]) -> dict[str, list] | None:
    if bench_dir is None:
        return None
    out = {}
    for path in sorted(bench_dir.glob("*.json")) if bench_dir.is_dir() else []:
        rows = _read(path, problems)
        if isinstance(rows, list):
            out[path.stem] = [r for r in rows if isinstance(r, Mapping)]
        elif rows is not None:
            problems[str(path)] = "not a list of {metric, unit, ours, peer, peer_name, ratio}"
    return out


def read_inputs(paths: ReportPaths, cohort: Mapping[str, Any] | None = None) -> ReportInputs:
    """Read every input that exists (``cohort``: the banner's facts from the params)."""
    problems: dict[str, str] = {}
    got = {k: _read(p, problems) for k, (p, _) in paths.files().items()}
    return ReportInputs(
        paths=paths,
        analysis=got["analysis"],
        lags=got["lags"],
        trials=got["trials"],
        samples=got["samples"],
        preprocess=got["preprocess"],
        selection=got["selection"],
        evaluation=got["evaluation"],
        fields={p: got[p] for p in MODEL_PARTS if got[p] is not None},
        cds=got["cds"],
        experiments=_experiments(paths.trials, problems),
        bench=_bench(paths.bench, problems),
        cohort=cohort,
        problems=problems,
    )
