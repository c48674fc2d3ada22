"""The geometric oracle: edges of boxes and cylinders, silhouettes, errors and coverage."""

from __future__ import annotations

import numpy as np
import pytest

from models.ecvd import ECVDs
from sim.shapes import Body, Part, bottle_parts
from sim.vision.evaluation import error_table, summarise
from sim.vision.oracle import body_edges, coverage, nearest_errors, part_edges, scene_edges


def test_box_edges_lie_on_two_faces_and_run_along_the_axes():
    box = Part("box", (0.3, -0.1, 0.65), (0.06, 0.04, 0.10), yaw=0.7)
    pos, e = part_edges(box, 0.002)
    local = (pos - np.asarray(box.centre)) @ box.rotation()
    on_face = np.isclose(np.abs(local), 0.5 * np.asarray(box.size), atol=1e-12)
    assert np.all(on_face.sum(axis=1) >= 2)
    local_e = e @ box.rotation()
    assert np.all(np.sum(np.abs(local_e) > 1e-12, axis=1) == 1)  # along one box axis
    # 12 edges: total length 4 (a + b + c)
    assert len(pos) == pytest.approx(4 * (0.06 + 0.04 + 0.10) / 0.002 + 12, abs=12)


def test_cylinder_rims_and_silhouettes_from_a_viewpoint():
    c = np.array([0.35, -0.05, 0.70])
    cyl = Part("cylinder", tuple(c), (0.02, 0.02, 0.18))
    eye = np.array([0.085, 0.0, 0.966])
    pos, e = part_edges(cyl, 0.001, viewpoint=eye)
    r = np.hypot(*(pos[:, :2] - c[:2]).T)
    np.testing.assert_allclose(r, 0.02, atol=1e-12)
    vertical = np.abs(e[:, 2]) > 0
    rim = ~vertical
    assert set(np.round(pos[rim, 2], 6)) == {round(0.70 - 0.09, 6), round(0.70 + 0.09, 6)}
    # silhouette generators: the horizontal ray from the eye grazes the circle there
    radial = pos[vertical, :2] - c[:2]
    ray = pos[vertical, :2] - eye[:2]
    np.testing.assert_allclose(np.sum(radial * ray, axis=1), 0.0, atol=1e-12)
    assert len(np.unique(np.round(pos[vertical, :2], 9), axis=0)) == 2
    # no viewpoint: rims only
    _, e2 = part_edges(cyl, 0.001)
    assert np.all(e2[:, 2] == 0.0)


def test_body_edges_carry_the_label_and_normalised_directions():
    parts = bottle_parts((0.3, 0.1, 0.58), 0.03, 0.14, 0.012, 0.08)
    bottle = Body("b", "bottle", 5, parts, (1, 1, 1, 1))
    d = body_edges(bottle, 0.005, viewpoint=(0.0, 0.0, 1.0))
    assert set(d.labels) == {5}
    np.testing.assert_allclose(np.linalg.norm(d.directions, axis=1), 1.0)
    assert np.any(np.isclose(np.hypot(*(d.positions[:, :2] - [0.3, 0.1]).T), 0.012))


def test_nearest_errors_and_coverage():
    box = Body("x", "box", 1, (Part("box", (0, 0, 0.5), (0.1, 0.1, 0.1)),), (1, 1, 1, 1))
    cyl = Body("y", "glass", 2, (Part("cylinder", (0.3, 0, 0.5), (0.03, 0.03, 0.1)),), (1, 1, 1, 1))
    oracle = scene_edges([box, cyl], 0.001)
    pos, ang = nearest_errors(oracle, oracle)
    assert np.all(pos == 0.0)
    assert np.mean(ang < 1e-7) > 0.97  # box corners are shared by three edges
    assert coverage(oracle, oracle, 1e-6) == 1.0
    # 2 mm off the edges, normal to them (outwards from the box centre, across the edge)
    sub = oracle.select(1)
    out = sub.positions - np.asarray(box.position)
    out -= sub.directions * np.sum(out * sub.directions, axis=1, keepdims=True)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    shifted = ECVDs(sub.positions + 0.002 * out, sub.directions, sub.labels)
    pos, _ = nearest_errors(shifted, oracle)
    np.testing.assert_allclose(np.median(pos), 0.002, atol=2e-4)
    # directions turned by 10 degrees about the offset direction
    t = np.deg2rad(10.0)
    turned = ECVDs(
        sub.positions,
        np.cos(t) * sub.directions + np.sin(t) * np.cross(out, sub.directions),
        sub.labels,
    )
    _, ang = nearest_errors(turned, oracle)
    np.testing.assert_allclose(np.median(np.rad2deg(ang)), 10.0, atol=0.5)
    # a label the oracle lacks
    pos, ang = nearest_errors(ECVDs([[0, 0, 0]], [[1, 0, 0]], [9]), oracle)
    assert np.isinf(pos[0]) and np.isnan(ang[0])
    # descriptors of one body only: coverage is that body's share of the edges
    share = np.mean(oracle.labels == 1)
    assert coverage(oracle.select(1), oracle, 1e-6) == pytest.approx(share)
    assert 0.0 < share < 1.0


def test_error_table_and_summary_by_kind_and_edge_type():
    box = Body("x", "box", 1, (Part("box", (0, 0, 0.5), (0.1, 0.1, 0.1)),), (1, 1, 1, 1))
    cyl = Body(
        "t", "target", 0, (Part("cylinder", (0.3, 0, 0.5), (0.03, 0.03, 0.1)),), (1, 1, 1, 1)
    )
    eye = (0.0, -0.5, 0.9)
    d = scene_edges([box, cyl], 0.01, eye)
    table = error_table(d, [box, cyl], eye)
    assert set(table["kind"]) == {"box", "target"}
    assert set(table["edge_type"]) == {"box", "vertical", "rim"}
    summary = summarise([table], by="kind")
    assert summary["all"]["n"] == len(d)
    assert summary["target"]["median_position_mm"] < 1.0
    by_type = summarise([table], by="edge_type")
    assert by_type["vertical"]["n"] > 0 and by_type["rim"]["n"] > 0
