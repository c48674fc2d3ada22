"""The Dask executor on a real two-worker LocalCluster (loopback only, no dashboard).

The cluster's scheduler allows one failure per task (``allowed-failures: 1``), so a task whose
Dask worker dies is tried once more before it fails, as the executor's own local cluster does.
The tests that kill a Dask worker run last: the nanny restarts it, but later tests would wait.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from test_executors import faulty, items_of, n_calls, same_bytes, seeded

from pipeline.executors import (
    CheckpointStore,
    DaskExecutor,
    Failure,
    FaultPolicy,
    SerialExecutor,
    digest,
    non_finite,
)

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    import dask

    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 1}),
        distributed.LocalCluster(
            host="127.0.0.1",
            dashboard_address=None,
            processes=True,
            n_workers=2,
            threads_per_worker=1,
            # as DaskExecutor's own cluster: the scheduler's HTTP routes on a free loopback port
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
        ) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def dask_ex(cluster):
    with DaskExecutor(cluster.scheduler_address) as ex:
        yield ex


def kill_worker_once(item: tuple[str, int, str]) -> dict:
    """Item 'kill' kills its Dask worker (the sandbox's parent) the first time, after it saw
    at least two other results checkpointed; it lists those results before the kill."""
    action, x, folder = item
    marker = Path(folder) / f"killed-{x}"
    if action == "kill" and not marker.exists():
        marker.touch()
        store = Path(folder) / "ckpt"
        for _ in range(300):  # wait (at most ~30 s) for the other worker's results
            done = sorted(p.name for p in store.rglob("*.json"))
            if len(done) >= 2:
                break
            time.sleep(0.1)
        (Path(folder) / "done-before-kill.txt").write_text("\n".join(done))
        os.kill(os.getppid(), signal.SIGKILL)
        time.sleep(60)  # this process exits with its parent
    if action == "kill_always":
        os.kill(os.getppid(), signal.SIGKILL)
        time.sleep(60)
    return faulty(("slow" if action == "slow" else "ok", x, folder))


def test_dask_equals_serial_byte_for_byte(dask_ex):
    items = list(range(8))
    assert same_bytes(dask_ex.map(seeded, items, "seeded"), SerialExecutor().map(seeded, items))


def test_dask_raising_item_leaves_the_others_done(dask_ex, tmp_path):
    items = items_of(["ok", "ok", "raise", "ok", "ok"], tmp_path)
    out = dask_ex.map(faulty, items, keys=lambda it: f"trial-{it[1]}")
    assert isinstance(out[2], Failure)
    assert (out[2].key, out[2].kind, out[2].message) == (
        "trial-2",
        "error",
        "ValueError: bad item 2",
    )
    assert [out[i]["x"] for i in (0, 1, 3, 4)] == [0, 1, 3, 4]


def test_dask_hung_item_times_out_and_the_others_finish(dask_ex, tmp_path):
    items = items_of(["hang", "ok", "ok", "ok"], tmp_path)
    out = dask_ex.map(faulty, items, policy=FaultPolicy(timeout_s=1.0))
    assert isinstance(out[0], Failure) and out[0].kind == "timeout"
    assert [r["x"] for r in out[1:]] == [1, 2, 3]


def test_dask_item_that_kills_its_process_is_retried_once_then_failed(dask_ex, tmp_path):
    items = items_of(["sigkill", "exit_once", "ok"], tmp_path)
    out = dask_ex.map(faulty, items)
    assert isinstance(out[0], Failure)
    assert (out[0].kind, out[0].attempts) == ("worker_lost", 2)
    assert "SIGKILL" in out[0].message
    assert out[1:] == [{"x": 1, "v": 1.0}, {"x": 2, "v": 4.0}]
    assert [n_calls(tmp_path, x) for x in range(3)] == [2, 2, 1]


def test_dask_non_finite_result_is_a_failure(dask_ex, tmp_path):
    out = dask_ex.map(
        faulty, items_of(["nan", "ok"], tmp_path), policy=FaultPolicy(check=non_finite)
    )
    assert isinstance(out[0], Failure) and out[0].kind == "non_finite"
    assert out[1] == {"x": 1, "v": 1.0}


def test_dask_resume_skips_checkpointed_items(dask_ex, tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = items_of(["ok", "raise_once", "ok"], tmp_path)
    dask_ex.map(faulty, items, checkpoint=store)
    out = dask_ex.map(faulty, items, checkpoint=store)
    assert out == [{"x": x, "v": float(x * x)} for x in range(3)]
    assert [n_calls(tmp_path, x) for x in range(3)] == [1, 2, 1]


def test_dask_killed_worker_loses_no_finished_result(dask_ex, tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    actions = ["slow", "kill", "slow", "slow", "slow", "slow", "slow", "slow"]
    items = items_of(actions, tmp_path)
    out = dask_ex.map(kill_worker_once, items, checkpoint=store)
    assert out == [{"x": x, "v": float(x * x)} for x in range(len(actions))]
    done_before = (tmp_path / "done-before-kill.txt").read_text().split()
    assert len(done_before) >= 2
    # every item whose result the driver had stored before the kill ran exactly once
    index = {f"{digest(it)}.json": x for x, it in enumerate(items)}
    assert [n_calls(tmp_path, index[name]) for name in done_before] == [1] * len(done_before)
    assert n_calls(tmp_path, 1) == 1  # the killed item's first try died before `faulty` ran
    assert (tmp_path / "killed-1").exists()


def test_dask_item_killing_its_worker_every_time_fails_after_one_retry(dask_ex, tmp_path):
    # one item, so that the map ends without waiting for the nannies to restart the workers
    (out,) = dask_ex.map(kill_worker_once, items_of(["kill_always"], tmp_path))
    assert isinstance(out, Failure) and out.kind == "worker_lost"
    assert "Dask worker died" in out.message
