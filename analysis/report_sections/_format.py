"""Number and lookup helpers shared by the section builders (plain strings out, no markup)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

DASH = "–"


def num(x: Any, spec: str = ".2f") -> str:
    """``x`` formatted with ``spec``; a dash for None / NaN; yes/no for booleans; other
    values as their string."""
    if x is None:
        return DASH
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | float):
        if isinstance(x, float) and not math.isfinite(x):
            return DASH
        try:
            return format(x, spec)
        except ValueError:
            return str(x)
    return str(x)


def p_value(x: Any) -> str:
    """A p value: four decimals, ``< 0.0001`` below that."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return DASH
    return "< 0.0001" if x < 1e-4 else format(x, ".4f")


def pm(mean: Any, sd: Any, spec: str = ".2f") -> str:
    """``mean ± sd``."""
    return f"{num(mean, spec)} ± {num(sd, spec)}"


def interval(lo: Any, hi: Any, spec: str = ".2f") -> str:
    """``[lo, hi]``."""
    return f"[{num(lo, spec)}, {num(hi, spec)}]"


def get(d: Any, dotted: str, default: Any = None) -> Any:
    """The value at ``a.b.c`` of nested mappings, or ``default``."""
    cur: Any = d
    for k in dotted.split("."):
        if not isinstance(cur, Mapping) or k not in cur:
            return default
        cur = cur[k]
    return cur


def scale(x: Any, factor: float) -> Any:
    """``x * factor`` for numbers, unchanged otherwise (None stays None)."""
    if factor == 1 or not isinstance(x, int | float) or isinstance(x, bool):
        return x
    return x * factor
