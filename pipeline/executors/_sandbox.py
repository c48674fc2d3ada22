"""A child process that runs items one at a time, so that a fault in an item stays in it.

The parent sends ``("fn", pickled function)`` once (the child answers ``("loaded",)``), then
``("item", pickled item)`` per item, and reads one reply per item (see
:data:`pipeline.executors._outcome.Reply`). An item that raises becomes an ``error`` reply; an
item that hangs is stopped by killing the process (the only way to stop running Python code),
and a process that dies gives ``worker_lost``. The item's wall-clock limit starts once the
function is loaded, so importing its modules does not count against it. The child
ignores SIGINT (the parent decides what an interrupt stops) and exits when its parent dies, so
a killed driver or Dask worker leaves no orphan running.

Local pools start children with :mod:`multiprocessing` (:meth:`Sandbox.start`); Dask workers,
which are daemonic processes and may not use multiprocessing children, start them with
:mod:`subprocess` (:meth:`Sandbox.spawn`, POSIX only).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from typing import Any

from pipeline.executors._outcome import Reply, exception_summary

_CHILD = "import sys; from pipeline.executors._sandbox import serve_fd; serve_fd(int(sys.argv[1]))"
_PARENT_POLL_S = 0.5
LOAD_LIMIT_S = 120.0
"""Least wall-clock limit for a child to load the function (import its modules)."""


class Sandbox:
    """One child process and the parent's end of its pipe; runs one item at a time."""

    def __init__(self, conn: Connection, proc: multiprocessing.process.BaseProcess | Any) -> None:
        self.conn = conn
        self._proc = proc
        self._fn_digest: str | None = None
        self._timeout_s: float | None = None
        self.loading = False
        """Whether the child is still loading the function of the running item."""
        self.index: int | None = None
        """Input position of the running item (None when idle)."""
        self.deadline: float | None = None
        """``time.monotonic()`` by which the running item must finish (None: no limit)."""

    @classmethod
    def start(cls, ctx: multiprocessing.context.BaseContext | None = None) -> Sandbox:
        """A child started by :mod:`multiprocessing` (``ctx``: a start-method context)."""
        ctx = ctx or multiprocessing.get_context()
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=serve, args=(child,), name="pipeline-executor")
        proc.start()
        child.close()
        return cls(parent, proc)

    @classmethod
    def spawn(cls) -> Sandbox:
        """A child started as a fresh interpreter with :mod:`subprocess` (given our sys.path)."""
        ours, theirs = socket.socketpair()
        with theirs:
            proc = subprocess.Popen(
                [sys.executable, "-c", _CHILD, str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
            )
        sandbox = cls(Connection(ours.detach()), proc)
        sandbox._send(("path", list(sys.path)))
        return sandbox

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._proc.pid

    def submit(
        self, index: int, fn_bytes: bytes, fn_digest: str, item: bytes, timeout_s: float | None
    ) -> None:
        """Start item ``index`` (its pickle ``item``) with ``fn``, sent only when it changed.

        The item's wall-clock limit starts once the child has loaded ``fn`` (which may import
        modules); the loading has its own limit of at least :data:`LOAD_LIMIT_S`.
        """
        self._timeout_s = timeout_s
        self.loading = self._fn_digest != fn_digest
        if self.loading:
            self._send(("fn", fn_bytes))
            self._fn_digest = fn_digest
        self._send(("item", item))
        self.index = index
        self._start_clock()

    def receive(self) -> Reply | None:
        """The reply for the running item (blocks); a dead child gives ``worker_lost``.

        None means the child has only loaded the function: the item is still running.
        """
        try:
            reply = self.conn.recv()
        except (EOFError, OSError):
            reply = ("worker_lost", f"worker process died while running the item ({self._exit()})")
        if reply[0] == "loaded":
            self.loading = False
            self._start_clock()
            return None
        self.index, self.deadline = None, None
        return reply

    def expire(self) -> Reply:
        """Kill the child at its deadline; the timeout reply for its item."""
        what = "the worker was still loading the function" if self.loading else "still running"
        limit = self._limit()
        self.kill()
        self.index, self.deadline = None, None
        return timeout_reply(limit, "process killed", what)

    def run(self, fn_bytes: bytes, fn_digest: str, item: bytes, timeout_s: float | None) -> Reply:
        """Run one item to its reply, killing the child when it passes its limit."""
        self.submit(0, fn_bytes, fn_digest, item, timeout_s)
        while True:
            wait_s = None if self.deadline is None else max(0.0, self.deadline - time.monotonic())
            if not self.conn.poll(wait_s):
                return self.expire()
            reply = self.receive()
            if reply is not None:
                return reply

    def _limit(self) -> float | None:
        if self._timeout_s is None:
            return None
        return max(self._timeout_s, LOAD_LIMIT_S) if self.loading else self._timeout_s

    def _start_clock(self) -> None:
        limit = self._limit()
        self.deadline = None if limit is None else time.monotonic() + limit

    def kill(self) -> None:
        """Stop the child now (SIGKILL) and reap it."""
        with contextlib.suppress(OSError, ValueError):
            self._proc.kill()
        self._wait(5.0)
        self.conn.close()

    def close(self) -> None:
        """Ask the child to exit; kill it if it does not within a second."""
        with contextlib.suppress(OSError, ValueError):
            self.conn.send(None)
        if not self._wait(1.0):
            self.kill()
        self.conn.close()

    def _send(self, msg: tuple) -> None:
        # A child that already died shows up as end-of-file in ``receive``.
        with contextlib.suppress(OSError):
            self.conn.send(msg)

    def _wait(self, timeout_s: float) -> bool:
        if isinstance(self._proc, subprocess.Popen):
            try:
                self._proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                return False
            return True
        self._proc.join(timeout_s)
        return self._proc.exitcode is not None

    def _exit(self) -> str:
        self._wait(2.0)
        code = getattr(self._proc, "exitcode", getattr(self._proc, "returncode", None))
        if code is None:
            return "exit status unknown"
        if code < 0:
            try:
                return f"killed by {signal.Signals(-code).name}"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"


def timeout_reply(timeout_s: float | None, action: str, what: str = "still running") -> Reply:
    """The reply for an item stopped at its wall-clock limit."""
    return ("timeout", f"{what} after the {timeout_s:g} s wall-clock limit; {action}")


def serve(conn: Connection) -> None:
    """The child's loop: load the function, run items, reply; return at end of input."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()
    fn: Any = None
    load_error: BaseException | None = None
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        tag, payload = msg
        if tag == "path":
            sys.path[:] = payload
        elif tag == "fn":
            try:
                fn, load_error = pickle.loads(payload), None
            except BaseException as exc:
                fn, load_error = None, exc
            conn.send(("loaded",))
        else:
            conn.send(_call(fn, load_error, payload))


def serve_fd(fd: int) -> None:
    """:func:`serve` on an inherited socket (the :meth:`Sandbox.spawn` child's entry point)."""
    serve(Connection(fd))


def _call(fn: Any, load_error: BaseException | None, item: bytes) -> Reply:
    try:
        if load_error is not None:
            raise RuntimeError(f"the worker could not load the function: {load_error}")
        value = fn(pickle.loads(item))
        return ("ok", pickle.dumps(value, protocol=5))
    except BaseException as exc:
        return ("error", *exception_summary(exc))


def _exit_with_parent() -> None:
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(_PARENT_POLL_S)
            if os.getppid() != parent:
                os._exit(70)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
