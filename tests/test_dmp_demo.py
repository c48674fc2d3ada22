"""The DMP/ECVD Rerun recording: written atomically, readable, with the expected entities."""

import json

import numpy as np
import pytest

rr = pytest.importorskip("rerun")

from pipeline.cli import main  # noqa: E402
from views.dmp import log_dmp_demo  # noqa: E402


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rerun") / "dmp.rrd"
    return path, log_dmp_demo(path, seed=3)


def _chunks(path):
    return list(rr.chunk.RrdReader(path).stream())


def test_recording_contains_expected_entities(recording):
    path, _ = recording
    assert path.exists() and not list(path.parent.glob(".*tmp*"))
    entities = {c.entity_path for c in _chunks(path)}
    for e in (
        "/world/trajectory/plain",
        "/world/trajectory/detractor",
        "/world/descriptors/target",
        "/world/descriptors/clutter",
        "/world/field",
    ):
        assert e in entities


def test_logged_trajectory_and_field_contents(recording):
    path, _ = recording
    by_entity = {}
    for c in _chunks(path):
        by_entity.setdefault(c.entity_path, []).append(c.to_record_batch())
    strips = by_entity["/world/trajectory/detractor"][0].column("LineStrips3D:strips")
    points = np.asarray(strips[0].as_py()[0])
    assert points.shape == (201, 3)  # 2 s at dt = 0.01
    names = {n for b in by_entity["/world/field"] for n in b.schema.names}
    assert {"Arrows3D:origins", "Arrows3D:vectors"} <= names
    seg = by_entity["/world/descriptors/clutter"][0].column("LineStrips3D:strips")
    assert all(len(s) == 2 for s in seg[0].as_py())  # descriptors as line segments


def test_detractor_increases_clearance_and_reaches_goal(recording):
    _, summary = recording
    assert summary["clearance_detractor_m"] > summary["clearance_plain_m"] + 0.005
    assert summary["goal_error_m"] < 1e-3


def test_same_seed_same_scene(tmp_path):
    a = log_dmp_demo(tmp_path / "a.rrd", seed=5)
    metrics = tmp_path / "m.json"
    assert (
        main(["dmp", "--out", str(tmp_path / "b.rrd"), "--seed", "5", "--metrics", str(metrics)])
        == 0
    )
    assert json.loads(metrics.read_text()) == pytest.approx(a)
    assert a == log_dmp_demo(tmp_path / "c.rrd", seed=5)
