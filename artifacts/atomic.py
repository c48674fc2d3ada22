"""Atomic outputs: write to a temporary name beside the target, then rename.

``atomic_path`` is the one place that does this; the JSON, Parquet, text and Rerun writers below
are thin uses of it.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path to write; on success it is renamed to ``path``, else removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def json_ready(x: Any) -> Any:
    """Plain JSON data: mappings and sequences recursively, numpy scalars and arrays to Python,
    paths to strings, NaN and infinities to None (JSON has no such numbers)."""
    if isinstance(x, Mapping):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return json_ready(x.tolist())
    if isinstance(x, list | tuple):
        return [json_ready(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(path: Path | str, data: Any, sort_keys: bool = True) -> Path:
    """Write ``data`` (made :func:`json_ready`) as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(json_ready(data), indent=2, sort_keys=sort_keys) + "\n")
    return Path(path)


def write_parquet(df: pd.DataFrame, path: Path | str) -> Path:
    """Write ``df`` as Parquet (no index), atomically."""
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)
    return Path(path)


def write_text(path: Path | str, text: str) -> Path:
    """Write UTF-8 text, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


@contextmanager
def rerun_file(
    path: Path | str, application_id: str, recording_id: str, blueprint: Any = None
) -> Iterator[Any]:
    """Yield a Rerun ``RecordingStream`` saving to ``path`` (``.rrd``), atomically: the stream
    writes a temporary file, is flushed and closed, then the file is renamed."""
    import rerun as rr

    with atomic_path(path) as tmp:
        stream = rr.RecordingStream(application_id, recording_id=recording_id)
        if blueprint is None:
            stream.save(tmp)
        else:
            stream.save(tmp, default_blueprint=blueprint)
        try:
            yield stream
        finally:
            stream.flush()
            stream.disconnect()


def headline(data: Mapping[str, Any], keys: Sequence[str]) -> dict[str, Any]:
    """The values at the dotted ``keys`` of nested mappings, nested the same way (keys that are
    absent are left out): the few figures a stage reports as DVC metrics, from its full result."""
    out: dict[str, Any] = {}
    for key in keys:
        node: Any = data
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                break
            node = node[part]
        else:
            *path, last = key.split(".")
            target = out
            for part in path:
                target = target.setdefault(part, {})
            target[last] = node
    return out


def write_csv(df: pd.DataFrame, path: Path | str) -> Path:
    """Write ``df`` as CSV (no index), atomically (DVC plots read CSV)."""
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    return Path(path)
