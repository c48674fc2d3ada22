"""Executors: one interface for running a function over many items (trials, recordings).

Every stage that works per item takes a ``map_fn(fn, items) -> list`` argument; these classes
provide it. Results always come back in input order, so a parallel run is identical to a serial
one as long as ``fn`` is deterministic per item (every random draw in this project is seeded per
item). Long runs show one progress bar, quiet when stderr is not a terminal.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Protocol, TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")
R = TypeVar("R")


class Executor(Protocol):
    """Anything that maps a picklable function over items and returns results in order."""

    def map(self, fn: Callable[[T], R], items: Iterable[T], desc: str = "") -> list[R]: ...


class SerialExecutor:
    """Runs items one after the other in this process (tests, debugging, tiny inputs)."""

    def map(self, fn: Callable[[T], R], items: Iterable[T], desc: str = "") -> list[R]:
        items = list(items)
        return [fn(x) for x in tqdm(items, desc=desc, disable=None, leave=False)]


class LocalExecutor:
    """Runs items in a pool of local processes; ``n_workers=None`` uses every core."""

    def __init__(self, n_workers: int | None = None, chunksize: int = 1) -> None:
        self.n_workers = n_workers
        self.chunksize = chunksize

    def map(self, fn: Callable[[T], R], items: Iterable[T], desc: str = "") -> list[R]:
        items = list(items)
        n = self.n_workers or os.cpu_count() or 1
        if n <= 1 or len(items) <= 1:
            return SerialExecutor().map(fn, items, desc)
        with ProcessPoolExecutor(max_workers=min(n, len(items))) as pool:
            it = pool.map(fn, items, chunksize=self.chunksize)
            return list(tqdm(it, total=len(items), desc=desc, disable=None, leave=False))


class DaskExecutor:
    """Runs items on a Dask cluster (``address`` of a scheduler, or None for a local cluster)."""

    def __init__(self, address: str | None = None, n_workers: int | None = None) -> None:
        self.address = address
        self.n_workers = n_workers

    def map(self, fn: Callable[[T], R], items: Iterable[T], desc: str = "") -> list[R]:
        from dask.distributed import Client, LocalCluster

        items = list(items)
        if self.address is None:
            cluster = LocalCluster(
                n_workers=self.n_workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        else:
            cluster, client = None, Client(self.address)
        try:
            futures = client.map(fn, items, pure=False)
            return client.gather(futures)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def make_executor(kind: str = "local", n_workers: int | None = None, address: str | None = None):
    """An executor by name: ``serial``, ``local`` (processes) or ``dask``."""
    if kind == "serial":
        return SerialExecutor()
    if kind == "local":
        return LocalExecutor(n_workers)
    if kind == "dask":
        return DaskExecutor(address, n_workers)
    raise ValueError(f"unknown executor {kind!r}: choose serial, local or dask")
