"""Section: the benchmark ratios (``out/bench/<name>.json``: lists of ``{"metric", "unit",
"ours", "peer", "peer_name", "ratio"}``, written by ``make bench``).

Benchmarks measure this machine's wall-clock, not the pipeline's results, so they are not a
DVC input of the report: the section shows them only when the report is run with ``--bench``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

from analysis.figures import panels_png
from analysis.figures_robot import plot_ratios
from analysis.report import Figure, Section, Text, table
from analysis.report_sections._format import num

TITLE = "Benchmarks: ours beside the peer libraries"


def bench_rows(name: str, rows: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    return [
        [
            name,
            str(r.get("metric", "")),
            str(r.get("unit", "")),
            num(r.get("ours"), ".4g"),
            num(r.get("peer"), ".4g"),
            str(r.get("peer_name") or ""),
            num(r.get("ratio"), ".3g"),
        ]
        for r in rows
    ]


def _ratio(r: Mapping[str, Any]) -> float | None:
    x = r.get("ratio")
    ok = isinstance(x, int | float) and not isinstance(x, bool) and x > 0 and x == x
    return float(x) if ok and x != float("inf") else None


def bench_section(bench: Mapping[str, Sequence[Mapping[str, Any]]] | None) -> Section:
    if bench is None:
        return Section(
            "bench",
            TITLE,
            (
                Text(
                    "Not included: benchmarks are measurements of this machine, outside the DVC "
                    "graph. `make bench` writes out/bench/*.json; `pipeline report --bench "
                    "out/bench` adds them to this page.",
                    "missing",
                ),
            ),
        )
    if not bench:
        return Section(
            "bench",
            TITLE,
            (Text("The benchmark folder holds no results (run `make bench`).", "missing"),),
        )
    rows = [row for name, rs in bench.items() for row in bench_rows(name, rs)]
    blocks: list = [
        Text(
            "Measured side by side in one run per benchmark; ratio = ours / peer (below 1: ours "
            "is smaller, i.e. faster for times). Rows without a peer have no ratio.",
            "note",
        ),
        table(
            ["benchmark", "metric", "unit", "ours", "peer", "peer library", "ratio"], rows, left=3
        ),
    ]
    pairs = [
        (f"{name}: {r.get('metric', '')}", _ratio(r))
        for name, rs in bench.items()
        for r in rs
        if _ratio(r) is not None
    ]
    if pairs:
        draw = partial(
            plot_ratios,
            labels=[p for p, _ in pairs],
            ratios=[r for _, r in pairs],
            title="Benchmark ratios (ours / peer)",
        )
        blocks.append(
            Figure(
                "bench",
                panels_png([draw], size=(8.0, 1.2 + 0.28 * len(pairs))),
                "Ratio ours / peer per benchmark metric (log scale; 1 = parity).",
            )
        )
    return Section("bench", TITLE, tuple(blocks))
