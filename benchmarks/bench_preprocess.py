"""Preprocess stage speed: trials per second with 1 and 2 workers, and the time of each step.

Writes ``out/bench/preprocess.json`` (list of {"metric", "unit", "ours", "peer", "peer_name",
"ratio"}); the 2-worker figure has the 1-worker figure as its peer. Uses the default cohort,
recorded into a temporary folder.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import config

from pipeline.executors import LocalExecutor, SerialExecutor, stage_map
from preprocessing import PreprocessConfig
from preprocessing import cohort as preprocess
from sim.human import CohortConfig
from stages.record import record_cohort


def main() -> None:
    cfg = config("preprocess", PreprocessConfig)
    with tempfile.TemporaryDirectory() as d:
        with LocalExecutor(2) as ex:
            record_cohort(config("record", CohortConfig), d, stage_map(ex, "record"))
        out = []
        rates = {}
        for n, ex in ((1, SerialExecutor()), (2, LocalExecutor(2))):
            t0 = time.perf_counter()
            results = preprocess.process_paths([d], cfg, stage_map(ex, "preprocess"))
            preprocess.tables(results, cfg)
            dt = time.perf_counter() - t0
            rates[n] = len(results) / dt
            print(f"{n} worker(s): {len(results)} trials in {dt:.2f} s")
            if n == 1:
                steps = pd.DataFrame([r.timings for r in results]).sum()
    out.append(
        {
            "metric": "trials_per_s_1_worker",
            "unit": "trials/s",
            "ours": rates[1],
            "peer": None,
            "peer_name": None,
            "ratio": None,
        }
    )
    out.append(
        {
            "metric": "trials_per_s_2_workers",
            "unit": "trials/s",
            "ours": rates[2],
            "peer": rates[1],
            "peer_name": "1 worker",
            "ratio": rates[2] / rates[1],
        }
    )
    for step, sec in steps.items():
        out.append(
            {
                "metric": f"step_{step}_s_total",
                "unit": "s",
                "ours": float(sec),
                "peer": None,
                "peer_name": None,
                "ratio": None,
            }
        )
    path = Path("out/bench/preprocess.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"2 workers / 1 worker: {rates[2] / rates[1]:.2f}x; steps (s): "
        + ", ".join(f"{k} {v:.2f}" for k, v in steps.items())
    )


if __name__ == "__main__":
    main()
