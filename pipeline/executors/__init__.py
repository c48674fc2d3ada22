"""Executors: one interface for running a function over many items (trials, recordings, folds).

``executor.map(fn, items, desc, *, keys, policy, checkpoint)`` returns, per item and in input
order, either ``fn(item)`` or a :class:`Failure` (key, kind, message, traceback): a failing item
never aborts the others. Results come back in input order, so a parallel run equals a serial one
as long as ``fn`` is deterministic per item (every random draw in this project is seeded per
item). Long runs show one progress bar, quiet when stderr is not a terminal.

- :class:`SerialExecutor`: in this process (wall-clock limit by SIGALRM, main thread only).
- :class:`LocalExecutor`: a pool of local processes that kills hung items and replaces dead
  workers (``ProcessPoolExecutor`` can do neither).
- :class:`DaskExecutor`: a Dask cluster; each worker runs its items in a child process, so a
  hung or crashing item costs a child process, not the Dask worker.

:class:`FaultPolicy` holds the wall-clock limit per item, the retries of items whose worker
died (default 1) and an optional result check such as :func:`non_finite`. A
:class:`CheckpointStore` keeps finished results so that an interrupted run resumes where it
stopped. Stages take a ``map_fn(fn, items) -> list``; :func:`stage_map` makes one that turns
failures into the stage's own rows (``on_failure``) or raises :class:`ItemsFailed` after every
item has run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

from pipeline.executors._checkpoint import CheckpointStore, digest, fingerprint
from pipeline.executors._dask import DaskExecutor
from pipeline.executors._local import LocalExecutor
from pipeline.executors._outcome import KINDS, Failure, FailureKind, FaultPolicy, non_finite
from pipeline.executors._run import BaseExecutor, Keys
from pipeline.executors._serial import SerialExecutor

__all__ = [
    "KINDS",
    "BaseExecutor",
    "CheckpointStore",
    "DaskExecutor",
    "Executor",
    "Failure",
    "FailureKind",
    "FaultPolicy",
    "ItemsFailed",
    "LocalExecutor",
    "MapFn",
    "SerialExecutor",
    "digest",
    "fingerprint",
    "make_executor",
    "non_finite",
    "stage_map",
]


class Executor(Protocol):
    """Anything that maps a picklable function over items, outcomes in input order."""

    def map(
        self,
        fn: Callable[[Any], Any],
        items: Sequence[Any],
        desc: str = "",
        *,
        keys: Keys = None,
        policy: FaultPolicy | None = None,
        checkpoint: CheckpointStore | None = None,
    ) -> list[Any]: ...

    def close(self) -> None: ...


class MapFn(Protocol):
    """What stages call: ``map_fn(fn, items) -> list`` of results in input order.

    ``keys`` name the items in failures; ``on_failure(item, failure)`` returns the stage's row
    for an item that gave no result (``failure`` has ``key``, ``kind``, ``message``,
    ``traceback`` and ``attempts``). Without ``on_failure``, a failure raises after every item ran.
    """

    def __call__(
        self,
        fn: Callable[[Any], Any],
        items: Sequence[Any],
        *,
        keys: Keys = None,
        on_failure: Callable[[Any, Failure], Any] | None = None,
    ) -> list[Any]: ...


class ItemsFailed(Exception):
    """Items of a map failed and the caller gave no ``on_failure`` to turn them into rows."""

    def __init__(self, desc: str, failures: Sequence[Failure], n_items: int) -> None:
        self.failures = list(failures)
        shown = "\n".join(f"  {f}" for f in self.failures[:10])
        more = f"\n  ... and {len(self.failures) - 10} more" if len(self.failures) > 10 else ""
        super().__init__(
            f"{desc or 'map'}: {len(self.failures)} of {n_items} items failed "
            f"(finished items are kept in the checkpoint, if any)\n{shown}{more}"
        )


def stage_map(
    executor: Executor,
    desc: str,
    *,
    policy: FaultPolicy | None = None,
    checkpoint: CheckpointStore | None = None,
) -> MapFn:
    """The ``map_fn`` a stage takes, running on ``executor`` with one policy and checkpoint.

    The stage calls ``map_fn(fn, items, keys=..., on_failure=...)``; every item runs, finished
    ones are checkpointed, and failures become ``on_failure(item, failure)`` rows (or raise
    :class:`ItemsFailed` at the end when the stage gave no ``on_failure``).
    """

    def map_fn(
        fn: Callable[[Any], Any],
        items: Sequence[Any],
        *,
        keys: Keys = None,
        on_failure: Callable[[Any, Failure], Any] | None = None,
    ) -> list[Any]:
        items = list(items)
        outcomes = executor.map(fn, items, desc, keys=keys, policy=policy, checkpoint=checkpoint)
        failures = [o for o in outcomes if isinstance(o, Failure)]
        if failures and on_failure is None:
            raise ItemsFailed(desc, failures, len(items))
        return [
            on_failure(x, o) if isinstance(o, Failure) else o
            for x, o in zip(items, outcomes, strict=True)
        ]

    return map_fn


def make_executor(
    kind: str = "local", n_workers: int | None = None, address: str | None = None
) -> BaseExecutor:
    """An executor by name: ``serial``, ``local`` (processes) or ``dask`` (``address``: the
    scheduler, None for a local cluster). Use it as a context manager, so a cluster closes."""
    if kind == "serial":
        return SerialExecutor()
    if kind == "local":
        return LocalExecutor(n_workers)
    if kind == "dask":
        return DaskExecutor(address, n_workers)
    raise ValueError(f"unknown executor {kind!r}: choose serial, local or dask")
