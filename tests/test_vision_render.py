"""Stereo rendering: matrices, projection against segmentation and depth, the iCub's eyes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as pb
import pytest
from _params import clutter_scene, vision_config, world_config

from sim.robot.clutter_world import add_bodies, build_clutter_world
from sim.shapes import Body, Part
from sim.vision.render import (
    eye_poses,
    fixate,
    linearise_depth,
    look_at_rig,
    projection_matrix,
    render_view,
    render_world_stereo,
    view_matrix,
)

RENDER = vision_config().render.with_camera(world_config().camera)
SMALL = replace(RENDER, width=160, height=120, focal_px=128.5)


@pytest.fixture()
def client():
    c = pb.connect(pb.DIRECT)
    yield c
    pb.disconnect(physicsClientId=c)


def test_matrices_match_pybullets_own():
    cfg = RENDER
    fov = np.rad2deg(2 * np.arctan(cfg.height / 2 / cfg.focal_px))
    expected = pb.computeProjectionMatrixFOV(fov, cfg.width / cfg.height, cfg.near, cfg.far)
    np.testing.assert_allclose(projection_matrix(cfg), expected, rtol=1e-6, atol=1e-7)
    (_, r), _ = look_at_rig((0.1, 0.0, 0.9), (0.4, -0.1, 0.6))
    p = np.array([0.1, 0.03, 0.9])
    expected = pb.computeViewMatrix(p.tolist(), (p + r[:, 2]).tolist(), (-r[:, 1]).tolist())
    np.testing.assert_allclose(view_matrix(p, r), expected, atol=1e-6)


def test_linearise_depth_inverts_the_opengl_depth():
    n, f = 0.04, 3.0
    z = np.array([0.05, 0.3, 1.0, 2.9])
    d = (f + n) / (f - n) / 2 - f * n / (f - n) / z + 0.5  # window depth of eye distance z
    np.testing.assert_allclose(linearise_depth(d, n, f), z, rtol=1e-9)
    assert np.isinf(linearise_depth(1.0, n, f))


def test_look_at_rig_is_a_parallel_pair_facing_the_target():
    centre, target = np.array([0.085, 0.0, 0.966]), np.array([0.35, -0.05, 0.7])
    (pl, rl), (pr, rr) = look_at_rig(centre, target, baseline=0.068)
    assert np.linalg.norm(pl - pr) == pytest.approx(0.068)
    np.testing.assert_allclose(rl, rr)
    np.testing.assert_allclose(rl.T @ rl, np.eye(3), atol=1e-12)
    assert np.linalg.det(rl) == pytest.approx(1.0)
    axis = (target - centre) / np.linalg.norm(target - centre)
    np.testing.assert_allclose(rl[:, 2], axis, atol=1e-12)
    assert rl[2, 1] < 0.0  # image rows run downwards
    assert pl[1] > pr[1]  # facing +x, the left eye is on +y


def test_projection_agrees_with_segmentation_and_depth(client):
    box = Body(
        "box",
        "box",
        3,
        (Part("box", (0.45, 0.02, 0.65), (0.06, 0.04, 0.10), 0.4),),
        (0.2, 0.5, 0.8, 1),
    )
    uid = add_bodies(client, (box,))["box"]
    (pos, rot), _ = look_at_rig((0.085, 0.0, 0.966), box.position)
    view = render_view(client, pos, rot, SMALL)
    assert view.rgb.shape == (120, 160, 3) and view.depth.shape == (120, 160)
    i, j = np.nonzero(view.segmentation == uid)
    uv, z = view.project(box.parts[0].box_corners())
    assert j.min() == pytest.approx(uv[:, 0].min(), abs=1.0)
    assert j.max() + 1 == pytest.approx(uv[:, 0].max(), abs=1.0)
    assert i.min() == pytest.approx(uv[:, 1].min(), abs=1.0)
    assert i.max() + 1 == pytest.approx(uv[:, 1].max(), abs=1.0)
    # depth: the box's pixels, at their sample points, back-project onto its faces
    uv_pix = view.pixel_to_image(np.stack([j, i], axis=1))
    pts = view.back_project(uv_pix, view.depth[i, j])
    local = (pts - box.position) @ box.parts[0].rotation()
    half = 0.5 * np.asarray(box.parts[0].size)
    assert np.all(np.abs(local) <= half + 1e-5)
    np.testing.assert_allclose(np.min(half - np.abs(local), axis=1), 0.0, atol=1e-5)
    # (the naive pixel centres miss the surface by up to a pixel's footprint)
    naive = view.back_project(np.stack([j + 0.5, i + 0.5], axis=1), view.depth[i, j])
    off = np.min(half - np.abs((naive - box.position) @ box.parts[0].rotation()), axis=1)
    assert np.max(np.abs(off)) > 5e-4
    np.testing.assert_array_equal(view.image_to_pixel(uv_pix), np.stack([j, i], axis=1))
    assert np.isinf(view.depth[view.segmentation == -1]).all()
    # round trip
    p = np.array([[0.4, 0.0, 0.6], [0.5, 0.05, 0.7]])
    uv, z = view.project(p)
    np.testing.assert_allclose(view.back_project(uv, z), p, atol=1e-12)


def test_the_iCubs_two_eyes_see_the_fixated_target():
    scene = clutter_scene(0, 5)
    world, ids = build_clutter_world(scene, world_config())
    try:
        assert fixate(world, scene.target.position) < 0.5
        pair = render_world_stereo(world, RENDER)
        (pl, rl), (pr, rr) = eye_poses(world)
        np.testing.assert_allclose(pair.left.position, pl)
        np.testing.assert_allclose(pair.right.position, pr)
        np.testing.assert_allclose(pair.left.rotation, rl)
        np.testing.assert_allclose(pair.right.rotation, rr)
        assert pair.baseline == pytest.approx(0.068, abs=0.002)
        # on the right eye's optical axis; in the left eye too (no vergence, ~10 px aside)
        uv, _ = pair.right.project(scene.target.position)
        np.testing.assert_allclose(uv, [160.0, 120.0], atol=0.5)
        uv_l, _ = pair.left.project(scene.target.position)
        assert 20.0 < uv_l[0] - 160.0 < 70.0  # disparity f b / z ~ 47 px at 0.37 m
        for view in (pair.left, pair.right):
            seen = set(np.unique(view.segmentation).tolist())
            assert ids["target"] in seen and ids["stand"] in seen
            assert view.segmentation[120, 160] == ids["target"] or view is pair.left
    finally:
        world.close()
