"""Object positions through the eye camera (sim.robot.perception): the viewing ray meets the
object's centre plane, estimates arrive one frame late, the simulator's state is not read."""

from __future__ import annotations

import numpy as np
import pytest
from _params import config, world_config

from sim.robot.perception import PerceptionConfig, Tracker, ray_plane_point
from sim.robot.world import World


def test_ray_meets_the_plane_at_the_projected_point():
    rot = np.eye(3)  # camera looking along +z
    p = ray_plane_point(np.array([170.0, 120.0]), np.zeros(3), rot, 100.0, np.array([160, 120]), 2)
    np.testing.assert_allclose(p, [0.2, 0.0, 2.0])
    assert (
        ray_plane_point(np.array([160.0, 120.0]), np.zeros(3), rot, 100.0, np.zeros(2), -1) is None
    )


def test_config_is_validated():
    with pytest.raises(ValueError, match="camera_hz"):
        PerceptionConfig(0.0, 1, (480.0, 360.0))
    with pytest.raises(ValueError, match="delay_frames"):
        PerceptionConfig(30.0, -1, (480.0, 360.0))


@pytest.fixture(scope="module")
def world():
    w = World(world_config())
    yield w
    w.close()


def test_estimates_are_the_centres_and_a_move_arrives_one_frame_late(world):
    cfg = config("validate.trial.controller.perception", PerceptionConfig)
    target = np.array([0.28, -0.06, 0.70])
    world.reset(target, (0.27, -0.16), rebuild=False)
    tracker = Tracker(world, cfg)
    tracker.prime()
    est = tracker.objects()
    np.testing.assert_allclose(est["target"], world.object_position("target"), atol=1e-4)
    np.testing.assert_allclose(est["obstacle"], world.object_position("obstacle"), atol=1e-4)
    # the target jumps: the estimate keeps the old place until the frame that shows the jump
    # (taken at the next frame time) is delivered one frame period later
    world.place_object("target", target + np.array([0.05, 0.0, 0.0]))
    t_jump, seen = world.time, None
    for _ in range(20):
        tracker.update()
        if np.linalg.norm(tracker.objects()["target"] - target) > 0.04:
            seen = world.time
            break
        world.step()
    assert seen is not None
    period = 1.0 / cfg.camera_hz
    assert cfg.delay_frames * period - 1e-9 <= seen - t_jump <= (cfg.delay_frames + 1) * period
    np.testing.assert_allclose(
        tracker.objects()["target"], world.object_position("target"), atol=1e-4
    )
