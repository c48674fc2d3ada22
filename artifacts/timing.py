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
    through nested mappings; a mapping left empty by the split is dropped from its side."""
    kept: dict[str, Any] = {}
    timing: dict[str, Any] = {}
    for key, value in data.items():
        if is_timing(key):
            timing[key] = value
        elif isinstance(value, Mapping):
            k, t = split_timing(value)
            if k or not t:
                kept[key] = k
            if t:
                timing[key] = t
        else:
            kept[key] = value
    return kept, timing


def merge_timing(kept: Mapping[str, Any], timing: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`split_timing`: ``timing``'s keys put back into ``kept``."""
    out = dict(kept)
    for key, value in timing.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_timing(out[key], value)
        else:
            out[key] = value
    return out
