"""Fuzzing ingest and ``pipeline check`` with generated corruptions (issue 15).

Over 1,100 cases per run (byte damage, changed payload fields and values, reordered, duplicated
and dropped messages, changed schemas, metadata edits), each written as a file into a folder
beside a good recording. For every case: only :class:`RecordingError` escapes
:func:`read_recording`, whatever passes keeps the reader's promises (ids, columns, order,
finiteness, ranges), the good file is still read by :func:`ingest_paths` and not reported by
:func:`check_recordings`, and the process's peak memory does not grow by more than 200 MB over
the whole run. Reproducible: derandomized, no example database; the recipes that once broke a
reader are in :data:`fuzz_recordings.CORPUS` and run every time.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from fuzz_recordings import CORPUS, apply, byte_recipes, message_recipes, metadata_recipes
from hypothesis import HealthCheck, example, given, settings
from recording_factory import make_trial

from recording import vocabulary as fmt
from recording.check import check_recordings
from recording.errors import RecordingError
from recording.limits import RANGES, id_problem, image_range
from recording.reader import Recording, ingest_paths, read_recording
from recording.writer import write_recording

N_BYTES, N_MESSAGES, N_METADATA = 450, 450, 200
"""Cases per run of each test (1,100 in all)."""


def _settings(n: int):
    return settings(
        max_examples=n,
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=False,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fuzz")
    folder = root / "folder"
    folder.mkdir()
    trial = make_trial("free", duration_s=1.0, seed=5)
    trial.metadata.update(subject="S09", trial=7)
    good = write_recording(folder / "S09_T07_free.mcap", trial)
    return {"root": root, "folder": folder, "good": good, "bad": folder / "S01_T01_case.mcap"}


def _promises(rec: Recording) -> None:
    """What the reader guarantees of every recording it returns."""
    meta = rec.metadata
    assert id_problem("subject", meta["subject"]) is None
    assert id_problem("trial", meta["trial"]) is None
    assert id_problem("trial id", rec.path.stem) is None
    assert meta["condition"] in fmt.CONDITIONS and meta["handedness"] in fmt.HANDEDNESS
    cam = rec.camera_intrinsics
    for topic, frame in rec.frames.items():
        t = frame["log_time_ns"].to_numpy()
        assert t.dtype == np.int64
        if topic == "/sync":
            for dev in fmt.DEVICES:
                assert (np.diff(t[frame["device"].to_numpy() == dev]) >= 0).all()
        else:
            assert (np.diff(t) > 0).all(), topic  # exact duplicates are dropped
        if topic in fmt.FRAME_COLUMNS:
            assert list(frame.columns) == ["log_time_ns", "seq", *fmt.FRAME_COLUMNS[topic]]
            values = frame[list(fmt.FRAME_COLUMNS[topic])].to_numpy(dtype=float)
            present = ~np.isnan(values) | np.array(
                [c.startswith("obstacle") for c in fmt.FRAME_COLUMNS[topic]]
            )
            assert present.all() and not np.isinf(values).any(), topic
        ranges = dict(RANGES.get(topic, {}))
        if topic == "/gaze":
            ranges.update(
                {
                    c: image_range(c[-1], cam["width"], cam["height"])
                    for c in fmt.FRAME_COLUMNS[topic]
                }
            )
        for col, r in ranges.items():
            v = frame[col].to_numpy(dtype=float)
            v = v[~np.isnan(v)]
            assert ((v >= r.lo) & (v <= r.hi)).all(), (topic, col)


CASES: list[tuple] = []
"""Every recipe run in this session (the count is checked at the end)."""


def _exercise(recipe: tuple, w: dict[str, Path]) -> None:
    CASES.append(recipe)
    w["bad"].write_bytes(apply(recipe, str(w["root"])))
    try:
        rec = read_recording(w["bad"])
    except RecordingError as exc:
        assert str(exc).startswith(str(w["bad"]))
    else:
        _promises(rec)
    res = ingest_paths([w["folder"]])
    assert w["good"] in [r.path for r in res.recordings]
    assert len(res.recordings) + len(res.errors) == 2
    report = check_recordings([w["folder"]])
    assert report.n_files == 2 and report.n_bad <= 1
    assert not any(str(w["good"]) in line for line in report.lines)


def _rss_mb() -> float:
    """This process's resident memory now (Linux /proc), MB."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


class _RssSampler(threading.Thread):
    """The largest resident memory seen, sampled every few milliseconds in the background
    (``ru_maxrss`` would hold the peak of every earlier test of the session)."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak = _rss_mb()
        self.running = True

    def run(self) -> None:
        while self.running:
            self.peak = max(self.peak, _rss_mb())
            time.sleep(0.002)


def _with_corpus(test, level: str):
    for _, recipe in CORPUS:
        if (recipe[0] == "bytes") == (level == "bytes"):
            test = example(recipe=recipe)(test)
    return test


@pytest.fixture(scope="module", autouse=True)
def _memory_stays_bounded():
    before = _rss_mb()
    sampler = _RssSampler()
    sampler.start()
    yield
    sampler.running = False
    sampler.join()
    grown = sampler.peak - before
    assert grown < 200, f"the memory grew by {grown:.0f} MB while reading corrupted files"


@pytest.mark.parametrize(
    ("n_examples", "recipes", "corpus"),
    [
        (N_BYTES, byte_recipes, "bytes"),
        (N_MESSAGES, message_recipes, "parts"),
        (N_METADATA, metadata_recipes, None),
    ],
    ids=["byte_damage", "messages", "metadata"],
)
def test_fuzz(work, n_examples, recipes, corpus):
    """Damage of one level (``corpus``: the level of the saved corpus cases to replay first)."""

    @_settings(n_examples)
    @given(recipe=recipes)
    def run(recipe):
        _exercise(recipe, work)

    (run if corpus is None else _with_corpus(run, corpus))()


def test_fuzz_ran_over_1000_distinct_cases():
    """After the three fuzz tests: at least 1,000 generated corruptions, nearly all distinct."""
    if len(CASES) < N_BYTES:  # run alone (-k): nothing to count
        pytest.skip("run with the fuzz tests")
    distinct = {repr(c) for c in CASES}
    print(f"fuzz: {len(CASES)} cases, {len(distinct)} distinct")
    assert len(CASES) >= 1000 and len(distinct) >= 950, (len(CASES), len(distinct))


def test_fuzz_corpus_through_pipeline_check(work, tmp_path):
    """Every corpus recipe as a regression file (generated here), all in one ``pipeline check``:
    exit 1, each file named on its own line or read as good, no traceback."""
    paths = []
    for i, (_, recipe) in enumerate(CORPUS):
        d = tmp_path / f"c{i:02d}"
        d.mkdir()
        p = d / "S01_T01_case.mcap"
        p.write_bytes(apply(recipe, str(work["root"])))
        paths.append(p)
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", "check", *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 1
    assert "Traceback" not in out.stdout + out.stderr
    bad = {line.split(": ", 1)[0] for line in out.stdout.splitlines()}
    assert bad <= {str(p) for p in paths}
    assert len(bad) == len(out.stdout.splitlines())  # one line per bad file
    for (what, _), p in zip(CORPUS, paths, strict=True):
        try:
            read_recording(p)
        except RecordingError:
            assert str(p) in bad, what
