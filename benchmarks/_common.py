"""Shared by the benchmarks: timing and the ``out/bench/<name>.json`` result file."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

OUT = Path("out/bench")


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall-clock time of ``repeat`` calls, seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def row(
    metric: str,
    unit: str,
    ours: float,
    peer: float | None = None,
    peer_name: str | None = None,
    higher_is_better: bool = True,
) -> dict:
    """One result; ``ratio`` is ours/peer for rates (higher is better), peer/ours for times."""
    ratio = None
    if peer is not None and ours and peer:
        ratio = ours / peer if higher_is_better else peer / ours
    return {
        "metric": metric,
        "unit": unit,
        "ours": ours,
        "peer": peer,
        "peer_name": peer_name,
        "ratio": ratio,
    }


def write(name: str, rows: list[dict]) -> Path:
    """Write the rows to ``out/bench/<name>.json`` and print them."""
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / f"{name}.json"
    path.write_text(json.dumps(rows, indent=2))
    for r in rows:
        peer = "" if r["peer"] is None else f"  {r['peer_name']}: {r['peer']:.4g}"
        ratio = "" if r["ratio"] is None else f"  ratio {r['ratio']:.3g}x"
        print(f"{r['metric']:<44} {r['ours']:>12.4g} {r['unit']:<10}{peer}{ratio}")
    print(f"-> {path}")
    return path


def config(key: str, cls: type):
    """Section ``key`` of ``params.yaml`` as ``cls`` (the benchmarks run on the default run)."""
    from pipeline.config import load_params

    return load_params(Path("params.yaml")).section(key, cls, stage="bench")
