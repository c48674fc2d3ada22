"""Recording and ingest throughput: recordings written per second, messages ingested per second
(decoded, schema-validated, checked, as DataFrames) beside raw ``mcap`` reading of the same files
(messages iterated, nothing decoded). Ratio = ours / raw mcap: the price of validation."""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import best_of, config, row, write
from mcap.reader import make_reader

from recording.reader import ingest_paths, read_recording
from sim.human import CohortConfig
from stages.record import record_cohort


def raw_mcap_read(paths: list[Path]) -> int:
    n = 0
    for p in paths:
        with open(p, "rb") as fh:
            for _ in make_reader(fh).iter_messages(log_time_order=False):
                n += 1
    return n


def main() -> None:
    cohort = config("record", CohortConfig)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t_record = best_of(lambda: record_cohort(cohort, out), repeat=2)
        paths = sorted(out.glob("*.mcap"))
        n_msgs = raw_mcap_read(paths)
        t_raw = best_of(lambda: raw_mcap_read(paths))
        t_ours = best_of(lambda: [read_recording(p) for p in paths])
        n_ours = sum(r.n_messages for r in ingest_paths(paths).recordings)
        mb = sum(p.stat().st_size for p in paths) / 1e6
    rows = [
        row("recordings written per second (1 core)", "rec/s", len(paths) / t_record),
        row(
            "messages ingested per second (1 core)",
            "msg/s",
            n_ours / t_ours,
            n_msgs / t_raw,
            "mcap raw iter_messages",
        ),
        row("cohort size", "MB", mb),
        row("messages per cohort", "msg", float(n_msgs)),
    ]
    write("record_ingest", rows)


if __name__ == "__main__":
    main()
