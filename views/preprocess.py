"""Rerun view of the preprocessing (stage ``preprocess``): ``out/rerun/preprocess.rrd``.

Raw device samples (mapped to the master clock) against the cleaned spline signals of the first
trials, the removed spikes, and the onset and grasp events, on one ``master_time`` timeline.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from artifacts import rerun_file
from preprocessing import TrialResult


def _log_series(stream, root: str, name: str, s: dict) -> None:
    import rerun as rr

    for kind, tk, yk in (("raw", "t_raw", "raw"), ("cleaned", "t_clean", "clean")):
        ok = np.isfinite(s[yk])
        stream.send_columns(
            f"{root}/{name}/{kind}",
            indexes=[rr.TimeColumn("master_time", duration=s[tk][ok])],
            columns=rr.Scalars.columns(scalars=s[yk][ok]),
        )
    if len(s["spikes"]):
        stream.send_columns(
            f"{root}/{name}/spikes",
            indexes=[rr.TimeColumn("master_time", duration=s["spikes"])],
            columns=rr.Scalars.columns(scalars=s["spike_values"]),
        )


def write_preprocess_view(results: Sequence[TrialResult], path: Path | str) -> Path:
    """Raw against cleaned signals of the trials that carry a view."""
    import rerun as rr

    with rerun_file(path, "reach_grasp_preprocess", "preprocess") as stream:
        stream.log(
            "/",
            rr.TextDocument(
                "Preprocessing: raw (device samples mapped to the master clock) against cleaned "
                "(spline) signals"
            ),
            static=True,
        )
        for r in results:
            if r.view is None:
                continue
            root = f"/{r.view['trial_id']}"
            for name, s in r.view["series"].items():
                _log_series(stream, root, name, s)
            for event in ("t_onset", "t_grasp"):
                stream.set_time("master_time", duration=float(r.view[event]))
                stream.log(f"{root}/events", rr.TextLog(event[2:]))
    return Path(path)
