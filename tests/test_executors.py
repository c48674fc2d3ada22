"""Executors: input order, parallel == serial, and every fault becoming a failure of its item.

The item functions live at module level so that worker processes can load them; the Dask and
checkpoint tests import them from here. An item is ``(action, x, folder)``: ``folder`` collects
one file per call (to count how often an item ran) and the markers of faults that happen once.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import pickle
import signal
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from pipeline.executors import (
    CheckpointStore,
    Failure,
    FaultPolicy,
    ItemsFailed,
    LocalExecutor,
    SerialExecutor,
    make_executor,
    non_finite,
    stage_map,
)

if os.environ.get("EXECUTORS_TEST_SLOW_IMPORT"):  # set only for the children of one test
    time.sleep(1.5)


# ----------------------------------------------------------------------------- item functions
def seeded(x: int) -> dict:
    """A deterministic, seeded result with arrays and floats."""
    rng = np.random.default_rng(x)
    return {"x": x, "draws": rng.normal(size=4).tolist(), "a": rng.normal(size=(2, 3))}


def faulty(item: tuple[str, int, str], scale: float = 1.0) -> dict:
    """Do ``action`` for item ``x``; every call leaves a file in ``folder/calls``."""
    action, x, folder = item
    calls = Path(folder) / "calls"
    calls.mkdir(parents=True, exist_ok=True)
    (calls / f"{x}-{uuid.uuid4().hex}").touch()
    once = Path(folder) / f"done-once-{x}"
    first = not once.exists()
    once.touch()
    if action == "raise" or (action == "raise_once" and first):
        raise ValueError(f"bad item {x}")
    if action == "hang":
        time.sleep(120)
    if action == "exit" or (action == "exit_once" and first):
        os._exit(3)
    if action == "sigkill" or (action == "sigkill_unless_allowed" and not allowed(folder)):
        os.kill(os.getpid(), signal.SIGKILL)
    if action == "nan":
        return {"x": x, "v": float("nan")}
    if action == "slow":
        time.sleep(0.3)
    return {"x": x, "v": scale * x * x}


def allowed(folder: str | Path) -> bool:
    """Whether ``sigkill_unless_allowed`` items may run (after :func:`allow`)."""
    return (Path(folder) / "allowed").exists()


def allow(folder: str | Path) -> None:
    (Path(folder) / "allowed").touch()


def n_calls(folder: Path, x: int) -> int:
    """How many times item ``x`` ran."""
    return len(list((Path(folder) / "calls").glob(f"{x}-*")))


def same_bytes(a: list, b: list) -> bool:
    """Equal lists, item by item down to the pickled bytes (arrays included)."""
    return len(a) == len(b) and all(
        pickle.dumps(x) == pickle.dumps(y) for x, y in zip(a, b, strict=False)
    )


def items_of(actions: list[str], folder: Path) -> list[tuple[str, int, str]]:
    return [(a, i, str(folder)) for i, a in enumerate(actions)]


EXECUTORS = {"serial": SerialExecutor, "local": lambda: LocalExecutor(2)}


# ---------------------------------------------------------------------------------- behaviour
def test_local_equals_serial_byte_for_byte():
    items = list(range(9))
    serial = SerialExecutor().map(seeded, items)
    local = LocalExecutor(2).map(seeded, items)
    assert same_bytes(local, serial)
    assert [r["x"] for r in local] == items


def test_outcomes_come_back_in_input_order(tmp_path):
    # the first item finishes last
    items = items_of(["slow"] + ["ok"] * 5, tmp_path)
    out = LocalExecutor(2).map(faulty, items)
    assert [r["x"] for r in out] == list(range(6))


@pytest.mark.parametrize("kind", sorted(EXECUTORS))
def test_raising_item_is_an_error_and_the_others_finish(kind, tmp_path):
    items = items_of(["ok", "raise", "ok", "ok"], tmp_path)
    out = EXECUTORS[kind]().map(faulty, items, keys=lambda it: f"trial-{it[1]}")
    failure = out[1]
    assert isinstance(failure, Failure)
    assert (failure.key, failure.kind) == ("trial-1", "error")
    assert failure.message == "ValueError: bad item 1"
    assert "in faulty" in failure.traceback
    assert [out[i]["v"] for i in (0, 2, 3)] == [0.0, 4.0, 9.0]


def test_hung_item_is_killed_at_the_limit_and_the_pool_goes_on(tmp_path):
    items = items_of(["ok", "hang", "ok", "ok", "ok", "ok"], tmp_path)
    out = LocalExecutor(2).map(faulty, items, policy=FaultPolicy(timeout_s=0.5))
    assert isinstance(out[1], Failure) and out[1].kind == "timeout"
    assert "wall-clock limit" in out[1].message
    assert [r["x"] for i, r in enumerate(out) if i != 1] == [0, 2, 3, 4, 5]
    assert n_calls(tmp_path, 1) == 1  # a hang is not retried


def test_limit_does_not_count_loading_the_function(tmp_path, monkeypatch):
    # spawned children import this module to load `faulty`, which here takes 1.5 s
    monkeypatch.setenv("EXECUTORS_TEST_SLOW_IMPORT", "1")
    items = items_of(["ok", "ok"], tmp_path)
    out = LocalExecutor(2, "spawn").map(faulty, items, policy=FaultPolicy(timeout_s=0.5))
    assert out == [{"x": 0, "v": 0.0}, {"x": 1, "v": 1.0}]


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="needs SIGALRM")
def test_serial_limit_interrupts_a_hung_item(tmp_path):
    items = items_of(["hang", "ok"], tmp_path)
    out = SerialExecutor().map(faulty, items, policy=FaultPolicy(timeout_s=0.3))
    assert isinstance(out[0], Failure) and out[0].kind == "timeout"
    assert out[1]["x"] == 1


def test_serial_limit_is_off_outside_the_main_thread(tmp_path):
    # SIGALRM only works in the main thread: elsewhere the item runs unlimited
    out: list = []
    items = items_of(["slow"], tmp_path)
    policy = FaultPolicy(timeout_s=0.05)
    t = threading.Thread(
        target=lambda: out.extend(SerialExecutor().map(faulty, items, policy=policy))
    )
    t.start()
    t.join()
    assert out == [{"x": 0, "v": 0.0}]


def test_worker_that_dies_once_is_retried(tmp_path):
    items = items_of(["ok", "exit_once", "ok"], tmp_path)
    out = LocalExecutor(2).map(faulty, items)
    assert [r["x"] for r in out] == [0, 1, 2]
    assert n_calls(tmp_path, 1) == 2


@pytest.mark.parametrize(("action", "cause"), [("sigkill", "SIGKILL"), ("exit", "exit code 3")])
def test_worker_that_always_dies_fails_after_one_retry(action, cause, tmp_path):
    items = items_of(["ok", action, "ok", "ok"], tmp_path)
    out = LocalExecutor(2).map(faulty, items)
    failure = out[1]
    assert isinstance(failure, Failure) and failure.kind == "worker_lost"
    assert failure.attempts == 2
    assert cause in failure.message
    assert n_calls(tmp_path, 1) == 2
    assert [out[i]["x"] for i in (0, 2, 3)] == [0, 2, 3]


def test_no_retry_when_retries_is_zero(tmp_path):
    items = items_of(["exit_once"], tmp_path)
    (out,) = LocalExecutor(1).map(faulty, items, policy=FaultPolicy(retries=0))
    assert isinstance(out, Failure) and (out.kind, out.attempts) == ("worker_lost", 1)


def test_errors_are_not_retried(tmp_path):
    items = items_of(["raise_once"], tmp_path)
    (out,) = LocalExecutor(1).map(faulty, items, policy=FaultPolicy(retries=3))
    assert isinstance(out, Failure) and out.kind == "error"
    assert n_calls(tmp_path, 0) == 1


@pytest.mark.parametrize("kind", sorted(EXECUTORS))
def test_check_hook_turns_non_finite_results_into_failures(kind, tmp_path):
    items = items_of(["ok", "nan", "ok"], tmp_path)
    out = EXECUTORS[kind]().map(faulty, items, policy=FaultPolicy(check=non_finite))
    assert isinstance(out[1], Failure) and out[1].kind == "non_finite"
    assert "result['v'] = nan" in out[1].message
    assert [out[0]["x"], out[2]["x"]] == [0, 2]


def test_without_a_check_non_finite_results_pass(tmp_path):
    (out,) = SerialExecutor().map(faulty, items_of(["nan"], tmp_path))
    assert np.isnan(out["v"])


def test_a_check_that_raises_is_an_error(tmp_path):
    def check(value):
        raise RuntimeError("check broke")

    (out,) = SerialExecutor().map(
        faulty, items_of(["ok"], tmp_path), policy=FaultPolicy(check=check)
    )
    assert isinstance(out, Failure) and out.kind == "error" and "check broke" in out.message


def test_faults_give_the_same_failure_kinds_serial_and_local(tmp_path):
    actions = ["ok", "raise", "nan", "ok"]
    policy = FaultPolicy(check=non_finite)
    a = SerialExecutor().map(faulty, items_of(actions, tmp_path / "a"), policy=policy)
    b = LocalExecutor(2).map(faulty, items_of(actions, tmp_path / "b"), policy=policy)
    kinds = [[o.kind if isinstance(o, Failure) else o["v"] for o in out] for out in (a, b)]
    assert kinds[0] == kinds[1] == [0.0, "error", "non_finite", 9.0]


@pytest.mark.parametrize("kind", sorted(EXECUTORS))
def test_progress_is_quiet_when_stderr_is_not_a_terminal(kind, capfd):
    EXECUTORS[kind]().map(seeded, list(range(5)), "quiet")
    assert capfd.readouterr().err == ""


def _interrupt_at_x2(value: dict) -> None:
    if value["x"] == 2:
        raise KeyboardInterrupt


def test_interrupt_stops_the_workers_and_keeps_finished_items(tmp_path):
    store = CheckpointStore(tmp_path / "ckpt")
    items = items_of(["ok", "ok", "ok", "slow", "slow", "slow"], tmp_path)
    with pytest.raises(KeyboardInterrupt):
        LocalExecutor(1).map(
            faulty, items, checkpoint=store, policy=FaultPolicy(check=_interrupt_at_x2)
        )
    assert multiprocessing.active_children() == []
    out = LocalExecutor(2).map(faulty, items, checkpoint=store)
    assert [r["x"] for r in out] == list(range(6))
    assert [n_calls(tmp_path, x) for x in range(3)] == [1, 1, 2]  # 2 was never stored


def test_local_sends_closures_and_partials():
    offset = 10
    out = LocalExecutor(2).map(lambda x: x + offset, [1, 2, 3])
    assert out == [11, 12, 13]
    out = LocalExecutor(2).map(functools.partial(pow, 2), [1, 2, 3])
    assert out == [2, 4, 8]


def test_unsendable_function_names_the_remedy():
    fn = functools.partial(faulty, scale=threading.Lock())
    with pytest.raises(TypeError, match="module level"):
        LocalExecutor(2).map(fn, [("ok", 0, "")])


def test_keys_must_match_the_items():
    with pytest.raises(ValueError, match="2 keys for 3 items"):
        SerialExecutor().map(seeded, [1, 2, 3], keys=["a", "b"])


def test_empty_input_gives_empty_output():
    assert LocalExecutor(2).map(seeded, []) == []


# ---------------------------------------------------------------------------------- stage_map
def _failed_row(item, failure):
    return {"x": item[1], "v": None, "failed": failure.kind, "cause": failure.message}


def test_stage_map_turns_failures_into_the_stages_rows(tmp_path):
    map_fn = stage_map(LocalExecutor(2), "validate", policy=FaultPolicy(timeout_s=2))
    rows = map_fn(faulty, items_of(["ok", "raise", "ok"], tmp_path), on_failure=_failed_row)
    assert rows[1] == {"x": 1, "v": None, "failed": "error", "cause": "ValueError: bad item 1"}
    assert [rows[0]["v"], rows[2]["v"]] == [0.0, 4.0]


def test_stage_map_without_on_failure_raises_after_every_item_ran(tmp_path):
    map_fn = stage_map(SerialExecutor(), "record")
    items = items_of(["raise", "ok", "ok"], tmp_path)
    with pytest.raises(ItemsFailed, match=r"record: 1 of 3 items failed") as info:
        map_fn(faulty, items, keys=lambda it: f"trial-{it[1]}")
    assert [f.key for f in info.value.failures] == ["trial-0"]
    assert "trial-0: error: ValueError: bad item 0" in str(info.value)
    assert [n_calls(tmp_path, i) for i in range(3)] == [1, 1, 1]


def test_stage_map_keeps_the_old_map_fn_shape():
    out = stage_map(LocalExecutor(2), "x")(seeded, [3, 4])
    assert same_bytes(out, SerialExecutor().map(seeded, [3, 4]))


# ------------------------------------------------------------------------------ make_executor
def test_make_executor_by_name():
    assert isinstance(make_executor("serial"), SerialExecutor)
    local = make_executor("local", 3)
    assert isinstance(local, LocalExecutor) and local.n_workers == 3
    with pytest.raises(ValueError, match="choose serial, local or dask"):
        make_executor("threads")


def test_policy_rejects_bad_limits():
    with pytest.raises(ValueError, match="timeout_s"):
        FaultPolicy(timeout_s=0)
    with pytest.raises(ValueError, match="retries"):
        FaultPolicy(retries=-1)


# --------------------------------------------------------------------------------- non_finite
@dataclass
class _Point:
    xy: np.ndarray


def test_non_finite_finds_the_first_bad_number_in_nested_results():
    value = {"ok": [1.0, 2], "p": _Point(np.array([[0.0, 1.0], [np.inf, np.nan]]))}
    assert non_finite(value) == "non-finite value at result['p'].xy[1, 0] = inf (2 of 4 non-finite)"
    assert non_finite((1, [2.0, float("-inf")])) == "non-finite value at result[1][1] = -inf"
    assert non_finite(np.float32("nan")) == "non-finite value at result = nan"


def test_non_finite_passes_finite_and_non_numeric_results():
    value = {"a": np.arange(5), "b": np.ones(3), "c": "nan", "d": None, "e": True, "f": Path("x")}
    assert non_finite(value) is None
