"""Checkpoints: finished items are never recomputed on resume; a change of input misses."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from test_executors import allow, faulty, items_of, n_calls, same_bytes, seeded

from pipeline.executors import (
    CheckpointStore,
    Failure,
    FaultPolicy,
    LocalExecutor,
    SerialExecutor,
    digest,
    fingerprint,
)


def stored(store: CheckpointStore) -> list[Path]:
    return sorted(p for p in store.root.rglob("*") if p.suffix in (".json", ".pkl"))


def test_resume_runs_only_what_did_not_finish(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = items_of(["ok", "ok", "raise_once", "ok", "exit_once"], tmp_path / "calls")
    first = LocalExecutor(2).map(faulty, items, checkpoint=store)
    assert isinstance(first[2], Failure)
    assert first[4] == {"x": 4, "v": 16.0}  # a lost worker's item was retried within the run
    second = LocalExecutor(2).map(faulty, items, checkpoint=store)
    assert second == [{"x": x, "v": float(x * x)} for x in range(5)]
    assert [n_calls(tmp_path / "calls", x) for x in range(5)] == [1, 1, 2, 1, 2]


def test_interrupted_run_resumes_where_it_stopped(tmp_path):
    """A serial run whose process is killed at item 3; the next run computes only 3, 4, 5."""
    store = CheckpointStore(tmp_path / "ckpt")
    folder = tmp_path / "calls"
    items = items_of(["ok", "ok", "ok", "sigkill_unless_allowed", "ok", "ok"], folder)
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_executors import faulty
        from pipeline.executors import CheckpointStore, SerialExecutor
        SerialExecutor().map(faulty, {items!r}, checkpoint=CheckpointStore({str(store.root)!r}))
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()
    assert len(stored(store)) == 3

    allow(folder)
    out = LocalExecutor(2).map(faulty, items, checkpoint=store)
    assert out == [{"x": x, "v": float(x * x)} for x in range(6)]
    assert [n_calls(folder, x) for x in range(6)] == [1, 1, 1, 2, 1, 1]


def test_resumed_results_equal_a_fresh_serial_run(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = list(range(6))
    LocalExecutor(2).map(seeded, items[:4], checkpoint=store)
    resumed = LocalExecutor(2).map(seeded, items, checkpoint=store)
    assert same_bytes(resumed, SerialExecutor().map(seeded, items))


def test_changed_parameters_miss_the_checkpoint(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = items_of(["ok", "ok"], tmp_path / "calls")
    one = SerialExecutor().map(functools.partial(faulty, scale=1.0), items, checkpoint=store)
    two = SerialExecutor().map(functools.partial(faulty, scale=2.0), items, checkpoint=store)
    assert [r["v"] for r in one] == [0.0, 1.0]
    assert [r["v"] for r in two] == [0.0, 2.0]
    assert n_calls(tmp_path / "calls", 1) == 2


def test_changed_salt_misses_and_the_same_salt_hits(tmp_path):
    items = items_of(["ok"], tmp_path / "calls")
    for salt in ("inputs-v1", "inputs-v1", "inputs-v2"):
        SerialExecutor().map(faulty, items, checkpoint=CheckpointStore(tmp_path / "c", salt))
    assert n_calls(tmp_path / "calls", 0) == 2


def test_failures_are_not_stored(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = items_of(["raise", "nan", "ok"], tmp_path / "calls")
    out = SerialExecutor().map(faulty, items, checkpoint=store, policy=FaultPolicy(check=repr))
    assert all(isinstance(o, Failure) for o in out)  # repr returns a reason for every result
    out = SerialExecutor().map(faulty, items, checkpoint=store)
    assert [type(o).__name__ for o in out] == ["Failure", "dict", "dict"]
    assert len(stored(store)) == 2


def test_plain_results_are_json_and_others_pickles(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    SerialExecutor().map(faulty, items_of(["ok"], tmp_path / "calls"), checkpoint=store)
    SerialExecutor().map(seeded, [1], checkpoint=store)  # holds an array
    SerialExecutor().map(tuple, [[1, 2]], checkpoint=store)  # a tuple is not JSON
    assert sorted(p.suffix for p in stored(store)) == [".json", ".pkl", ".pkl"]
    assert SerialExecutor().map(tuple, [[1, 2]], checkpoint=store) == [(1, 2)]


def test_writes_leave_no_temporary_files_and_name_the_function(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    LocalExecutor(2).map(seeded, list(range(5)), checkpoint=store)
    names = [p.name for p in store.root.rglob("*") if p.is_file()]
    assert not [n for n in names if n.endswith(".tmp")]
    (description,) = store.root.rglob("function.txt")
    assert "test_executors.seeded" in description.read_text()


def test_unreadable_result_file_is_recomputed(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = items_of(["ok", "ok"], tmp_path / "calls")
    SerialExecutor().map(faulty, items, checkpoint=store)
    torn = stored(store)[0]
    torn.write_bytes(torn.read_bytes()[:3])
    out = SerialExecutor().map(faulty, items, checkpoint=store)
    assert out == [{"x": 0, "v": 0.0}, {"x": 1, "v": 1.0}]
    assert sum(n_calls(tmp_path / "calls", x) for x in range(2)) == 3


def test_clear_forgets_everything(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    SerialExecutor().map(seeded, [1, 2], checkpoint=store)
    store.clear()
    assert not store.root.exists()


# --------------------------------------------------------------------------------- digests
@dataclass(frozen=True)
class _Cfg:
    names: frozenset
    gain: float


_VALUE_SRC = (
    "{'b': {'x', 'y', 'z', 'w'}, 'a': np.arange(6).reshape(2, 3), "
    "'p': Path('data/raw'), 'c': _Cfg(frozenset({'eye', 'arm', 'hand'}), 0.5)}"
)


def test_digest_is_the_same_in_other_processes_whatever_the_hash_seed():
    here = digest(eval(_VALUE_SRC))
    script = textwrap.dedent(
        f"""
        import sys
        sys.path[:0] = {[str(Path(__file__).parent), *sys.path]!r}
        from pathlib import Path
        import numpy as np
        from test_executors_checkpoint import _Cfg
        from pipeline.executors import digest
        print(digest({_VALUE_SRC}))
        """
    )
    for seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        out = subprocess.run([sys.executable, "-c", script], capture_output=True, env=env)
        assert out.stdout.decode().strip() == here, out.stderr.decode()


def test_digest_tells_content_apart():
    base = {"a": np.zeros(2, np.int32)}
    assert digest(base) == digest({"a": np.zeros(2, np.int32)})
    assert digest(base) != digest({"a": np.zeros(1, np.int64)})  # same bytes, other dtype
    assert digest([1, 2]) != digest((1, 2))
    assert digest({"a": 1, "b": 2}) == digest({"b": 2, "a": 1})
    assert digest(functools.partial(faulty, scale=1.0)) != digest(
        functools.partial(faulty, scale=2.0)
    )


def test_fingerprint_follows_file_size_and_time(tmp_path):
    (tmp_path / "a.mcap").write_bytes(b"1234")
    before = fingerprint([tmp_path])
    assert fingerprint([tmp_path]) == before
    (tmp_path / "a.mcap").write_bytes(b"12345")
    assert fingerprint([tmp_path]) != before
