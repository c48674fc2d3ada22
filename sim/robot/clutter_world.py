"""Build a clutter scene (:mod:`sim.robot.clutter_scene`) into PyBullet.

Two entry points:

* :func:`add_bodies`: any :class:`~sim.shapes.Body` s into any client (a compound of upright
  cylinders and boxes; the first part is the base, the others fixed links), e.g. a bare client
  for vision without the robot;
* :func:`build_clutter_world` / :func:`reset_clutter_world`: a :class:`~sim.robot.world.World`
  (robot, table, target cylinder) configured for the scene, with the target on its stand and the
  obstacles around it. The stand and the obstacles join ``world.objects`` under their names, so
  ``world.touching("robot", "obstacle_0")`` and ``world.min_distance`` work on them; the
  world's own single obstacle cylinder stays parked.

Frames and units as in :mod:`sim.robot.world` (world frame, m, kg). Every PyBullet call names
its client.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as pb

from sim.robot.clutter_scene import ClutterScene
from sim.robot.world import World, WorldConfig
from sim.shapes import Body, Part

#: friction of the added bodies (dimensionless)
LATERAL_FRICTION = 0.8


def _shapes(part: Part, rgba, client: int) -> tuple[int, int]:
    if part.shape == "cylinder":
        r, h = part.size[0], part.size[2]
        col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h, physicsClientId=client)
        vis = pb.createVisualShape(
            pb.GEOM_CYLINDER, radius=r, length=h, rgbaColor=list(rgba), physicsClientId=client
        )
    else:
        half = [0.5 * s for s in part.size]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=client
        )
    return col, vis


def _volume(part: Part) -> float:
    if part.shape == "cylinder":
        return float(np.pi * part.size[0] ** 2 * part.size[2])
    return float(np.prod(part.size))


def add_body(client: int, body: Body) -> int:
    """Create ``body`` in ``client`` (static if its mass is 0), return its unique id.

    The mass is shared among the parts by volume; parts after the first are fixed links placed
    relative to the first part's frame.
    """
    base, *rest = body.parts
    vols = np.array([_volume(p) for p in body.parts])
    masses = body.mass * vols / vols.sum()
    col0, vis0 = _shapes(base, body.rgba, client)
    r0 = base.rotation()
    links = [_shapes(p, body.rgba, client) for p in rest]
    rel_pos = [(r0.T @ (np.asarray(p.centre) - np.asarray(base.centre))).tolist() for p in rest]
    rel_quat = [
        (0.0, 0.0, float(np.sin(0.5 * (p.yaw - base.yaw))), float(np.cos(0.5 * (p.yaw - base.yaw))))
        for p in rest
    ]
    n = len(rest)
    uid = pb.createMultiBody(
        baseMass=float(masses[0]),
        baseCollisionShapeIndex=col0,
        baseVisualShapeIndex=vis0,
        basePosition=list(base.centre),
        baseOrientation=list(base.quaternion()),
        linkMasses=[float(m) for m in masses[1:]],
        linkCollisionShapeIndices=[c for c, _ in links],
        linkVisualShapeIndices=[v for _, v in links],
        linkPositions=rel_pos,
        linkOrientations=rel_quat,
        linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkParentIndices=[0] * n,
        linkJointTypes=[pb.JOINT_FIXED] * n,
        linkJointAxis=[[0.0, 0.0, 1.0]] * n,
        physicsClientId=client,
    )
    for link in range(-1, n):
        pb.changeDynamics(uid, link, lateralFriction=LATERAL_FRICTION, physicsClientId=client)
    return uid


def add_bodies(client: int, bodies: tuple[Body, ...]) -> dict[str, int]:
    """Create every body; unique ids by body name."""
    return {b.name: add_body(client, b) for b in bodies}


def scene_world_config(scene: ClutterScene, base: WorldConfig) -> WorldConfig:
    """``base`` with the scene's grasp (``approach_yaw``, ``grasp_height``): the scene was drawn
    for ``base``'s table and target cylinder, which must therefore be the same."""
    wc = base
    t = scene.target.parts[0]
    if not np.isclose(t.size[0], wc.target.radius) or not np.isclose(t.height, wc.target.height):
        raise ValueError(
            f"scene {scene.index} was drawn for a target of radius {t.size[0]} m and height "
            f"{t.height} m, the world has {wc.target.radius} m and {wc.target.height} m: draw "
            "the scenes with the same WorldConfig"
        )
    return replace(wc, approach_yaw=scene.grasp.approach_yaw, grasp_height=scene.grasp.height)


def reset_clutter_world(
    world: World, scene: ClutterScene, settle_steps: int = 20
) -> dict[str, int]:
    """Rebuild ``world`` for ``scene``: its config gets the scene's grasp
    (:func:`scene_world_config`), the robot goes home (settled by ``settle_steps`` physics
    steps before the scene is added), the target onto its stand and the obstacles onto the
    table, all exactly at rest on their supports. Returns unique ids by body name (all bodies
    of the scene, the table and target included)."""
    world.config = scene_world_config(scene, world.config)
    world.reset(
        target_xyz=None, table_height=scene.table.top, settle_steps=settle_steps, rebuild=True
    )
    extra = tuple(b for b in scene.bodies if b.name not in ("target", "table"))
    ids = add_bodies(world.client, extra)
    world.objects.update(ids)
    world.place_object("target", scene.target.position)
    return {"target": world.objects["target"], "table": world.table, **ids}


def build_clutter_world(scene: ClutterScene, base: WorldConfig) -> tuple[World, dict[str, int]]:
    """A new :class:`~sim.robot.world.World` holding ``scene``, and its body ids by name."""
    world = World(scene_world_config(scene, base))
    return world, reset_clutter_world(world, scene)


def body_labels(scene: ClutterScene, ids: dict[str, int]) -> dict[int, int]:
    """ECVD label by PyBullet unique id (the segmentation mask's values) for the scene's
    bodies; the robot, the parked obstacle and the background have none."""
    return {ids[b.name]: b.label for b in scene.bodies}
