"""The serial executor: items one after the other in this process."""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from pipeline.executors._outcome import exception_summary
from pipeline.executors._run import BaseExecutor, MapRun
from pipeline.executors._sandbox import timeout_reply


class SerialExecutor(BaseExecutor):
    """Runs items one after the other in this process (tests, debugging, tiny inputs).

    An item that raises becomes an ``error`` failure. The wall-clock limit is enforced with
    SIGALRM when ``map`` runs in the main thread on POSIX; it interrupts Python code but not a
    blocking call inside a C library, and elsewhere there is no limit. A crash of this process
    ends the run: resume it from the checkpoint, or use :class:`LocalExecutor` to isolate items.
    """

    def _execute(self, run: MapRun) -> None:
        timeout_s = run.policy.timeout_s
        for i in run.todo:
            try:
                with _alarm(timeout_s):
                    value = run.fn(run.items[i])
            except _ItemTimeout:
                run.settle(i, timeout_reply(timeout_s, "interrupted"), 1)
            except Exception as exc:
                run.fail(i, "error", *exception_summary(exc))
            else:
                run.succeed(i, value)


class _ItemTimeout(BaseException):
    """Raised by SIGALRM inside an item; a BaseException, so ``except Exception`` lets it by."""


@contextmanager
def _alarm(timeout_s: float | None) -> Iterator[None]:
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if timeout_s is None or not usable:
        yield
        return

    def on_alarm(signum: int, frame: object) -> None:
        raise _ItemTimeout

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
