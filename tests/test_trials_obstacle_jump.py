"""The obstacle_perturbed jump of :mod:`sim.robot.trials`: the obstacle lands back on the hand's
way (on the straight palm-to-grasp segment at the jump, a rule that consults no model), so the
ablation without obstacle handling meets it; checked geometrically, without the learned model
for the placement."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _params import config

from analysis.lag import ConvergenceLag
from models.cds import CDS, CDSConfig
from sim.robot.trials import (
    TrialModels,
    TrialSpec,
    _fraction_before,
    _obstacle_jump,
    obstacle_on_segment,
    run_trial,
)
from sim.robot.world import World
from stages.validate import ValidateConfig, trial_config
from tests._shapes import make_cds_demos

HUMAN = {"mean_m": 0.142, "sd_m": 0.01, "n_trials": 24}


def _cfg():
    lag = config("analysis.convergence", ConvergenceLag)
    return trial_config(config("validate", ValidateConfig), lag, HUMAN)


def _segment_coords(start, goal, point):
    """(fraction along, signed offset to the right, m) of ``point`` for the horizontal segment
    ``start`` -> ``goal``: the inverse of :func:`obstacle_on_segment`."""
    seg = np.asarray(goal, float)[:2] - np.asarray(start, float)[:2]
    length = float(np.hypot(*seg))
    u = seg / length
    right = np.array([u[1], -u[0]])
    d = np.asarray(point, float)[:2] - np.asarray(start, float)[:2]
    return float(d @ u) / length, float(d @ right)


#: m, half the width of the corridor the hand sweeps along a straight reach: the obstacle's
#: radius plus half the palm's width (the iCub palm is about 5 cm wide)
CORRIDOR = 0.02 + 0.025


def _assert_on_the_way(cfg, palm, goal, target, old, new, tol=1e-9):
    frac, side = _segment_coords(palm, goal, new)
    # between the hand and the grasp point, at a fraction and an offset of the seeded ranges
    lo, hi = cfg.obstacle_jump_fraction
    assert lo - tol <= frac <= hi + tol, frac
    lo, hi = cfg.obstacle_jump_side_offset
    assert lo - tol <= side <= hi + tol, side
    # inside the corridor of the straight hand-to-target segment
    assert abs(side) < CORRIDOR, side
    # admissible: clear of the target and truly moved
    assert np.hypot(*(new - np.asarray(target)[:2])) >= cfg.obstacle_jump_to_target - 1e-9
    assert np.hypot(*(new - np.asarray(old)[:2])) >= cfg.obstacle_jump_min - 1e-9


def _reset_with_the_obstacle_off_the_way(world, target):
    """The world reset with ``target``, the obstacle well off the way (beyond the target, away
    from the body); returns its place (x, y)."""
    world.reset(target, rebuild=False)
    old = np.asarray(target)[:2] + np.array([0.12, 0.05])
    world.place_object("obstacle", old)
    return old


def _targets_off_the_way(world, cfg, seed, n):
    """``n`` seeded targets across the workspace, each with the world reset for it and the
    obstacle off the way: yields (target, the obstacle's place)."""
    rng = np.random.default_rng(seed)
    lo = np.asarray(cfg.workspace_lo)
    for _ in range(n):
        target = rng.uniform(lo, lo + cfg.workspace_size)
        yield target, _reset_with_the_obstacle_off_the_way(world, target)


def test_segment_coords_invert_the_layout_rule():
    start, goal = np.array([0.2, -0.25, 0.7]), np.array([0.25, 0.0, 0.7])
    p = obstacle_on_segment(start, goal, 0.4, 0.03)
    assert _segment_coords(start, goal, p) == pytest.approx((0.4, 0.03))


def test_obstacle_jump_lands_on_the_palm_to_grasp_segment():
    """From the home posture, for targets across the workspace: every jump lands on the
    segment from the palm to the grasp point (seeded fraction and offset), on the table, clear
    of the robot by ``obstacle_jump_clearance`` and of the target."""
    cfg = _cfg()
    rng = np.random.default_rng(4)  # the jumps' draws
    with World(cfg.world) as world:
        for target, old in _targets_off_the_way(world, cfg, 3, 6):
            palm, goal = world.palm_position(), world.grasp_point()
            new = _obstacle_jump(world, rng, cfg)
            _assert_on_the_way(cfg, palm, goal, target, old, new)
            world.place_object("obstacle", new)
            assert world.min_distance("robot", "obstacle") >= cfg.obstacle_jump_clearance - 1e-6


@pytest.fixture(scope="module")
def cds():
    return CDS(CDSConfig(max_iter=200), random_state=0).fit(
        make_cds_demos(n_demos=8, dt=0.02, seed=0)
    )


@pytest.mark.slow
def test_obstacle_perturbed_trial_jumps_into_the_hand_s_way(cds):
    """In a run trial the obstacle jumps while the hand moves and lands on the segment from the
    palm at the jump to the grasp point (the toy CDS's ablation meets the obstacle before)."""
    cfg = _cfg()
    row, log = run_trial(TrialSpec("cds", "cds", "obstacle_perturbed", 0), TrialModels(cds), cfg)
    jumps = [e for e in log["events"] if e["kind"] == "obstacle_jump"]
    assert len(jumps) == 1, json.dumps(row, default=str)
    k = int(np.searchsorted(log["t"], jumps[0]["t"]))
    palm, target = log["palm"][k], log["target"][k]
    half = cfg.world.target.radius + cfg.world.grasp_gap
    yaw = cfg.world.approach_yaw
    goal = target - half * np.array([np.cos(yaw), np.sin(yaw), 0.0])
    old = np.array([row["obstacle_x"], row["obstacle_y"]])
    new = np.asarray(jumps[0]["to"])[:2]
    # the log's palm is one control step after the jump's: a millimetre off
    _assert_on_the_way(cfg, palm, goal, target, old, new, tol=0.01)
    speed = np.linalg.norm(log["palm"][k] - log["palm"][k - 2]) / (log["t"][k] - log["t"][k - 2])
    assert speed > 0.02  # m/s: the hand is still moving


def test_obstacle_perturbed_layout_draws_a_jump_time_in_its_range():
    """The obstacle jumps at a seeded time (s after the start) of ``obstacle_jump_time``, not
    at a fraction of the distance covered, which a detour away from the target leaves near 0."""
    from dataclasses import replace

    from sim.robot.trials import layout

    cfg = replace(_cfg(), obstacle_layout="segment")
    lo, hi = cfg.obstacle_jump_time
    with World(cfg.world) as world:
        for seed in range(4):
            lay = layout(world, "obstacle_perturbed", np.random.default_rng(seed), cfg)
            assert lay.jump_progress is None
            assert lo <= lay.jump_time <= hi


def test_obstacle_jump_without_an_admissible_place_returns_none_and_restores():
    """A jump that finds no admissible place says so (the trial tries again at the next control
    step) and leaves the obstacle where it stood."""
    from dataclasses import replace

    cfg = replace(_cfg(), obstacle_jump_clearance=10.0, max_layout_draws=5)  # unreachable
    lo = np.asarray(cfg.workspace_lo)
    with World(cfg.world) as world:
        target = lo + cfg.workspace_size / 2.0
        old = _reset_with_the_obstacle_off_the_way(world, target)
        assert _obstacle_jump(world, np.random.default_rng(0), cfg) is None
        np.testing.assert_allclose(world.object_position("obstacle")[:2], old, atol=1e-9)


def test_obstacle_jump_keeps_clear_of_the_robot_s_grasp_posture():
    """With the grasp posture given, a jump never lands within ``obstacle_jump_grasp_clearance`` of
    the robot in that posture (a place the grasp itself would reach), where the same draws
    without it do: jumps drawn near the grasp point (fraction 0.5-0.95, 5 cm from the target
    axis allowed)."""
    from dataclasses import replace

    cfg = replace(
        _cfg(), obstacle_jump_fraction=(0.5, 0.95), obstacle_jump_to_target=0.05,
        obstacle_jump_side_offset=(-0.06, 0.06),
    )  # fmt: skip
    near_without, checked = 0, 0
    with World(cfg.world) as world:
        for _, old in _targets_off_the_way(world, cfg, 5, 5):
            grasp_q = world.grasp_posture()
            for posture in (None, grasp_q):
                world.place_object("obstacle", old)
                new = _obstacle_jump(world, np.random.default_rng(1), cfg, grasp_q=posture)
                if new is None:
                    continue
                world.place_object("obstacle", new)
                with world.posed(grasp_q):
                    d = world.min_distance("robot", "obstacle")
                if posture is None:
                    near_without += d < cfg.obstacle_jump_grasp_clearance
                else:
                    checked += 1
                    assert d >= cfg.obstacle_jump_grasp_clearance - 1e-6, d
    assert near_without >= 2 and checked >= 2, (near_without, checked)


def _rule_only(world, rng, cfg):
    """The jump by the fraction rule alone (the draws before the redraws of
    :func:`_obstacle_jump`): a place, or None when none of ``max_layout_draws`` is admissible."""
    wc = world.config
    old = world.object_position("obstacle")[:2]
    palm, goal = world.palm_position(), world.grasp_point()
    tgt = world.object_position("target")[:2]
    half = np.asarray(wc.table_size[:2]) / 2.0 - wc.obstacle.radius
    centre = np.asarray(wc.table_center_xy)
    found = None
    for _ in range(cfg.max_layout_draws):
        fraction = float(rng.uniform(*cfg.obstacle_jump_fraction))
        side = float(rng.uniform(*cfg.obstacle_jump_side_offset))
        new = obstacle_on_segment(palm, goal, fraction, side)
        if np.any(np.abs(new - centre) > half):
            continue
        if np.hypot(*(new - tgt)) < cfg.obstacle_jump_to_target:
            continue
        if np.hypot(*(new - old)) < cfg.obstacle_jump_min:
            continue
        world.place_object("obstacle", new)
        if world.min_distance("robot", "obstacle", 0.5) >= cfg.obstacle_jump_clearance:
            found = new
            break
    world.place_object("obstacle", old)
    return found


def _assert_admissible_between(cfg, world, palm, goal, target, old, new):
    """Every condition of the jump, and between the hand and the target: on the segment's
    stretch from the palm to the grasp point, within the side-offset bound on either side."""
    frac, side = _segment_coords(palm, goal, new)
    assert 0.0 < frac < 1.0, frac
    assert abs(side) <= cfg.obstacle_jump_side_offset[1] + 1e-9, side
    assert abs(side) < CORRIDOR, side
    assert np.hypot(*(new - np.asarray(target)[:2])) >= cfg.obstacle_jump_to_target
    assert np.hypot(*(new - np.asarray(old)[:2])) >= cfg.obstacle_jump_min
    wc = world.config
    half = np.asarray(wc.table_size[:2]) / 2.0 - wc.obstacle.radius
    assert np.all(np.abs(new - np.asarray(wc.table_center_xy)) <= half)
    world.place_object("obstacle", new)
    assert world.min_distance("robot", "obstacle") >= cfg.obstacle_jump_clearance


def test_fraction_before_is_where_the_segment_enters_the_circle():
    start, goal = np.array([0.2, -0.3, 0.7]), np.array([0.24, -0.14, 0.7])
    centre = np.array([0.245, -0.12])
    for side in (-0.04, 0.0, 0.03):
        f = _fraction_before(start, goal, side, centre, 0.10)
        assert 0.0 < f < 1.0
        on = obstacle_on_segment(start, goal, f, side)
        assert np.hypot(*(on - centre)) == pytest.approx(0.10, abs=1e-9)
        for g in np.linspace(0.0, f, 7):  # the stretch before it is outside
            assert np.hypot(*(obstacle_on_segment(start, goal, g, side) - centre)) >= 0.10 - 1e-9
        g = min(f + 0.02, 1.0)
        assert np.hypot(*(obstacle_on_segment(start, goal, g, side) - centre)) < 0.10
    assert _fraction_before(start, goal, 0.0, start[:2], 0.10) is None  # the start inside
    assert _fraction_before(start, goal, 0.0, np.array([0.6, 0.3]), 0.10) == 1.0  # far away


def test_obstacle_jump_keeps_the_rule_s_draws_where_the_rule_finds_a_place():
    """Where the fraction rule finds a place, the jump is the rule's, draw for draw (the
    redraws change no trial the rule serves)."""
    cfg = _cfg()
    with World(cfg.world) as world:
        for k, _ in enumerate(_targets_off_the_way(world, cfg, 5, 5)):
            ref = _rule_only(world, np.random.default_rng(k), cfg)
            assert ref is not None
            new = _obstacle_jump(world, np.random.default_rng(k), cfg)
            np.testing.assert_array_equal(new, ref)


def test_obstacle_jump_clamps_the_fraction_on_a_segment_too_short_for_the_rule():
    """A palm-to-grasp segment too short for the fraction rule (every fraction of its range
    comes nearer the target than ``obstacle_jump_to_target``: here the range raised to
    [0.6, 0.8] of the home posture's 15.5 cm segment, 10 cm from the target): the rule finds
    none, the redraws place the obstacle between the hand and the target, at
    ``obstacle_jump_to_target`` from it."""
    from dataclasses import replace

    cfg = replace(_cfg(), obstacle_jump_fraction=(0.6, 0.8), obstacle_jump_to_target=0.10)
    target = np.array([0.20, -0.13, 0.70])  # the cube's near right corner: the shortest reach
    with World(cfg.world) as world:
        old = _reset_with_the_obstacle_off_the_way(world, target)
        palm, goal = world.palm_position(), world.grasp_point()
        assert np.hypot(*(goal - palm)[:2]) < 0.16
        assert _rule_only(world, np.random.default_rng(0), cfg) is None
        rejected = {}
        new = _obstacle_jump(world, np.random.default_rng(0), cfg, rejected)
        assert new is not None, rejected
        assert rejected["to_target"] >= cfg.max_layout_draws  # every rule draw
        frac, _ = _segment_coords(palm, goal, new)
        assert frac < cfg.obstacle_jump_fraction[0]  # clamped
        assert np.hypot(*(new - target[:2])) == pytest.approx(cfg.obstacle_jump_to_target, abs=1e-5)
        _assert_admissible_between(cfg, world, palm, goal, target, old, new)


def test_obstacle_jump_redraws_on_the_other_side_when_the_old_place_blocks_the_rule():
    """As in seed 0's obstacle_perturbed trial 9 (segment layout; here in the home posture): a
    short segment whose places that keep ``obstacle_jump_to_target`` (fractions up to ~0.5) lie
    within ``obstacle_jump_min`` of the old place, which the layout put on the same segment. The
    rule finds none (that trial ended as an error); the redraws find one on the other side."""
    cfg = _cfg()
    target = np.array([0.20, -0.13, 0.70])
    with World(cfg.world) as world:
        world.reset(target, rebuild=False)
        palm, goal = world.palm_position(), world.grasp_point()
        old = obstacle_on_segment(palm, goal, 0.48, 0.02)  # where the rule would put it
        world.place_object("obstacle", old)
        assert _rule_only(world, np.random.default_rng(1), cfg) is None
        rejected = {}
        new = _obstacle_jump(world, np.random.default_rng(1), cfg, rejected)
        assert new is not None, rejected
        assert rejected["moved"] > 0
        _, side = _segment_coords(palm, goal, new)
        assert side < 0.0  # the rule's offsets are all >= 0
        _assert_admissible_between(cfg, world, palm, goal, target, old, new)


def test_obstacle_jump_widens_the_offset_when_both_sides_are_blocked():
    """The redraws within ``obstacle_jump_side_offset`` of either side all blocked (here a 5 mm
    range and the old place on the segment where they land): the wider redraws, up to
    ``obstacle_jump_redraw_offset`` on either side, find an admissible place."""
    from dataclasses import replace

    cfg = replace(_cfg(), obstacle_jump_side_offset=(0.0, 0.005))
    target = np.array([0.20, -0.13, 0.70])
    with World(cfg.world) as world:
        world.reset(target, rebuild=False)
        palm, goal = world.palm_position(), world.grasp_point()
        old = obstacle_on_segment(palm, goal, 0.48, 0.0)
        world.place_object("obstacle", old)
        assert _rule_only(world, np.random.default_rng(2), cfg) is None
        rejected = {}
        new = _obstacle_jump(world, np.random.default_rng(2), cfg, rejected)
        assert new is not None, rejected
        assert (
            sum(rejected.values()) >= 2 * cfg.max_layout_draws
        )  # the rule's and the first redraws
        _, side = _segment_coords(palm, goal, new)
        assert 0.005 < abs(side) <= cfg.obstacle_jump_redraw_offset
        frac, _ = _segment_coords(palm, goal, new)
        assert 0.0 < frac < 1.0
        assert np.hypot(*(new - target[:2])) >= cfg.obstacle_jump_to_target
        assert np.hypot(*(new - old[:2])) >= cfg.obstacle_jump_min
        world.place_object("obstacle", new)
        assert world.min_distance("robot", "obstacle") >= cfg.obstacle_jump_clearance
