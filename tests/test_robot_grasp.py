"""Physical grasp: the scripted reach-and-grasp lifts a cylinder by friction alone, and each
failure class is detected from contacts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest
from _params import grasp_criteria, world_config

from sim.robot.grasp_check import (
    FAILURE_CLASSES,
    GraspMonitor,
    scripted_grasp,
)
from sim.robot.world import World

#: seeded targets (cylinder centres, world m) inside the 15 cm workspace cube
_RNG = np.random.default_rng(7)
_LO = np.array([0.20, -0.13, 0.62])
TARGETS = [_RNG.uniform(_LO, _LO + 0.15) for _ in range(2)]


@pytest.fixture(scope="module")
def world():
    w = World(world_config())
    yield w
    w.close()


@pytest.mark.parametrize("target", TARGETS, ids=["seed7a", "seed7b"])
def test_scripted_grasp_lifts_and_holds_by_friction(world, target):
    world.reset(target)
    z0 = world.object_position("target")[2]
    result = scripted_grasp(world, grasp_criteria())
    assert result.success, result.cause
    assert result.failure is None
    assert world.n_constraints() == 0
    assert world.object_position("target")[2] - z0 >= grasp_criteria().lift_height
    assert result.held_time >= grasp_criteria().hold_time - 1e-9
    links = world.hand_contacts("target")
    assert any("thumb" in n for n in links)
    assert not world.touching("target", "table")


def test_grasp_at_empty_space_is_a_missed_grasp(world):
    world.reset((0.30, -0.05))
    result = scripted_grasp(world, grasp_criteria(), grasp_at=(0.22, -0.12, 0.67))
    assert result.failure == "missed_grasp", result.cause
    assert result.max_rise < grasp_criteria().lift_detect


def test_obstacle_on_the_approach_path_is_a_collision(world):
    world.reset((0.30, -0.05), obstacle_xyz=(0.30, -0.12))
    result = scripted_grasp(world, grasp_criteria())
    assert result.failure == "obstacle_collision", result.cause


def _step_until_outcome(world, monitor, n_steps, before_step=None):
    """Step the world up to ``n_steps`` times (calling ``before_step(k)`` first) until the
    monitor gives an outcome; the outcome, or None."""
    for k in range(n_steps):
        if before_step is not None:
            before_step(k)
        world.step()
        result = monitor.update()
        if result is not None:
            return result
    return None


def test_sweeping_through_the_target_knocks_it(world):
    world.reset((0.30, -0.05))
    monitor = GraspMonitor(world, grasp_criteria())
    rot = world.grasp_rotation(0.0)  # palm facing forward: the back of the fingers hits it

    def sweep(k):
        a = min(1.0, k / 60)
        world.set_palm_target((0.22 + 0.16 * a, -0.05, 0.70), None, rot)

    result = _step_until_outcome(world, monitor, 150, sweep)
    assert result is not None and result.failure == "target_knocked", result


def test_losing_the_target_after_a_lift_is_a_drop(world):
    # the target is taken out of the lifted hand (teleported back onto the table, no rebase):
    # the monitor must see a lift followed by a loss of contact
    target = TARGETS[0]
    world.reset(target)
    rest = world.object_position("target")
    assert scripted_grasp(world, grasp_criteria()).success
    monitor = GraspMonitor(world, grasp_criteria(), rest_position=rest)
    assert monitor.update() is None  # still held up
    world.place_object("target", (0.36, 0.02))
    result = _step_until_outcome(world, monitor, 30)
    assert result is not None and result.failure == "dropped", result


def test_timeout_and_error_classes(world):
    world.reset((0.30, -0.05))
    monitor = GraspMonitor(world, grasp_criteria())
    world.step(5)
    assert monitor.update() is None
    assert monitor.finish().failure == "timeout"
    other = GraspMonitor(world, grasp_criteria())
    assert other.error(RuntimeError("IK diverged")).failure == "error"
    assert len(set(FAILURE_CLASSES)) == len(FAILURE_CLASSES)
    assert {"timeout", "error"} <= set(FAILURE_CLASSES)


def test_a_weld_is_an_error(world):
    world.reset((0.30, -0.05))
    monitor = GraspMonitor(world, grasp_criteria())
    c = world.client
    pb.createConstraint(
        world.robot,
        world.links["r_hand"],
        world.objects["target"],
        -1,
        pb.JOINT_FIXED,
        [0, 0, 0],
        [0, 0, 0],
        [0, 0, 0],
        physicsClientId=c,
    )
    world.step()
    result = monitor.update()
    assert result is not None and result.failure == "error" and "constraint" in result.cause
    world.reset((0.30, -0.05))  # rebuilt: the weld is gone
    assert world.n_constraints() == 0


def test_default_grasp_is_held_by_friction_not_penetration(world):
    """The weak iCub-like finger motors hold the glass with the hand links at most a few mm
    inside it, at every physics step of the lift and hold."""
    world.reset(TARGETS[1])
    result = scripted_grasp(world, grasp_criteria())
    assert result.success, result.cause
    assert 0.0 < result.max_penetration <= grasp_criteria().max_penetration


def test_a_grasp_that_relies_on_penetration_fails(world):
    """Finger motors 12 times stronger squeeze the phalanges millimetres into the glass: the
    solver then holds it by pushing the shapes apart, which is the `penetration` failure."""
    strong = World(dataclasses.replace(world_config(), hand_force=0.5, thumb_force=0.8))
    try:
        strong.reset(TARGETS[0])  # (on TARGETS[1] the squeeze knocks the glass over)
        result = scripted_grasp(strong, grasp_criteria())
    finally:
        strong.close()
    assert result.failure == "penetration", result.cause
    assert result.max_penetration > grasp_criteria().max_penetration
    assert not result.success


def test_a_touch_shorter_than_a_control_step_is_a_collision(world):
    """The obstacle grazes the palm and flies off within one control step: a contact check once
    per control step would miss it; the world checks after every physics step."""
    world.reset(None)
    monitor = GraspMonitor(world, grasp_criteria())
    palm, rot = world.palm_position(), world.palm_rotation()
    normal = -rot[:, 1]
    r = world.config.obstacle.radius
    world.place_object("obstacle", palm + normal * (r - 0.001))
    body = world.objects["obstacle"]
    pb.resetBaseVelocity(body, (normal * 3.0).tolist(), [0, 0, 0], physicsClientId=world.client)
    world.step()
    assert world.contact_links("obstacle") == set()  # gone by the end of the control step
    assert world.step_contacts.n_physics_steps == world.config.control_substeps
    result = monitor.update()
    assert result is not None and result.failure == "obstacle_collision", result
    assert "r_hand" in result.cause
