"""ECVDs from rendered stereo against the geometric oracle; labels, occlusion, stereo, noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as pb
import pytest
from _params import clutter_scene, vision_config, world_config

from models.ecvd import ECVDs
from sim.robot.clutter_scene import TARGET_LABEL
from sim.robot.clutter_world import add_bodies, body_labels
from sim.shapes import Body, Part
from sim.vision.ecvd import (
    add_vision_noise,
    extract_ecvds,
    object_model_descriptors,
    triangulate,
    with_object_model,
)
from sim.vision.evaluation import error_table
from sim.vision.oracle import body_edges, coverage, scene_edges
from sim.vision.render import View, look_at_rig, render_stereo_poses

#: the iCub's eye centre at the home gaze (world, m)
HEAD = (0.085, 0.0, 0.966)
NOISY = vision_config().ecvd
CLEAN = NOISY.noiseless()
RENDER = vision_config().render.with_camera(world_config().camera)


def _render(bodies, target, config=None):
    client = pb.connect(pb.DIRECT)
    try:
        ids = add_bodies(client, tuple(bodies))
        pair = render_stereo_poses(client, look_at_rig(HEAD, target), config or RENDER)
    finally:
        pb.disconnect(physicsClientId=client)
    return pair, ids


@pytest.fixture(scope="module")
def rendered():
    scene = clutter_scene(0, 12)
    pair, ids = _render(scene.bodies, scene.target.position)
    labels = body_labels(scene, ids)
    clean = extract_ecvds(pair, labels, CLEAN)
    noisy = extract_ecvds(pair, labels, NOISY, np.random.default_rng(0))
    return scene, pair, labels, clean, noisy


def _medians(table, mask=None):
    m = np.ones(len(table["kind"]), bool) if mask is None else mask
    return (
        1e3 * np.median(table["position_error"][m]),
        np.rad2deg(np.median(table["direction_error"][m])),
    )


def test_noiseless_descriptors_lie_on_the_oracles_edges(rendered):
    scene, pair, _, clean, _ = rendered
    table = error_table(clean, scene.bodies, pair.centre)
    assert len(clean) > 80
    pos_mm, dir_deg = _medians(table)
    assert pos_mm < 2.0 and dir_deg < 6.0
    target = table["kind"] == "target"
    assert target.sum() >= 15
    pos_mm, dir_deg = _medians(table, target)
    assert pos_mm < 2.5 and dir_deg < 10.0


def test_noisy_descriptors_stay_within_the_stated_error(rendered):
    scene, pair, _, clean, noisy = rendered
    table = error_table(noisy, scene.bodies, pair.centre)
    pos_mm, dir_deg = _medians(table)
    assert pos_mm < 4.0 and dir_deg < 11.0
    pos_mm, dir_deg = _medians(table, table["kind"] == "target")
    assert pos_mm < 4.5 and dir_deg < 14.0
    # the noise is there: worse than without, and the dropout thins the descriptors
    assert _medians(table)[0] > _medians(error_table(clean, scene.bodies, pair.centre))[0]
    assert 0.6 * len(clean) < len(noisy) < 0.95 * len(clean)


def test_labels_are_the_bodies_the_descriptors_lie_on(rendered):
    scene, pair, _, clean, _ = rendered
    assert set(np.unique(clean.labels)) <= {b.label for b in scene.bodies}
    assert TARGET_LABEL in clean.labels and np.any(clean.labels != TARGET_LABEL)
    oracle = scene_edges(scene.bodies, 0.001, pair.centre)
    # nearest oracle edge over all bodies, whatever its label
    from scipy.spatial import cKDTree

    _, k = cKDTree(oracle.positions).query(clean.positions)
    assert np.mean(oracle.labels[k] == clean.labels) > 0.9
    target = clean.select(TARGET_LABEL)
    clutter = clean.select(TARGET_LABEL, keep=False)
    t_oracle = oracle.select(TARGET_LABEL)
    d_target, _ = cKDTree(t_oracle.positions).query(target.positions)
    d_clutter, _ = cKDTree(t_oracle.positions).query(clutter.positions)
    assert np.percentile(d_target, 90) < 0.006
    assert np.mean(d_clutter < 0.004) < 0.05


def _occlusion_scene(occluded: bool):
    table = Body(
        "table",
        "table",
        2,
        (Part("box", (0.33, -0.05, 0.56), (0.4, 0.7, 0.04)),),
        (0.6, 0.45, 0.3, 1),
    )
    target = Body(
        "target",
        "target",
        0,
        (Part("cylinder", (0.36, -0.05, 0.67), (0.02, 0.02, 0.18)),),
        (0.8, 0.1, 0.1, 1),
    )
    bodies = [table, target]
    if occluded:  # a wall between the eyes and the target's foot: it hides the target below
        # 0.644 m (the sight lines from the eyes at 0.966 m pass its top, 0.75 m, at x = 0.27)
        wall = Part("box", (0.27, -0.035, 0.665), (0.02, 0.12, 0.17))
        bodies.append(Body("wall", "box", 3, (wall,), (0.2, 0.6, 0.3, 1)))
    return bodies, target


def test_occluded_edges_give_no_descriptors():
    counts = {}
    for occluded in (False, True):
        bodies, target = _occlusion_scene(occluded)
        pair, ids = _render(bodies, target.position)
        labels = {ids[b.name]: b.label for b in bodies}
        d = extract_ecvds(pair, labels, CLEAN).select(TARGET_LABEL)
        low = d.positions[:, 2] < 0.63  # the part the wall hides from both eyes
        counts[occluded] = (len(d), int(low.sum()))
        # every target descriptor is visible in the reference eye: nothing nearer on its ray
        ref = pair.left
        uv, z = ref.project(d.positions)
        j, i = ref.image_to_pixel(uv).T
        assert np.all(ref.depth[i, j] > z - 0.01)
    assert counts[False][1] >= 4  # the lower part is seen without the wall
    assert counts[True][1] == 0
    assert counts[True][0] < counts[False][0]


def test_edges_seen_by_one_eye_only_are_dropped():
    scene = clutter_scene(0, 12)
    others = tuple(b for b in scene.bodies if b.name != "target")
    # the target created last, so the other bodies get the same ids in both clients
    pair, ids = _render((*others, scene.target), scene.target.position)
    pair_without, ids_without = _render(others, scene.target.position)
    assert all(ids[n] == i for n, i in ids_without.items())
    labels = body_labels(scene, ids)
    both = extract_ecvds(pair, labels, CLEAN)
    one = extract_ecvds(replace(pair, right=pair_without.right), labels, CLEAN)
    assert len(both.select(TARGET_LABEL)) >= 15
    assert len(one.select(TARGET_LABEL)) <= 2
    clutter_both = len(both.select(TARGET_LABEL, keep=False))
    assert len(one.select(TARGET_LABEL, keep=False)) > 0.5 * clutter_both


def test_same_seed_same_descriptors(rendered):
    _, pair, labels, _, noisy = rendered
    again = extract_ecvds(pair, labels, NOISY, np.random.default_rng(0))
    np.testing.assert_array_equal(again.positions, noisy.positions)
    other = extract_ecvds(pair, labels, NOISY, np.random.default_rng(1))
    assert len(other) != len(noisy) or not np.array_equal(other.positions, noisy.positions)
    with pytest.raises(ValueError, match="Generator"):
        extract_ecvds(pair, labels, NOISY)


def _flat_view(z: float) -> View:
    """A camera at the origin with the world's axes (only its pose and focal length matter)."""
    h, w = 240, 320
    return View(
        np.zeros((h, w, 3), np.uint8),
        np.full((h, w), z),
        np.zeros((h, w), np.int64),
        np.zeros(3),
        np.eye(3),
        257.0,
    )


