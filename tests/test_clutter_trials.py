"""Grasping-in-clutter trials at reduced size: outcomes from contacts, the same scene gives the
same outcome, the rendered descriptors lie near the oracle's edges."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _dmp import write_models
from _params import clutter_scene, config, vision_config, world_config

from sim.robot.clutter_scene import FIRST_OBSTACLE_LABEL
from sim.robot.clutter_trials import (
    ClutterTrialConfig,
    SceneItem,
    observe,
    run_scene,
    trial_world,
    vision_errors,
)
from sim.robot.trials import ROW_COLUMNS
from sim.shapes import Body, Part

TRIAL = config("validate_dmp.trial", ClutterTrialConfig)
#: the stated distance: 90 % of the rendered descriptors lie this close to the oracle's edges
VISION_P90_M = 0.01


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory):
    return str(write_models(tmp_path_factory.mktemp("dmp_models")))


def _item(scene, methods, models_dir, keep=False):
    return SceneItem(
        scene, tuple(methods), models_dir, world_config(), vision_config(), TRIAL, keep
    )


def _blocked(scene):
    """The scene with its first obstacle moved onto the approach line, 12 cm before the grasp
    point: any approach along it must hit it."""
    o = scene.obstacles[0]
    g, n = np.asarray(scene.grasp.point), scene.grasp.approach
    dxy = (g - 0.12 * n)[:2] - o.position[:2]
    parts = tuple(
        Part(p.shape, (p.centre[0] + dxy[0], p.centre[1] + dxy[1], p.centre[2]), p.size, p.yaw)
        for p in o.parts
    )
    bodies = tuple(replace(b, parts=parts) if b.name == o.name else b for b in scene.bodies)
    return replace(scene, bodies=bodies)


@pytest.fixture(scope="module")
def blocked_result(models_dir):
    return run_scene(_item(_blocked(clutter_scene(0, 30)), ["via_points"], models_dir, keep=True))


def test_an_obstacle_on_the_path_is_an_obstacle_collision_from_its_contact(blocked_result):
    (row,) = blocked_result.rows
    assert set(row) == set(ROW_COLUMNS)
    assert row["failure"] == "obstacle_collision" and not row["success"]
    role, body, link = row["collision_kind"].split(":")
    assert role == "obstacle" and body == "obstacle_0" and link.startswith("r_")
    # the trial stopped at the contact, during the approach, before the path's end
    log = blocked_result.logs["via_points"]
    assert log["phase"][-1] == "approach" and len(log["t"]) < len(log["plan_t"])
    assert row["min_obstacle_clearance_m"] <= 1e-3
    # never held: no penetration was judged; the trial's own CPU time is recorded
    assert np.isnan(row["max_penetration_m"])
    assert row["cpu_time_s"] > 0.0 and row["wall_time_s"] > 0.0


def test_a_lifted_target_reports_its_sustained_penetration(models_dir):
    """The scene without its obstacles, a grasp of the lowest height level (the palm 2 cm
    below the target centre, where the open thumb lands on the target's side): the via points
    reach, close and lift, and the grasp holds; the row holds the deepest sustained
    hand-target penetration while held, under the criterion's limit."""
    scene = clutter_scene(0, 30)
    assert scene.grasp.height < -0.015
    bodies = tuple(b for b in scene.bodies if b.label < FIRST_OBSTACLE_LABEL)
    res = run_scene(_item(replace(scene, bodies=bodies), ["via_points"], models_dir, keep=True))
    (row,) = res.rows
    assert "lift" in res.logs["via_points"]["phase"], row["cause"]
    assert row["success"], row["cause"]
    assert 0.0 <= row["max_penetration_m"] <= TRIAL.criteria.max_penetration


def test_the_same_scene_gives_the_same_outcome(models_dir):
    item = _item(clutter_scene(0, 30), ["dmp"], models_dir)
    a, b = run_scene(item), run_scene(item)
    clocks = ("wall_time_s", "cpu_time_s", "ctrl_ms_mean", "ctrl_ms_max")
    keep = [k for k in ROW_COLUMNS if k not in clocks]
    ra, rb = a.rows[0], b.rows[0]
    assert {k: ra[k] for k in keep} == {k: rb[k] for k in keep}
    assert ra["failure"] in (None, "obstacle_collision", "object_collision",
                             "fell_while_closing", "other")  # fmt: skip


def test_a_pushed_target_is_an_object_collision(models_dir):
    """The target stands 4 cm nearer the start than the grasp was drawn for: the approach
    runs into it."""
    scene = clutter_scene(0, 30)
    n = scene.grasp.approach
    t = scene.target
    shifted = Body(
        t.name, t.kind, t.label,
        (Part("cylinder", tuple(np.asarray(t.position) - 0.04 * n), t.parts[0].size),),
        t.rgba, t.mass,
    )  # fmt: skip
    stand = scene.stand
    moved_stand = replace(
        stand,
        parts=(replace(stand.parts[0], centre=tuple(np.asarray(stand.position) - 0.04 * n)),),
    )
    bodies = tuple(
        shifted if b.name == "target" else moved_stand if b.name == "stand" else b
        for b in scene.bodies
        if b.label < FIRST_OBSTACLE_LABEL  # no obstacles: the target is the first thing hit
    )
    res = run_scene(_item(replace(scene, bodies=bodies), ["via_points"], models_dir))
    (row,) = res.rows
    assert row["failure"] == "object_collision", row["cause"]
    assert row["collision_kind"].startswith("target:target:")


def test_rendered_descriptors_lie_near_the_oracle(models_dir):
    world, _ = trial_world(world_config(), TRIAL.hand_grid)
    for index in (5, 33):
        scene = clutter_scene(0, index)
        seen, oracle, pair = observe(world, scene, vision_config(), TRIAL.oracle_spacing)
        assert len(seen) > 50 and len(oracle) > 50
        err = vision_errors(seen, scene, pair.centre)
        assert err["p90_m"] < VISION_P90_M and err["median_m"] < 0.004, err
        assert {b.label for b in scene.bodies} >= set(np.unique(seen.labels))
