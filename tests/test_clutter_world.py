"""Clutter scenes built in PyBullet: bodies where the spec says, at rest, apart; in the World."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from _params import clutter_scene, world_config

from sim.robot.clutter_world import (
    add_bodies,
    body_labels,
    build_clutter_world,
    reset_clutter_world,
)


@pytest.fixture()
def bare():
    client = pb.connect(pb.DIRECT)
    pb.setGravity(0, 0, -9.81, physicsClientId=client)
    yield client
    pb.disconnect(physicsClientId=client)


def _aabb(client, body):
    lo, hi = pb.getAABB(body, -1, physicsClientId=client)
    for link in range(pb.getNumJoints(body, physicsClientId=client)):
        a, b = pb.getAABB(body, link, physicsClientId=client)
        lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    return np.asarray(lo), np.asarray(hi)


def test_bodies_are_built_where_the_spec_puts_them(bare):
    scene = clutter_scene(0, 4)
    ids = add_bodies(bare, scene.bodies)
    assert set(ids) == {b.name for b in scene.bodies}
    for b in scene.bodies:
        lo, hi = _aabb(bare, ids[b.name])
        assert lo[2] == pytest.approx(b.bottom, abs=2e-3)
        assert hi[2] == pytest.approx(b.top, abs=2e-3)
        centre = 0.5 * (lo + hi)
        np.testing.assert_allclose(centre[:2], b.position[:2], atol=2e-3)
    labels = body_labels(scene, ids)
    assert sorted(labels.values()) == sorted(b.label for b in scene.bodies)


def test_scene_is_at_rest_and_obstacles_clear_of_target_and_stand(bare):
    scene = clutter_scene(0, 31)
    ids = add_bodies(bare, scene.bodies)
    start = {
        n: np.asarray(pb.getBasePositionAndOrientation(i, physicsClientId=bare)[0])
        for n, i in ids.items()
    }
    for _ in range(120):
        pb.stepSimulation(physicsClientId=bare)
    for n, i in ids.items():
        p = np.asarray(pb.getBasePositionAndOrientation(i, physicsClientId=bare)[0])
        np.testing.assert_allclose(p, start[n], atol=1e-3, err_msg=n)
    for o in scene.obstacles:
        for other in ("target", "stand"):
            pts = pb.getClosestPoints(ids[o.name], ids[other], 0.05, physicsClientId=bare)
            assert min((p[8] for p in pts), default=0.05) > 0.005


def test_world_holds_the_scene_and_its_grasp():
    scene = clutter_scene(0, 22)
    world, ids = build_clutter_world(scene, world_config())
    try:
        np.testing.assert_allclose(world.grasp_point(), scene.grasp.point, atol=1e-9)
        assert world.config.approach_yaw == scene.grasp.approach_yaw
        np.testing.assert_allclose(
            world.object_position("target"), scene.target.position, atol=1e-6
        )
        assert world.touching("target", "stand") or world.min_distance("target", "stand") < 1e-3
        for o in scene.obstacles:
            assert world.objects[o.name] == ids[o.name]
            assert world.min_distance("robot", o.name) > 0.0
            assert world.min_distance("target", o.name) > 0.005
        world.step(30)
        np.testing.assert_allclose(
            world.object_position("target"), scene.target.position, atol=2e-3
        )
        # a new scene in the same world replaces the old one
        other = clutter_scene(0, 23)
        ids2 = reset_clutter_world(world, other)
        assert set(ids2) == {b.name for b in other.bodies}
        np.testing.assert_allclose(
            world.object_position("target"), other.target.position, atol=1e-6
        )
        assert world.time == 0.0
    finally:
        world.close()
