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


def _with_hand_field(trial: ClutterTrialConfig, **changes) -> ClutterTrialConfig:
    a = trial.approach
    return replace(trial, approach=replace(a, hand_field=replace(a.hand_field, **changes)))


def test_a_sparsely_seen_obstacle_beside_the_approach_is_not_touched(models_dir):
    """Scene 26 of seed 0: the bottle (obstacle_2) beside the approach, 13 cm before the grasp
    point, stands at the edge of the left eye's view, so vision sees a handful of its edges
    (none on the neck). One rim descriptor's edge line runs from it to beside the hand's path;
    the line's offset (segment_half_length None) pushed the palm sideways towards the bottle
    and held it back, and when the field's strength faded the hand swept its fingers through
    the bottle. Offsets to the descriptors' own segments push the palm away: ECVD-DMP passes
    it, judged from the contacts at every physics step."""
    scene = clutter_scene(0, 26)
    res = run_scene(_item(scene, ["ecvd_dmp"], models_dir, keep=True))
    seen, oracle = res.observation["seen"], res.observation["oracle"]
    bottle = next(b for b in scene.obstacles if b.name == "obstacle_2")
    assert bottle.kind == "bottle"
    assert (seen.labels == bottle.label).sum() < 0.2 * (oracle.labels == bottle.label).sum()
    (row,) = res.rows
    assert row["failure"] != "obstacle_collision", row["cause"]
    assert row["collision_kind"] is None or not row["collision_kind"].startswith("obstacle:")
    assert row["min_obstacle_clearance_m"] > 0.002
    # the paper's infinite edge lines: the same scene, the same vision, a collision
    line = _with_hand_field(TRIAL, segment_half_length=None)
    item = SceneItem(scene, ("ecvd_dmp",), models_dir, world_config(), vision_config(), line, False)
    (old,) = run_scene(item).rows
    assert old["failure"] == "obstacle_collision", old["cause"]
    assert old["collision_kind"].startswith("obstacle:obstacle_2:r_hand_")
