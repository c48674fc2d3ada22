"""The Dask executor: items as Dask tasks, each run in a child process on its worker.

The driver pickles the function and every item itself and sends bytes, so Dask workers never
import the project's code; on the worker, :func:`run_in_sandbox` hands the bytes to a child
process (one per worker thread, started with :meth:`~._sandbox.Sandbox.spawn` and reused).
That child enforces the wall-clock limit and takes the faults of its items: an item that hangs
or kills its process costs a child, never the Dask worker. When a whole Dask worker dies, the
scheduler moves its tasks to other workers (up to its ``allowed-failures``, which the local
cluster made here sets to 1) and a task it gives up on fails with ``worker_lost``. Results are
collected with ``as_completed`` as they finish and released at once, so a worker lost later
holds no finished result.
"""

from __future__ import annotations

import os
import re
import threading
import uuid
from collections import Counter
from typing import Any

from pipeline.executors._outcome import Reply, exception_summary
from pipeline.executors._run import BaseExecutor, MapRun, dumps_fn, dumps_item
from pipeline.executors._sandbox import Sandbox

_worker_state = threading.local()


class DaskExecutor(BaseExecutor):
    """Runs items on a Dask cluster: ``address`` of a scheduler, or None for a local one.

    The local cluster has ``n_workers`` processes (None: one per core) of one thread each,
    listens on 127.0.0.1 only and has no dashboard. The client (and cluster) is made on the
    first ``map`` and kept until :meth:`close`, so several maps share it.
    """

    def __init__(self, address: str | None = None, n_workers: int | None = None) -> None:
        self.address = address
        self.n_workers = n_workers
        self._client: Any = None
        self._cluster: Any = None

    def client(self) -> Any:
        """The ``distributed.Client`` (made on first use)."""
        if self._client is None:
            import dask
            from distributed import Client, LocalCluster

            if self.address is None:
                with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
                    self._cluster = LocalCluster(
                        n_workers=self.n_workers or os.cpu_count() or 1,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=None,
                        # no dashboard, and the scheduler's HTTP routes on a free loopback port
                        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                    )
                self._client = Client(self._cluster)
            else:
                self._client = Client(self.address)
        return self._client

    def close(self) -> None:
        """Close the client, and the cluster when this executor made it."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def _execute(self, run: MapRun) -> None:
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        client = self.client()
        fn_bytes, fn_digest = dumps_fn(run.fn)
        timeout_s = run.policy.timeout_s
        prefix = f"{re.sub(r'[^A-Za-z0-9_]+', '_', run.desc or 'item')}-{uuid.uuid4().hex[:8]}"
        attempts: Counter[int] = Counter()
        items: dict[int, bytes] = {}

        def submit(i: int) -> Any:
            attempts[i] += 1
            return client.submit(
                run_in_sandbox,
                fn_bytes,
                fn_digest,
                items[i],
                timeout_s,
                key=f"{prefix}-{i}-{attempts[i]}",
                pure=False,
            )

        for i in run.todo:
            item = dumps_item(run, i)
            if item is not None:
                items[i] = item
        futures = {submit(i): i for i in items}
        finished = as_completed(list(futures))
        try:
            for future in finished:
                i = futures.pop(future)
                try:
                    reply = future.result()
                except KilledWorker as exc:
                    run.fail(i, "worker_lost", f"Dask worker died running the item: {exc}")
                    continue
                except Exception as exc:
                    run.fail(i, "error", *exception_summary(exc))
                    continue
                finally:
                    future.release()
                if run.settle(i, reply, attempts[i]):
                    retry = submit(i)
                    futures[retry] = i
                    finished.add(retry)
        finally:
            if futures:
                client.cancel(list(futures))


def run_in_sandbox(fn_bytes: bytes, fn_digest: str, item: bytes, timeout_s: float | None) -> Reply:
    """The Dask task: run one pickled item in this worker thread's child process."""
    sandbox = getattr(_worker_state, "sandbox", None)
    if sandbox is None:
        sandbox = _worker_state.sandbox = Sandbox.spawn()
    reply = sandbox.run(fn_bytes, fn_digest, item, timeout_s)
    if reply[0] in ("timeout", "worker_lost"):
        sandbox.kill()
        _worker_state.sandbox = None
    return reply