def test_vision_noise_has_the_configured_statistics():
    rng = np.random.default_rng(5)
    n, z, b = 20000, 0.5, 0.068
    e = rng.normal(size=(n, 3))
    d = ECVDs(np.tile([0.0, 0.0, z], (n, 1)), e, np.zeros(n, int))
    cfg = replace(
        NOISY,
        pixel_noise_px=0.5,
        disparity_noise_px=0.3,
        direction_noise=np.deg2rad(5),
        dropout=0.0,
    )
    noisy = add_vision_noise(d, _flat_view(z), b, cfg, rng)
    assert len(noisy) == n
    dv = noisy.positions - [0.0, 0.0, z]
    np.testing.assert_allclose(dv[:, :2].std(axis=0), z * 0.5 / 257.0, rtol=0.05)
    assert dv[:, 2].std() == pytest.approx(z**2 * 0.3 / (257.0 * b), rel=0.05)
    ang = np.arccos(np.clip(np.abs(np.sum(noisy.directions * d.directions, axis=1)), 0.0, 1.0))
    assert np.median(ang) == pytest.approx(0.674 * np.deg2rad(5), rel=0.05)  # median of |N(0, s)|
    # dropout keeps each descriptor with probability 1 - dropout
    thinned = add_vision_noise(d, _flat_view(z), b, replace(cfg, dropout=0.25), rng)
    assert len(thinned) / n == pytest.approx(0.75, abs=0.015)


