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
