"""Clutter scenes of the 45-trial experiment: seeding, the corridor rule, no intersections."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _params import clutter_config, clutter_scene, clutter_scenes, world_config

from sim.robot.clutter_scene import (
    FIRST_OBSTACLE_LABEL,
    OBSTACLE_KINDS,
    STAND_LABEL,
    TABLE_LABEL,
    TARGET_LABEL,
    corridor_distance,
    draw_scene,
    draw_scenes,
    forearm_keepout_distance,
    keepout_distance,
)
from sim.shapes import Body, Part, bottle_parts, horizontal_gap


@pytest.fixture(scope="module")
def scenes():
    return clutter_scenes(0)


def test_45_scenes_with_the_configured_obstacle_counts_of_the_three_kinds(scenes):
    assert len(scenes) == 45
    lo, hi = clutter_config().n_obstacles
    counts = {len(s.obstacles) for s in scenes}
    assert counts == set(range(lo, hi + 1))
    kinds = {o.kind for s in scenes for o in s.obstacles}
    assert kinds == set(OBSTACLE_KINDS)
    for s in scenes:
        labels = [b.label for b in s.bodies]
        assert labels[:3] == [TARGET_LABEL, STAND_LABEL, TABLE_LABEL]
        assert labels[3:] == list(
            range(FIRST_OBSTACLE_LABEL, FIRST_OBSTACLE_LABEL + len(s.obstacles))
        )


def _content(scene):
    return scene.grasp, scene.bodies


def test_same_seed_same_scenes_different_seed_different_scenes(scenes):
    again = clutter_scenes(0)
    assert [_content(s) for s in again] == [_content(s) for s in scenes]
    other = clutter_scenes(1)
    assert all(_content(a) != _content(b) for a, b in zip(scenes, other, strict=True))
    # the scenes of one seed differ from each other too
    assert len({_content(s)[1][0].position.tobytes() for s in scenes}) == 45


def test_a_scene_does_not_depend_on_how_many_are_drawn(scenes):
    few = draw_scenes(0, clutter_config(n_scenes=45), world_config())[:5]
    assert few == scenes[:5]
    assert clutter_scene(0, 17) == scenes[17]


def test_grasps_fill_the_grid_of_approach_directions_and_heights(scenes):
    cfg = clutter_config()
    yaw = np.array([s.grasp.approach_yaw for s in scenes])
    h = np.array([s.grasp.height for s in scenes])
    step_yaw = np.diff(cfg.approach_yaw_range)[0] / (cfg.n_approach_yaws - 1)
    step_h = np.diff(cfg.height_range)[0] / (cfg.n_heights - 1)
    i_yaw = np.round((yaw - cfg.approach_yaw_range[0]) / step_yaw).astype(int)
    i_h = np.round((h - cfg.height_range[0]) / step_h).astype(int)
    assert len(set(zip(i_yaw, i_h, strict=True))) == 45  # every grid cell exactly once
    off_yaw = yaw - (cfg.approach_yaw_range[0] + i_yaw * step_yaw)
    off_h = h - (cfg.height_range[0] + i_h * step_h)
    assert np.all(np.abs(off_yaw) <= cfg.approach_yaw_jitter)
    assert np.all(np.abs(off_h) <= cfg.height_jitter)
    assert np.std(off_yaw) > 0.0 and np.std(off_h) > 0.0


def test_grasp_point_is_the_worlds_side_grasp_point(scenes):
    wc = world_config()
    for s in scenes[::7]:
        c = s.target.position
        n = s.grasp.approach
        expected = c - n * (wc.target.radius + wc.grasp_gap) + [0.0, 0.0, s.grasp.height]
        np.testing.assert_allclose(s.grasp.point, expected, atol=1e-12)


def test_target_stands_on_the_stand_on_the_table(scenes):
    for s in scenes:
        assert s.stand.bottom == pytest.approx(s.table.top)
        assert s.target.bottom == pytest.approx(s.stand.top)
        np.testing.assert_allclose(s.target.position[:2], s.stand.position[:2])
        for o in s.obstacles:
            assert o.bottom == pytest.approx(s.table.top)


def test_obstacles_intersect_neither_target_stand_nor_each_other(scenes):
    gap = clutter_config().min_gap
    for s in scenes:
        for k, o in enumerate(s.obstacles):
            assert horizontal_gap(o, s.target) >= gap - 1e-12
            assert horizontal_gap(o, s.stand) >= gap - 1e-12
            for p in s.obstacles[k + 1 :]:
                assert horizontal_gap(o, p) >= gap - 1e-12


def test_obstacles_stand_on_the_table(scenes):
    margin = clutter_config().table_margin
    for s in scenes:
        t = s.table.parts[0]
        for o in s.obstacles:
            off = np.abs(o.position[:2] - np.asarray(t.centre[:2])) + o.footprint_radius
            assert np.all(off <= 0.5 * np.asarray(t.size[:2]) - margin + 1e-12)


def test_corridor_rule_obstacles_beside_the_corridor_at_drawn_clearances(scenes):
    cfg = clutter_config()
    lo = cfg.corridor.half_width + cfg.clearance_range[0]
    hi = cfg.corridor.half_width + cfg.clearance_range[1]
    clearances = []
    for s in scenes:
        g, n = np.asarray(s.grasp.point), s.grasp.approach
        for o in s.obstacles:
            gap = s.corridor_distance(o.position[:2]) - o.footprint_radius
            assert lo - 1e-9 <= gap <= hi + 1e-9
            along = -np.dot(o.position - g, n)  # how far back from the grasp point
            assert cfg.along_range[0] - 1e-9 <= along <= cfg.corridor.length + 1e-9
            assert along >= -s.corridor.extension - 1e-9
            clearances.append(gap - cfg.corridor.half_width)
    # the clearances are drawn, not all at a bound
    assert np.std(clearances) > 0.2 * (cfg.clearance_range[1] - cfg.clearance_range[0]) / np.sqrt(
        12
    )


def test_corridor_is_free_of_obstacles_but_they_are_near_it(scenes):
    cfg = clutter_config()
    for s in scenes:
        axis = s.corridor_axis()
        pts = axis[0] + np.linspace(0, 1, 50)[:, None] * (axis[1] - axis[0])
        for o in s.obstacles:
            d = np.linalg.norm(pts[:, :2] - o.position[:2], axis=1) - o.footprint_radius
            assert d.min() >= cfg.corridor.half_width - 1e-9
            assert d.min() <= cfg.corridor.half_width + cfg.clearance_range[1] + 1e-9


def test_corridor_distance_of_points():
    scene = clutter_scene(0, 0)
    g = scene.grasp
    p = np.asarray(g.point) - 0.1 * g.approach + 0.07 * g.lateral
    assert corridor_distance(p[:2], g, 0.2) == pytest.approx(0.07)
    beyond = np.asarray(g.point) + 0.03 * g.approach  # past the grasp point, on the axis
    assert corridor_distance(beyond[:2], g, 0.2) == pytest.approx(0.03)
    assert corridor_distance(beyond[:2], g, 0.2, extension=0.05) == pytest.approx(0.0)
    back = np.asarray(g.point) - 0.3 * g.approach
    assert corridor_distance(back[:2], g, 0.2) == pytest.approx(0.1)


def test_obstacles_keep_out_of_the_arms_start_posture(scenes):
    cfg = clutter_config()
    for s in scenes:
        for o in s.obstacles:
            d = keepout_distance(o.position[:2], cfg) - o.footprint_radius
            assert d >= cfg.start_keepout_radius - 1e-9
    # the keep-out is active: without it obstacles would stand there
    free = replace(cfg, start_keepout_radius=0.0)
    inside = [
        keepout_distance(o.position[:2], cfg) - o.footprint_radius < cfg.start_keepout_radius
        for i in range(45)
        for o in draw_scene(0, i, free, world_config()).obstacles
    ]
    assert any(inside)


def test_obstacles_keep_out_of_the_forearms_band(scenes):
    cfg = clutter_config()
    for s in scenes:
        for o in s.obstacles:
            d = forearm_keepout_distance(o.position[:2], s.grasp, cfg) - o.footprint_radius
            assert d >= cfg.forearm_keepout_radius - 1e-9
    # the band lies on the +lateral side (the wrist's), behind the grasp point ...
    g = scenes[0].grasp
    wb, wl, eb, el = cfg.forearm_keepout
    mid = (
        np.asarray(g.point)[:2] - 0.5 * (wb + eb) * g.approach[:2] + 0.5 * (wl + el) * g.lateral[:2]
    )
    assert forearm_keepout_distance(mid, g, cfg) == 0.0
    mirror = (
        np.asarray(g.point)[:2] - 0.5 * (wb + eb) * g.approach[:2] - 0.5 * (wl + el) * g.lateral[:2]
    )
    assert forearm_keepout_distance(mirror, g, cfg) > 0.1
    # ... and it is active: without it obstacles would stand in it
    free = replace(cfg, forearm_keepout_radius=0.0)
    inside = [
        forearm_keepout_distance(o.position[:2], sc.grasp, cfg) - o.footprint_radius
        < cfg.forearm_keepout_radius
        for i in range(20)
        for sc in [draw_scene(0, i, free, world_config())]
        for o in sc.obstacles
    ]
    assert any(inside)


def test_impossible_layout_raises_with_a_remedy():
    cfg = replace(
        clutter_config(),
        n_obstacles=(4, 4),
        corridor=replace(clutter_config().corridor, length=0.06),
        along_range=(0.0, 0.01),
        max_tries=20,
    )
    with pytest.raises(RuntimeError, match="could not place"):
        draw_scene(0, 0, cfg, world_config())


def test_config_validation():
    with pytest.raises(ValueError, match="grasp grid"):
        replace(clutter_config(), n_scenes=46)
    with pytest.raises(ValueError, match="along_range"):
        replace(clutter_config(), along_range=(0.0, 0.5))
    with pytest.raises(ValueError, match="unknown obstacle kinds"):
        replace(clutter_config(), obstacle_kinds=("glass", "vase"))


def test_shapes_footprint_and_box_corners():
    box = Part("box", (0.0, 0.0, 0.05), (0.04, 0.02, 0.1), yaw=0.3)
    corners = box.box_corners()
    assert corners.shape == (8, 3)
    np.testing.assert_allclose(corners.mean(axis=0), box.centre, atol=1e-12)
    r = np.linalg.norm(corners[:, :2], axis=1)
    np.testing.assert_allclose(r, box.footprint_radius)
    bottle = Body("b", "bottle", 3, bottle_parts((0, 0, 0), 0.03, 0.2, 0.01, 0.1), (1, 1, 1, 1))
    assert bottle.footprint_radius == pytest.approx(0.03)
    assert bottle.top == pytest.approx(0.30) and bottle.bottom == pytest.approx(0.0)
    with pytest.raises(ValueError):
        Part("cone", (0, 0, 0), (1, 1, 1))


def test_a_bigger_world_target_changes_the_grasp_point():
    wc = replace(world_config(), target=replace(world_config().target, radius=0.03))
    a, b = clutter_scene(0, 3), draw_scene(0, 3, clutter_config(), wc)
    d = np.linalg.norm(np.asarray(a.grasp.point) - np.asarray(b.grasp.point))
    assert d == pytest.approx(0.01)