def test_triangulation_recovers_a_point():
    p = np.array([[0.3, -0.1, 0.6], [0.5, 0.2, 0.7]])
    c1, c2 = np.array([[0.0, 0.034, 1.0]] * 2), np.array([[0.0, -0.034, 1.0]] * 2)
    d1 = (p - c1) / np.linalg.norm(p - c1, axis=1, keepdims=True)
    d2 = (p - c2) / np.linalg.norm(p - c2, axis=1, keepdims=True)
    x, gap = triangulate(c1, d1, c2, d2)
    np.testing.assert_allclose(x, p, atol=1e-12)
    np.testing.assert_allclose(gap, 0.0, atol=1e-12)


def test_object_model_is_the_targets_edges_at_the_estimated_pose(rendered):
    scene, pair, _, clean, _ = rendered
    ref = pair.left
    model = object_model_descriptors(scene.target, ref, pair.baseline, CLEAN)
    exact = body_edges(scene.target, CLEAN.model_spacing, viewpoint=ref.position)
    np.testing.assert_allclose(model.positions, exact.positions)
    swapped = with_object_model(clean, model, TARGET_LABEL)
    assert len(swapped.select(TARGET_LABEL)) == len(model)
    assert len(swapped.select(TARGET_LABEL, keep=False)) == len(
        clean.select(TARGET_LABEL, keep=False)
    )
    # the model holds the target's hidden edges too: better coverage than what is seen
    oracle = body_edges(scene.target, 0.001, viewpoint=pair.centre)
    assert (
        coverage(model, oracle, 0.006) > coverage(clean.select(TARGET_LABEL), oracle, 0.006) + 0.2
    )
    # a pose estimate off by ~pose_position_noise moves the whole model rigidly
    cfg = replace(CLEAN, pose_position_noise=0.004, pose_yaw_noise=0.0)
    shifts = [
        (
            object_model_descriptors(
                scene.target, ref, pair.baseline, cfg, np.random.default_rng(s)
            ).positions
            - exact.positions
        )
        for s in range(40)
    ]
    spread = np.array([sh.mean(axis=0) for sh in shifts])
    np.testing.assert_allclose([np.ptp(sh, axis=0).max() for sh in shifts], 0.0, atol=1e-12)
    assert spread.std() == pytest.approx(0.004, rel=0.3)


def test_config_validation():
    with pytest.raises(ValueError, match="reference_eye"):
        replace(NOISY, reference_eye="middle")
    with pytest.raises(ValueError, match="dropout"):
        replace(NOISY, dropout=1.0)
    with pytest.raises(ValueError, match="noise"):
        replace(NOISY, direction_noise=-0.1)
