"""What the robot sees of a clutter scene at the start of a trial: its ECVDs, in one call.

:func:`observe_scene` turns the gaze to the target (:func:`sim.vision.render.fixate`), renders
the two eyes, extracts the ECVDs (:func:`sim.vision.ecvd.extract_ecvds`) labelled by body
(target ``0``, clutter ``>= 1``; :mod:`sim.robot.clutter_scene`) and, with
``target_from_model``, replaces the observed target descriptors by the target's model at an
estimated pose (Kroemer et al., section 3.1). The scene does not depend on the method, so the
descriptors of a scene can be computed once and shared by all methods.

``include_robot=False`` renders only the scene's bodies, in a private PyBullet client at the
world's eye poses: about ten times cheaper (the iCub's meshes dominate the CPU renderer's cost)
and the same at a trial's start, when the hand is out of view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from models.ecvd import ECVDs
from sim.robot.clutter_scene import TARGET_LABEL, ClutterScene
from sim.robot.clutter_world import add_bodies, body_labels
from sim.vision.ecvd import ECVDConfig, extract_ecvds, object_model_descriptors, with_object_model
from sim.vision.render import (
    RenderConfig,
    StereoPair,
    eye_poses,
    fixate,
    render_stereo_poses,
    render_world_stereo,
)


@dataclass(frozen=True)
class VisionConfig:
    """Rendering, extraction and the scene-level switches (see the module docstring)."""

    render: RenderConfig
    ecvd: ECVDConfig
    fixate_target: bool
    include_robot: bool
    target_from_model: bool


def render_scene_only(scene: ClutterScene, poses, config: RenderConfig) -> tuple[StereoPair, dict]:
    """The scene's bodies alone rendered at camera ``poses`` (left, right) in a private client;
    the pair and the label map of that client's body ids."""
    client = pb.connect(pb.DIRECT)
    try:
        ids = add_bodies(client, scene.bodies)
        pair = render_stereo_poses(client, poses, config)
    finally:
        pb.disconnect(physicsClientId=client)
    return pair, body_labels(scene, ids)


def observe_scene(
    world,
    scene: ClutterScene,
    ids: dict[str, int],
    config: VisionConfig,
    rng: np.random.Generator | None = None,
) -> tuple[ECVDs, StereoPair]:
    """ECVDs (world frame) of ``scene`` built in ``world`` (``ids`` from
    :func:`sim.robot.clutter_world.reset_clutter_world`), and the stereo pair they came from,
    rendered with the intrinsics of the world's eye camera. ``rng`` draws the vision noise
    (required unless the ECVD config is noiseless)."""
    cfg = config
    if cfg.fixate_target:
        fixate(world, scene.target.position)
    if cfg.include_robot:
        pair = render_world_stereo(world, cfg.render)
        labels = body_labels(scene, ids)
    else:
        render = cfg.render.with_camera(world.config.camera)
        pair, labels = render_scene_only(scene, eye_poses(world), render)
    descriptors = extract_ecvds(pair, labels, cfg.ecvd, rng)
    if cfg.target_from_model:
        ref = pair.eye(cfg.ecvd.reference_eye)
        model = object_model_descriptors(scene.target, ref, pair.baseline, cfg.ecvd, rng)
        descriptors = with_object_model(descriptors, model, TARGET_LABEL)
    return descriptors, pair
