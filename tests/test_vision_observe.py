"""A clutter scene seen by the iCub in its World: fixate, render, extract, target model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _params import clutter_scene, vision_config, world_config

from sim.robot.clutter_scene import TARGET_LABEL
from sim.robot.clutter_world import build_clutter_world
from sim.vision.evaluation import error_table
from sim.vision.observe import observe_scene


@pytest.fixture(scope="module")
def world_scene():
    scene = clutter_scene(0, 9)
    world, ids = build_clutter_world(scene, world_config())
    yield world, scene, ids
    world.close()


def test_observed_descriptors_of_the_scene_in_the_world(world_scene):
    world, scene, ids = world_scene
    d, pair = observe_scene(
        world, scene, ids, vision_config(target_from_model=False), np.random.default_rng(0)
    )
    # the gaze went to the target: the right eye's optical axis passes through it
    assert np.linalg.norm(world.eye_retinal_error(scene.target.position)) < 0.5
    assert pair.baseline == pytest.approx(0.068, abs=0.002)
    assert len(d.select(TARGET_LABEL)) >= 10
    assert set(np.unique(d.labels)) <= {b.label for b in scene.bodies}
    table = error_table(d, scene.bodies, pair.centre)
    assert 1e3 * np.median(table["position_error"]) < 4.0
    assert np.rad2deg(np.median(table["direction_error"])) < 11.0


def test_with_the_robot_rendered_and_the_target_from_its_model(world_scene):
    world, scene, ids = world_scene
    clean = vision_config().ecvd.noiseless()
    cfg = replace(vision_config(), include_robot=True, target_from_model=False, ecvd=clean)
    seen, _ = observe_scene(world, scene, ids, cfg)
    alone, _ = observe_scene(
        world, scene, ids, replace(vision_config(), target_from_model=False, ecvd=clean)
    )
    # at the start posture the arm hardly enters the view: nearly the same descriptors
    assert abs(len(seen) - len(alone)) <= 0.1 * len(alone)
    model_cfg = replace(vision_config(), target_from_model=True, ecvd=clean)
    modelled, _ = observe_scene(world, scene, ids, model_cfg)
    assert len(modelled.select(TARGET_LABEL)) > len(alone.select(TARGET_LABEL))
    n_clutter = len(alone.select(TARGET_LABEL, keep=False))
    assert len(modelled.select(TARGET_LABEL, keep=False)) == n_clutter
