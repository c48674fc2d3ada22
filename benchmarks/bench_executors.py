"""Executor overhead per item, against the plain maps the executors replace.

Ours is ``pipeline.executors`` (fault isolation, timeouts, progress, order, checkpoints); the
peers are ``concurrent.futures.ProcessPoolExecutor.map`` (chunksize 1, as the old
LocalExecutor) for local processes and ``Client.map`` + ``gather`` for Dask, on the same
two-worker loopback cluster. Times include starting the pool, as each stage pays it once per
map. Writes ``out/bench/executors.json``; ``ratio`` is peer time / our time (above 1: ours
is faster).
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _common import best_of, row, write

from pipeline.executors import CheckpointStore, DaskExecutor, LocalExecutor, SerialExecutor

N_TRIVIAL = 2000
N_WORK = 100
WORK_S = 0.02
N_DASK = 400


def identity(x: int) -> int:
    """The trivial item: all of its time is the executor's."""
    return x


def busy(x: int) -> int:
    """An item of ``WORK_S`` seconds of CPU."""
    end = time.perf_counter() + WORK_S
    while time.perf_counter() < end:
        pass
    return x


def _peer_pool(fn, items) -> list:
    with ProcessPoolExecutor(max_workers=2) as pool:
        return list(pool.map(fn, items, chunksize=1))


def _with_checkpoint(items) -> list:
    with tempfile.TemporaryDirectory() as d:
        return LocalExecutor(2).map(identity, items, checkpoint=CheckpointStore(d))


def main() -> None:
    rows = []
    trivial = list(range(N_TRIVIAL))

    ours = best_of(lambda: SerialExecutor().map(identity, trivial))
    peer = best_of(lambda: [identity(x) for x in trivial])
    rows.append(_per_item("serial_overhead_per_item", ours, peer, "list comprehension", N_TRIVIAL))

    ours = best_of(lambda: LocalExecutor(2).map(identity, trivial))
    peer = best_of(lambda: _peer_pool(identity, trivial))
    rows.append(_per_item("local_overhead_per_item", ours, peer, "ProcessPoolExecutor", N_TRIVIAL))

    ours = best_of(lambda: _with_checkpoint(trivial))
    rows.append(
        _per_item("local_checkpointed_per_item", ours, peer, "ProcessPoolExecutor", N_TRIVIAL)
    )

    with tempfile.TemporaryDirectory() as d:
        store = CheckpointStore(d)
        LocalExecutor(2).map(identity, trivial, checkpoint=store)
        ours = best_of(lambda: LocalExecutor(2).map(identity, trivial, checkpoint=store))
    rows.append(_per_item("resume_restore_per_item", ours, None, None, N_TRIVIAL))

    work = list(range(N_WORK))
    ours = best_of(lambda: LocalExecutor(2).map(busy, work))
    peer = best_of(lambda: _peer_pool(busy, work))
    rows.append(
        row(
            f"local_wall_{N_WORK}_items_of_{WORK_S * 1e3:g}ms",
            "s",
            ours,
            peer,
            "ProcessPoolExecutor",
            higher_is_better=False,
        )
    )

    with DaskExecutor(n_workers=2) as ex:
        client = ex.client()
        dask_items = list(range(N_DASK))
        ex.map(identity, dask_items[:4])  # start the workers' child processes
        ours = best_of(lambda: ex.map(identity, dask_items))
        peer = best_of(lambda: client.gather(client.map(identity, dask_items, pure=False)))
    rows.append(_per_item("dask_overhead_per_item", ours, peer, "Client.map+gather", N_DASK))
    write("executors", rows)


def _per_item(metric: str, ours_s: float, peer_s: float | None, peer_name, n: int) -> dict:
    peer = None if peer_s is None else peer_s / n * 1e3
    return row(metric, "ms/item", ours_s / n * 1e3, peer, peer_name, higher_is_better=False)


if __name__ == "__main__":
    main()
