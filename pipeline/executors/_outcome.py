"""What a map returns per item: the function's value, or a :class:`Failure` saying why not."""

from __future__ import annotations

import cmath
import dataclasses
import math
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

FailureKind = Literal["error", "timeout", "worker_lost", "non_finite"]
KINDS: tuple[FailureKind, ...] = ("error", "timeout", "worker_lost", "non_finite")

Reply = tuple
"""What a worker process sends back for one item: ``("ok", pickled value)``,
``("error", message, traceback)``, ``("timeout", message)`` or ``("worker_lost", message)``."""

_MAX_MESSAGE = 2000
_TB_FRAMES = 6


@dataclass(frozen=True)
class Failure:
    """An item that gave no result: its key, the kind of fault and its cause.

    ``kind`` is ``"error"`` (the function raised), ``"timeout"`` (it ran past the wall-clock
    limit and its process was killed), ``"worker_lost"`` (the process running it died, after
    the allowed retries) or ``"non_finite"`` (the result failed the check hook).
    ``traceback`` holds the last frames of the exception, empty when there is none.
    """

    key: str
    kind: FailureKind
    message: str
    traceback: str = ""
    attempts: int = 1

    def __str__(self) -> str:
        return f"{self.key}: {self.kind}: {self.message}"


@dataclass(frozen=True)
class FaultPolicy:
    """How a map treats faulty items.

    ``timeout_s``: wall-clock limit per item attempt (None: no limit). ``retries``: how many
    more times an item whose worker process died is tried before it is a ``worker_lost``
    failure (errors and timeouts are not retried: they would only repeat). ``check``: called on
    every result in the driver; a returned string makes the item a ``non_finite`` failure with
    that message (see :func:`non_finite`).
    """

    timeout_s: float | None = None
    retries: int = 1
    check: Callable[[Any], str | None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.timeout_s is not None and not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be positive or None, got {self.timeout_s!r}")
        if self.retries < 0:
            raise ValueError(f"retries must be >= 0, got {self.retries!r}")


def exception_summary(exc: BaseException) -> tuple[str, str]:
    """``("TypeName: message", last frames of the traceback)`` of an exception."""
    message = f"{type(exc).__name__}: {exc}"
    if len(message) > _MAX_MESSAGE:
        message = message[: _MAX_MESSAGE - 3] + "..."
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=-_TB_FRAMES))
    return message, tb


def non_finite(value: Any) -> str | None:
    """Where ``value`` holds a NaN or an infinity, or None when every number in it is finite.

    Looks through numbers, numpy arrays and scalars, dicts, lists, tuples and dataclasses; other
    objects count as finite. Pass it as ``FaultPolicy(check=non_finite)``.
    """
    where = _first_non_finite(value, "result")
    return None if where is None else f"non-finite value at {where}"


def _first_non_finite(value: Any, path: str) -> str | None:
    if isinstance(value, bool | int | str | bytes) or value is None:
        return None
    if isinstance(value, float):
        return None if math.isfinite(value) else f"{path} = {value!r}"
    if isinstance(value, complex):
        return None if cmath.isfinite(value) else f"{path} = {value!r}"
    if isinstance(value, dict):
        for k, v in value.items():
            if (hit := _first_non_finite(v, f"{path}[{k!r}]")) is not None:
                return hit
        return None
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            if (hit := _first_non_finite(v, f"{path}[{i}]")) is not None:
                return hit
        return None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            if (hit := _first_non_finite(getattr(value, f.name), f"{path}.{f.name}")) is not None:
                return hit
        return None
    return _numpy_non_finite(value, path)


def _numpy_non_finite(value: Any, path: str) -> str | None:
    import numpy as np

    if not isinstance(value, np.ndarray | np.generic):
        return None
    a = np.asarray(value)
    if a.dtype.kind not in "fc":
        return None
    bad = ~np.isfinite(a)
    if not bad.any():
        return None
    if a.ndim == 0:
        return f"{path} = {a.item()!r}"
    first = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{path}{list(first)} = {a[first].item()!r} ({int(bad.sum())} of {a.size} non-finite)"
