"""Recording and ingest throughput: recordings written per second, messages ingested per second
(decoded, validated against schemas and ranges, checked, as DataFrames) beside raw ``mcap``
reading of the same files (messages iterated, nothing decoded). Ratio = ours / raw mcap: the
price of validation. The two are timed in turns (best of 5 each), in wall-clock and in CPU time
(the CPU-time row is the steadier one on a shared machine)."""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_of, config, row, write
from mcap.reader import make_reader

from recording.reader import read_recording
from sim.human import CohortConfig
from stages.record import record_cohort

REPEAT = 5


def raw_mcap_read(paths: list[Path]) -> int:
    n = 0
    for p in paths:
        with open(p, "rb") as fh:
            for _ in make_reader(fh).iter_messages(log_time_order=False):
                n += 1
    return n


def ingest(paths: list[Path]) -> int:
    return sum(read_recording(p).n_messages for p in paths)


def best_in_turns(fns: dict[str, Callable[[], object]], clock) -> dict[str, float]:
    """Best time of each function over REPEAT rounds, the functions taking turns."""
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(REPEAT):
        for name, fn in fns.items():
            t0 = clock()
            fn()
            best[name] = min(best[name], clock() - t0)
    return best


def main() -> None:
    cohort = config("record", CohortConfig)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t_record = best_of(lambda: record_cohort(cohort, out), repeat=2)
        paths = sorted(out.glob("*.mcap"))
        n_msgs = raw_mcap_read(paths)
        n_ours = ingest(paths)  # exact duplicates dropped
        fns = {"ours": lambda: ingest(paths), "raw": lambda: raw_mcap_read(paths)}
        wall = best_in_turns(fns, time.perf_counter)
        cpu = best_in_turns(fns, time.process_time)
        mb = sum(p.stat().st_size for p in paths) / 1e6
    peer = "mcap raw iter_messages"
    rows = [
        row("recordings written per second (1 core)", "rec/s", len(paths) / t_record),
        row(
            "messages ingested per second (1 core)",
            "msg/s",
            n_ours / wall["ours"],
            n_msgs / wall["raw"],
            peer,
        ),
        row(
            "messages ingested per CPU second",
            "msg/s",
            n_ours / cpu["ours"],
            n_msgs / cpu["raw"],
            peer,
        ),
        row("cohort size", "MB", mb),
        row("messages per cohort", "msg", float(n_msgs)),
    ]
    write("record_ingest", rows)


if __name__ == "__main__":
    main()
