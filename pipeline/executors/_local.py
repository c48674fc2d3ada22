"""The local executor: a small pool of child processes that survives its items' faults.

:class:`concurrent.futures.ProcessPoolExecutor` cannot stop a running task and breaks as a
whole when one worker dies, so this pool keeps one :class:`~._sandbox.Sandbox` (process + pipe)
per worker and gives each one item at a time. A hung item is stopped by killing its process; a
dead process fails only its own item (tried again up to ``retries`` times); in both cases a
fresh process takes the next item.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import Counter, deque
from multiprocessing.connection import Connection, wait

from pipeline.executors._run import BaseExecutor, MapRun, dumps_fn, dumps_item
from pipeline.executors._sandbox import Sandbox


class LocalExecutor(BaseExecutor):
    """Runs items in ``n_workers`` local processes (None: one per core).

    ``start_method`` is a :mod:`multiprocessing` start method (None: the platform default,
    as for ``ProcessPoolExecutor``). The processes live for one ``map`` call.
    """

    def __init__(self, n_workers: int | None = None, start_method: str | None = None) -> None:
        self.n_workers = n_workers
        self.start_method = start_method

    def _execute(self, run: MapRun) -> None:
        ctx = multiprocessing.get_context(self.start_method)
        fn_bytes, fn_digest = dumps_fn(run.fn)
        timeout_s = run.policy.timeout_s
        n_procs = max(1, min(self.n_workers or os.cpu_count() or 1, len(run.todo)))
        queue = deque(run.todo)
        attempts: Counter[int] = Counter()
        idle: list[Sandbox] = []
        busy: dict[Connection, Sandbox] = {}
        try:
            while queue or busy:
                while queue and (idle or len(idle) + len(busy) < n_procs):
                    i = queue.popleft()
                    item = dumps_item(run, i)
                    if item is None:
                        continue
                    sandbox = idle.pop() if idle else Sandbox.start(ctx)
                    attempts[i] += 1
                    sandbox.submit(i, fn_bytes, fn_digest, item, timeout_s)
                    busy[sandbox.conn] = sandbox
                if not busy:
                    continue
                deadlines = [s.deadline for s in busy.values() if s.deadline is not None]
                wait_s = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
                for conn in wait(list(busy), wait_s):
                    sandbox = busy[conn]
                    i = sandbox.index
                    reply = sandbox.receive()
                    if reply is None:  # the function is loaded; the item runs on
                        continue
                    del busy[conn]
                    if reply[0] == "worker_lost":
                        sandbox.kill()
                    else:
                        idle.append(sandbox)
                    if run.settle(i, reply, attempts[i]):
                        queue.appendleft(i)
                now = time.monotonic()
                for conn, sandbox in list(busy.items()):
                    if sandbox.deadline is not None and now >= sandbox.deadline:
                        del busy[conn]
                        i = sandbox.index
                        run.settle(i, sandbox.expire(), attempts[i])
        finally:
            for sandbox in idle:
                sandbox.close()
            for sandbox in busy.values():
                sandbox.kill()
