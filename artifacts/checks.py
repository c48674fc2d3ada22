"""Range checks of the typed configs, one message format for every package.

Each config dataclass checks its own fields in ``__post_init__``; a failed check raises
``ValueError("key: what, got value")``, which the params loader prefixes with the file and the
section (``preprocess.outliers.threshold: must be > 0, got -1``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any


def check(cond: bool, key: str, what: str, value: Any) -> None:
    """``ValueError("key: what, got value")`` unless ``cond``."""
    if not cond:
        raise ValueError(f"{key}: {what}, got {value!r}")


def check_fields(obj: Any, checks: Iterable[tuple[bool, str, str]]) -> None:
    """:func:`check` of each ``(cond, field, what)``, with the value of ``obj``'s field."""
    for cond, key, what in checks:
        check(cond, key, what, getattr(obj, key))


def check_each(obj: Any, keys: Iterable[str], ok: Callable[[Any], bool], what: str) -> None:
    """:func:`check` that each of ``obj``'s fields ``keys`` is ``ok``, in order."""
    for key in keys:
        value = getattr(obj, key)
        check(ok(value), key, what, value)


def check_in(
    obj: Any,
    keys: str | Iterable[str],
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> None:
    """:func:`check_each` that each of ``obj``'s fields ``keys`` (one name or several) lies in
    the interval from ``lo`` to ``hi``, closed unless ``lo_open`` / ``hi_open``; the message
    states the interval once from the same bounds (``must be in [0, 0.5) s``)."""
    left, right = "(" if lo_open else "[", ")" if hi_open else "]"
    what = f"must be in {left}{lo:g}, {hi:g}{right}" + (f" {unit}" if unit else "")

    def ok(v: Any) -> bool:
        return (lo < v if lo_open else lo <= v) and (v < hi if hi_open else v <= hi)

    check_each(obj, (keys,) if isinstance(keys, str) else keys, ok, what)
