"""Wall-clock measurements apart from results.

A stage's results (``data/``, ``out/models``, ``out/trials``) are a function of its inputs and
parameters alone, byte for byte, whatever the machine, its load or the number of workers. The
time a fit or a trial took is not: it goes to ``out/timing/`` beside them, split off by name.

A name is a timing when it holds one of :data:`TIMING_MARKERS` (``wall_time_s``, ``cpu_time_s``,
``ctrl_ms_max``, ``replan_ms_max``, ``realtime_factor``, ``fit_time_s``, ``timing_s``, ...).
Simulated times (``sim_time_s``, ``jump_time_s``, ``completion_time_s``) and errors in ms
(``grasp_error_ms``) are results and stay.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

TIMING_MARKERS: tuple[str, ...] = (
    "wall_time_",
    "trial_wall",
    "cpu_time_",
    "ctrl_ms",
    "plan_ms",
    "plan_compute",
    "realtime",
    "real_time",
    "fit_time",
    "selection_time",
    "timing",
)
"""Substrings that make a column or key name a wall-clock measurement."""


def is_timing(name: str) -> bool:
    """Whether ``name`` (a column or key) holds a wall-clock measurement."""
    n = str(name).lower()
    return any(m in n for m in TIMING_MARKERS)


def split_timing_columns(
    table: pd.DataFrame, ids: Sequence[str]
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(table without its timing columns, ``ids`` + the timing columns), rows in order."""
    timing = [c for c in table.columns if is_timing(c)]
    return table.drop(columns=timing), table[[*ids, *timing]]


def split_timing(data: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(``data`` without its timing keys, the timing keys with their paths), recursively
    through nested mappings and lists of mappings (a list's timing side keeps its length, one
    mapping per item); a mapping left empty by the split is dropped from its side."""
    kept: dict[str, Any] = {}
    timing: dict[str, Any] = {}
    for key, value in data.items():
        if is_timing(key):
            timing[key] = value
            continue
        k, t = _split_value(value)
        if t is None:
            kept[key] = value
            continue
        if k or not t:
            kept[key] = k
        if t:
            timing[key] = t
    return kept, timing


def _split_value(value: Any) -> tuple[Any, Any]:
    """(kept, timing) of a nested value; timing None where the value holds no mapping."""
    if isinstance(value, Mapping):
        return split_timing(value)
    if isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
        pairs = [split_timing(v) for v in value]
        timed = [t for _, t in pairs]
        return [k for k, _ in pairs], (timed if any(timed) else [])
    return value, None


def merge_timing(kept: Mapping[str, Any], timing: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`split_timing`: ``timing``'s keys put back into ``kept``."""
    out = dict(kept)
    for key, value in timing.items():
        old = out.get(key)
        if isinstance(value, Mapping) and isinstance(old, Mapping):
            out[key] = merge_timing(old, value)
        elif isinstance(value, list) and isinstance(old, list) and len(old) == len(value):
            out[key] = [merge_timing(k, t) for k, t in zip(old, value, strict=True)]
        else:
            out[key] = value
    return out
