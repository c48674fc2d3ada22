"""The bookkeeping of one map call that every executor shares.

A :class:`MapRun` labels the items, restores finished ones from the checkpoint, shows the
progress bar, applies the result check, stores new results and keeps outcomes in input order.
The executors only decide where and how the remaining items (``todo``) run.
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Sequence
from typing import Any

from tqdm.auto import tqdm

from pipeline.executors._checkpoint import CheckpointStore, digest
from pipeline.executors._outcome import (
    Failure,
    FailureKind,
    FaultPolicy,
    Reply,
    exception_summary,
)

Keys = Sequence[str] | Callable[[Any], str] | None

_PENDING = object()


class MapRun:
    """One ``map(fn, items)``: outcomes by input position, filled as items finish."""

    def __init__(
        self,
        fn: Callable,
        items: Sequence[Any],
        desc: str,
        keys: Keys,
        checkpoint: CheckpointStore | None,
        policy: FaultPolicy,
    ) -> None:
        self.fn = fn
        self.desc = desc
        self.items = list(items)
        self.policy = policy
        self.keys = _labels(self.items, keys)
        self.outcomes: list[Any] = [_PENDING] * len(self.items)
        self._slots = checkpoint.bind(fn) if checkpoint is not None else None
        self._digests: list[str] = []
        if self._slots is not None:
            self._digests = [digest(x) for x in self.items]
            for i, d in enumerate(self._digests):
                found, value = self._slots.load(d)
                if found:
                    self.outcomes[i] = value
        self.todo = [i for i, o in enumerate(self.outcomes) if o is _PENDING]
        self.n_restored = len(self.items) - len(self.todo)
        self.n_failed = 0
        self._bar = tqdm(
            total=len(self.items), initial=self.n_restored, desc=desc, disable=None, leave=False
        )

    def succeed(self, i: int, value: Any) -> None:
        """Item ``i`` returned ``value``: check it, store it, count it."""
        if self.policy.check is not None:
            try:
                reason = self.policy.check(value)
            except Exception as exc:
                self.fail(i, "error", *exception_summary(exc))
                return
            if reason is not None:
                self.fail(i, "non_finite", str(reason))
                return
        if self._slots is not None:
            self._slots.save(self._digests[i], value)
        self.outcomes[i] = value
        self._bar.update()

    def fail(
        self, i: int, kind: FailureKind, message: str, tb: str = "", attempts: int = 1
    ) -> None:
        """Item ``i`` gave no result."""
        self.outcomes[i] = Failure(self.keys[i], kind, message, tb, attempts)
        self.n_failed += 1
        self._bar.set_postfix(failed=self.n_failed, refresh=False)
        self._bar.update()

    def settle(self, i: int, reply: Reply, attempts: int) -> bool:
        """Record a worker's ``reply`` for item ``i`` after ``attempts`` tries.

        Returns True when the item should run again (its worker died and retries remain).
        """
        tag = reply[0]
        if tag == "ok":
            try:
                value = pickle.loads(reply[1])
            except Exception as exc:
                self.fail(i, "error", *exception_summary(exc), attempts)
                return False
            self.succeed(i, value)
            return False
        if tag == "worker_lost" and attempts <= self.policy.retries:
            return True
        tb = reply[2] if len(reply) > 2 else ""
        self.fail(i, tag, reply[1], tb, attempts)
        return False

    def close(self) -> list[Any]:
        """Close the bar; the outcomes in input order."""
        self._bar.close()
        return self.outcomes


def _labels(items: list[Any], keys: Keys) -> list[str]:
    if keys is None:
        return [str(i) for i in range(len(items))]
    if callable(keys):
        return [str(keys(x)) for x in items]
    labels = [str(k) for k in keys]
    if len(labels) != len(items):
        raise ValueError(f"got {len(labels)} keys for {len(items)} items")
    return labels


class BaseExecutor:
    """The ``map`` that every executor offers; subclasses run ``run.todo`` in ``_execute``.

    Executors are context managers: ``close`` frees what they hold (a Dask cluster).
    """

    def map(
        self,
        fn: Callable[[Any], Any],
        items: Sequence[Any],
        desc: str = "",
        *,
        keys: Keys = None,
        policy: FaultPolicy | None = None,
        checkpoint: CheckpointStore | None = None,
    ) -> list[Any]:
        """``fn`` over ``items``: per item its value or a :class:`Failure`, in input order.

        ``desc`` labels the progress bar (one bar, quiet when stderr is not a terminal).
        ``keys`` name the items in failures (a list, or a function of the item; default: the
        position). ``policy`` sets the wall-clock limit, the retries of lost workers and the
        result check. With a ``checkpoint`` store, items finished by an earlier call are
        restored instead of run, and every new result is stored as soon as it arrives.
        """
        run = MapRun(fn, items, desc, keys, checkpoint, policy or FaultPolicy())
        try:
            if run.todo:
                self._execute(run)
        finally:
            outcomes = run.close()
        return outcomes

    def _execute(self, run: MapRun) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Free the executor's resources (nothing, unless a subclass holds some)."""

    def __enter__(self) -> BaseExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def dumps_fn(fn: Callable) -> tuple[bytes, str]:
    """``fn`` pickled for worker processes (cloudpickle, so closures work too) and its digest."""
    import hashlib

    import cloudpickle

    try:
        data = cloudpickle.dumps(fn, protocol=5)
    except Exception as exc:
        raise TypeError(
            f"cannot send {fn!r} to worker processes ({exc}); define it at module level and "
            "bind parameters with functools.partial"
        ) from exc
    return data, hashlib.sha256(data).hexdigest()


def dumps_item(run: MapRun, i: int) -> bytes | None:
    """Item ``i`` pickled for a worker, or None after recording why it cannot be."""
    try:
        return pickle.dumps(run.items[i], protocol=5)
    except Exception as exc:
        run.fail(i, "error", *exception_summary(exc))
        return None
