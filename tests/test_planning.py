"""Obstacle handling geometry (section IV.B.3): certain and forearm-slice collisions, via-point
side and distance, the forward model and re-planning after an object moves."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _params import config

from models.cds import CDS, HUMAN_TIMING, CDSConfig
from sim.robot.controller import model_references
from sim.robot.forward_model import EyeArmLookup
from sim.robot.hand_extent import footprint_of
from sim.robot.planning import (
    Cylinder,
    PlanningConfig,
    StateMap,
    classify_collision,
    closest_approach,
    collision_side,
    cylinder_hits,
    densify,
    forearm_slice_hits,
    objects_moved,
    predict_arm_path,
    reach_rotation,
    robot_d_safety,
    via_point,
)
from sim.robot.via_planning import HandExtents, ReachPlanner, Scene, segment_frame
from tests._shapes import make_cds_demos

CYL = Cylinder((0.30, -0.10, 0.70), radius=0.02, height=0.20)


def _planning(**changes):
    return config("validate.trial.controller.planning", PlanningConfig, **changes)


def _line(a, b, n=50):
    return np.linspace(np.asarray(a, float), np.asarray(b, float), n)


def test_cylinder_hits_radius_margin_and_height():
    c = CYL.c
    pts = np.array(
        [
            c,  # on the axis
            c + np.array([0.019, 0.0, 0.0]),  # inside the radius
            c + np.array([0.03, 0.0, 0.0]),  # outside the radius, inside radius + 0.015
            c + np.array([0.0, 0.0, 0.09]),  # inside, near the top
            c + np.array([0.0, 0.0, 0.12]),  # above the top
            c + np.array([0.0, 0.0, 0.12]),  # above the top, within margin_z below
        ]
    )
    np.testing.assert_array_equal(cylinder_hits(pts[:5], CYL), [True, True, False, True, False])
    hits = cylinder_hits(pts, CYL, margin=0.015, margin_z=0.03)
    np.testing.assert_array_equal(hits, [True, True, True, True, True, True])


def test_forearm_slice_between_body_and_path():
    # a lateral path in front of the obstacle (x = 0.40): the obstacle lies between the body's
    # coronal plane (x = 0.05) and the path, so the forearm would sweep through it
    path = _line((0.40, -0.25, 0.72), (0.40, 0.05, 0.72))
    assert not cylinder_hits(path, CYL, margin=0.03).any()  # the palm itself clears it
    assert forearm_slice_hits(path, CYL, coronal_x=0.05).any()
    # obstacle beyond the path (further from the body): not in the slice
    far = Cylinder((0.50, -0.10, 0.70), 0.02, 0.20)
    assert not forearm_slice_hits(path, far, coronal_x=0.05).any()
    # a path that stops short laterally never reaches the obstacle's side
    short = _line((0.40, -0.30, 0.72), (0.40, -0.16, 0.72))
    assert not forearm_slice_hits(short, CYL, coronal_x=0.05, margin=0.02).any()
    # a path above the obstacle's top: the forearm passes over it
    high = path + np.array([0.0, 0.0, 0.30])
    assert not forearm_slice_hits(high, CYL, coronal_x=0.05).any()
    # ... unless it hangs below the palm down to the obstacle's top
    low = path + np.array([0.0, 0.0, 0.12])  # palm 4 cm above the top
    assert not forearm_slice_hits(low, CYL, coronal_x=0.05).any()
    assert forearm_slice_hits(low, CYL, coronal_x=0.05, drop=0.13).any()


def test_classify_certain_and_likely_with_their_sides():
    cfg = _planning(margin=0.03, margin_z=0.02, coronal_x=0.05)
    # the palm path passes 3 cm behind the axis (toward the body): a certain collision whose
    # via-point goes posterior
    behind = _line((0.27, -0.25, 0.72), (0.27, 0.05, 0.72))
    col = classify_collision(behind, CYL, cfg)
    assert col is not None and col.kind == "certain" and col.side == "posterior"
    # 3 cm in front: anterior
    front = _line((0.33, -0.25, 0.72), (0.33, 0.05, 0.72))
    col = classify_collision(front, CYL, cfg)
    assert col is not None and col.kind == "certain" and col.side == "anterior"
    # far in front: only the forearm slice -> likely, anterior by construction
    col = classify_collision(_line((0.45, -0.25, 0.72), (0.45, 0.05, 0.72)), CYL, cfg)
    assert col is not None and col.kind == "likely" and col.side == "anterior"
    # clear: a path that stays on the start side of the obstacle
    assert classify_collision(_line((0.30, -0.30, 0.72), (0.30, -0.20, 0.72)), CYL, cfg) is None


def test_collision_side_snaps_to_allowed_directions():
    path = _line((0.29, -0.25, 0.72), (0.29, 0.05, 0.72))
    i, d = closest_approach(path, CYL)
    assert d == pytest.approx(0.01, abs=3e-3)
    assert collision_side(path, CYL, "certain", i, ("anterior", "posterior")) == "posterior"
    assert collision_side(path, CYL, "certain", i, ("anterior",)) == "anterior"
    # through the axis: no side, goes posterior (toward the body, where the forearm is clear)
    through = _line((0.30, -0.25, 0.72), (0.30, 0.05, 0.72))
    j, _ = closest_approach(densify(through), CYL)
    assert collision_side(densify(through), CYL, "certain", j, ("anterior", "posterior")) == (
        "posterior"
    )
    lateral = _line((0.10, -0.13, 0.72), (0.25, -0.13, 0.72))
    k, _ = closest_approach(lateral, CYL)
    assert collision_side(lateral, CYL, "certain", k, ("lateral",)) == "lateral_right"
    with pytest.raises(ValueError, match="unknown via-point directions"):
        collision_side(lateral, CYL, "certain", k, ("ventral",))


@pytest.mark.parametrize(
    ("side", "offset"),
    [
        ("anterior", (1.0, 0.0)),
        ("posterior", (-1.0, 0.0)),
        ("lateral_left", (0.0, 1.0)),
        ("lateral_right", (0.0, -1.0)),
    ],
)
def test_via_point_at_d_safety_on_its_side(side, offset):
    via = via_point(CYL, side, 0.071, height=0.75)
    d = via[:2] - CYL.c[:2]
    assert math.hypot(*d) == pytest.approx(0.071)
    np.testing.assert_allclose(d / 0.071, offset, atol=1e-12)
    assert via[2] == 0.75


def test_robot_d_safety_from_the_human_analysis():
    assert robot_d_safety({"mean_m": 0.142}, 0.5) == pytest.approx(0.071)
    assert robot_d_safety({"mean_m": 0.15, "sd_m": 0.01}, 0.5) == pytest.approx(0.075)
    for bad in ({"mean_m": float("nan")}, {"mean_m": -0.1}, {"other": 1}, {"mean_m": None}):
        with pytest.raises(ValueError, match="d_safety"):
            robot_d_safety(bad, 0.5)


def test_reach_rotation_is_a_rotation_mapping_directions():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        r = reach_rotation(a, b)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        np.testing.assert_allclose(r @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
    r = reach_rotation([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0])  # opposite vectors
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], atol=1e-12)


def test_state_map_round_trips():
    rng = np.random.default_rng(0)
    rot = reach_rotation(rng.normal(size=3), rng.normal(size=3))
    sm = StateMap(tuple(map(tuple, rot)), eye_gain=-2.0, arm_scale=0.6)
    x = rng.normal(size=3)
    np.testing.assert_allclose(sm.arm_to_robot(sm.arm_to_model(x)), x, atol=1e-12)
    np.testing.assert_allclose(sm.eye_to_model([10.0, -4.0]), [-20.0, 8.0])
    np.testing.assert_allclose(sm.eye_rate_to_robot(sm.eye_to_model([3.0, 5.0])), [3.0, 5.0])


@pytest.fixture(scope="module")
def cds():
    return CDS(CDSConfig(max_iter=150), random_state=0).fit(make_cds_demos(n_demos=6, dt=0.02))


def test_forward_model_reaches_the_attractor(cds):
    arm, eye = predict_arm_path(cds, [150.0, -40.0], [0.25, -0.10, 0.12], dt=0.02, horizon_s=20.0)
    assert np.linalg.norm(arm[-1]) <= 0.005 * np.linalg.norm([0.25, -0.10, 0.12]) + 1e-12
    assert np.linalg.norm(arm[0] - [0.25, -0.10, 0.12]) == 0.0
    assert np.linalg.norm(eye[-1]) < np.linalg.norm(eye[0])


def _planner(cds, cfg):
    """The planner with a 4 cm cube for the hand (every configuration)."""
    corners = [[x, y, z] for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (-0.02, 0.02)]
    box = footprint_of(np.array(corners))
    return ReachPlanner(cds, model_references(cds)[0], HandExtents(box, box, box), cfg)


def _scene(obstacles):
    palm = np.array([0.24, -0.30, 0.75])
    goal = np.array([0.24, -0.02, 0.75])
    objects = {"target": goal.copy()}
    xi_e = {"target": np.array([60.0, 20.0])}
    for c in obstacles:
        objects[c.name] = np.asarray(c.c, dtype=float)
        xi_e[c.name] = np.array([30.0, 10.0])
        xi_e[f"target@{c.name}"] = np.array([30.0, 10.0])
    return Scene(palm, goal, objects, list(obstacles), xi_e)


@pytest.mark.parametrize("forward_model", ["euler", "lookup"])
def test_plan_makes_a_via_point_and_replans_after_a_move(cds, forward_model):
    cfg = dataclasses.replace(_planning(forward_model=forward_model), d_safety=0.071)
    planner = _planner(cds, cfg)
    free = planner.plan(_scene([]), None)
    assert free.via is None
    np.testing.assert_allclose(free.path[-1], [0.24, -0.02, 0.75], atol=2e-3)
    # an obstacle right on the predicted path: certain collision, via-point at least d_safety
    # from its axis, both segments predicted clear of it
    mid = free.path[len(free.path) // 2]
    cyl = Cylinder((mid[0], mid[1], 0.70), 0.02, 0.20)
    scene = _scene([cyl])
    plan = planner.plan(scene, None)
    assert plan.collision is not None and plan.collision.kind == "certain"
    assert math.hypot(*(plan.via[:2] - cyl.c[:2])) >= 0.071 - 1e-9
    assert plan.clear and plan.clearance >= cfg.hand_clearance
    assert plan.segments is not None
    assert plan.flexed == (plan.release is not None)  # the pre-shape needs no release
    # nothing moved: no re-plan needed; the obstacle moves: it is reported
    assert objects_moved(plan, scene.objects, 0.005) == []
    moved = dict(scene.objects, obstacle=cyl.c + np.array([0.25, 0.0, 0.0]))
    assert objects_moved(plan, moved, 0.005) == ["obstacle"]
    # re-planned for the new place (out of the way): one segment again
    away = Cylinder(tuple(moved["obstacle"]), 0.02, 0.20)
    assert planner.plan(_scene([away]), None).via is None
    # handling switched off: the path goes straight through
    off = _planner(cds, dataclasses.replace(cfg, enabled=False))
    assert off.plan(scene, None).via is None


def test_multirate_forward_model_stays_near_the_euler_path(cds):
    """Each DS at its own stable step: the predicted arm path stays within 12 % of the start
    distance (2.4 cm on the robot's 20 cm reach, against the planner's 6 cm margin; 5 % with
    the trained model) of Algorithm 1's Euler sub-steps, from several gaze errors, and ends at
    the attractor."""
    rng = np.random.default_rng(4)
    xi_a = np.array([0.05, 0.25, 0.03])
    for _ in range(4):
        xi_e = rng.normal(size=2) * 120.0
        ref, _ = predict_arm_path(cds, xi_e, xi_a, 0.04, 8.0)
        fast, _ = predict_arm_path(cds, xi_e, xi_a, 0.04, 8.0, integrator="multirate")
        n = min(len(ref), len(fast))
        err = np.linalg.norm(ref[:n] - fast[:n], axis=1).max()
        assert err <= 0.12 * np.linalg.norm(xi_a), err
        assert abs(len(ref) - len(fast)) <= 0.1 * len(ref) + 1
        assert np.linalg.norm(fast[-1]) <= 0.01 * np.linalg.norm(xi_a) + cds.arm_tol_


@pytest.fixture(scope="module")
def human_timed_cds():
    """A CDS with the pipeline's human timing: gated eye, coupling dead zone, arm speed profile
    and calibrated arm speed (``HUMAN_TIMING``, the default of ``params.yaml``)."""
    cfg = CDSConfig(**{**HUMAN_TIMING, "max_iter": 150})
    return CDS(cfg, random_state=0).fit(make_cds_demos(n_demos=6, dt=0.02, saccade_s=0.06))


def test_lookup_forward_model_follows_algorithm_1_in_time(human_timed_cds):
    """The tabulated forward model integrates what the controller's ``CDS.step`` does (the
    arm's speed profile and calibrated speed, the coupling's dead zone, the gated eye with its
    gate open): sample for sample, segment paths and mid-reach rollouts from start eye states on
    the grid stay within 2 % of the start distance of Algorithm 1's Euler sub-steps
    (``predict_arm_path``; measured <= 0.9 %) and arrive within a sample of them. (A forward
    model without the speed profile and the dead zone arrived 1.6x too late, 19-30 % away.)"""
    cds = human_timed_cds
    assert cds.arm_.speed_knots_ is not None and cds.eye_deadzone_ > 0 and cds.gated
    ref = model_references(cds)[0]
    look = EyeArmLookup(cds, ref, dt=0.04, horizon_s=8.0, eye_grid_px=480.0, eye_grid_n=33)
    rng = np.random.default_rng(3)
    for _ in range(6):
        xi_e = np.clip(rng.normal(size=2) * 150.0, -400.0, 400.0)
        far = xi_e * (420.0 / np.linalg.norm(xi_e))  # the gaze on an obstacle, far away
        for start, eye, path in (
            (ref, xi_e, look.segment_paths(xi_e[None])[0]),
            (0.6 * ref, xi_e, look.rollout(xi_e[None], 0.6 * ref[None])[0]),
            (0.9 * ref, far, look.rollout(far[None], 0.9 * ref[None])[0]),
        ):
            euler, _ = predict_arm_path(cds, eye, start, 0.04, 8.0)
            n = min(len(euler), len(path))
            err = np.linalg.norm(euler[:n] - path[:n], axis=1).max()
            assert err <= 0.02 * np.linalg.norm(start), err
            assert abs(len(euler) - len(path)) <= 1
    # one start (a re-plan) takes the steps on floats: the same path as in a batch
    e2, a2 = np.array([[120.0, -60.0]] * 2), np.array([0.7 * ref] * 2)
    one, batch = look.rollout(e2[:1], a2[:1])[0], look.rollout(e2, a2)[0]
    np.testing.assert_allclose(one, batch, rtol=0, atol=1e-12)


def test_tabulated_hand_distance_is_a_tight_lower_bound():
    """The footprint's signed distance read from its table is never above the exact one and at
    most sqrt(2) grid steps below it, inside and outside the table."""
    from sim.robot.hand_extent import SDF_STEP, polygon_distance, tabulated_distance

    poly = np.array([[-0.04, -0.02], [0.12, -0.03], [0.13, 0.03], [-0.04, 0.04]])
    q = np.random.default_rng(1).uniform(-0.25, 0.25, size=(4000, 2))
    exact = polygon_distance(q, poly)
    approx = tabulated_distance(q, poly, 0.2)
    assert (approx <= exact + 1e-12).all()
    assert (exact - approx <= math.sqrt(2.0) * SDF_STEP + 1e-12).all()
    far = np.abs(q).max(axis=1) > 0.202
    np.testing.assert_array_equal(approx[far], exact[far])  # outside the table: exact


def test_replan_search_fits_a_control_period(cds):
    """A re-plan in mid-reach tries the side of the predicted collision only, with the
    pre-shape, and every replan_stride-th candidate; the first plan searches them all."""
    cfg = dataclasses.replace(_planning(forward_model="lookup"), d_safety=0.071)
    planner = _planner(cds, cfg)
    free = planner.plan(_scene([]), None)
    mid = free.path[len(free.path) // 2]
    scene = _scene([Cylinder((mid[0], mid[1], 0.70), 0.02, 0.20)])
    first = planner.plan(scene, None)
    smap = segment_frame(scene.palm, scene.goal, planner.arm_ref, None)
    again = planner.plan(scene, (smap, smap.arm_to_model(scene.palm - scene.goal)))
    st = cfg.replan_stride
    budget = math.ceil(len(cfg.via_shifts) / st) * math.ceil(cfg.via_steps / st)
    assert again.via is not None and again.n_candidates <= budget < first.n_candidates
    assert not again.flexed and again.collision.side == first.collision.side


def test_replan_parts_cover_every_candidate_of_a_first_plan_once(cds):
    """The parts of a re-plan in mid-reach (``plan(..., part=k)``, one per control period in the
    controller's refinement) split the first plan's candidates: each side and hand shape, the
    strided grid at each offset; together they try every candidate once, part 0 being the
    re-plan's own; a part out of range is an error."""
    cfg = dataclasses.replace(_planning(forward_model="lookup"), d_safety=0.071)
    planner = _planner(cds, cfg)
    free = planner.plan(_scene([]), None)
    mid = free.path[len(free.path) // 2]
    scene = _scene([Cylinder((mid[0], mid[1], 0.70), 0.02, 0.20)])
    smap = segment_frame(scene.palm, scene.goal, planner.arm_ref, None)
    reach = (smap, smap.arm_to_model(scene.palm - scene.goal))
    n = planner.replan_parts()
    parts = [planner.plan(scene, reach, k) for k in range(n)]
    again = planner.plan(scene, reach)
    np.testing.assert_array_equal(parts[0].via, again.via)
    per_side = len(cfg.via_shifts) * cfg.via_steps * 2  # both hand shapes
    assert sum(p.n_candidates for p in parts) == per_side * n // (2 * cfg.replan_stride**2)
    assert {p.flexed for p in parts} == {False, True}
    assert len({p.collision.side for p in parts}) == n // (2 * cfg.replan_stride**2)
    with pytest.raises(ValueError, match="parts"):
        planner.plan(scene, reach, n)


def test_preshape_plan_keeps_the_hand_off_the_target(cds):
    """A via-point candidate whose segment 1 sweeps the hand through the target scores below
    the hand clearance, however clear of the obstacle it is."""
    cfg = dataclasses.replace(_planning(forward_model="lookup"), d_safety=0.071)
    planner = _planner(cds, cfg)
    free = planner.plan(_scene([]), None)
    mid = free.path[len(free.path) // 2]
    cyl = Cylinder((mid[0], mid[1], 0.70), 0.02, 0.20)
    plan = planner.plan(_scene([cyl]), None)
    assert plan.clear and not plan.flexed
    via = plan.via[None]
    base = _scene([cyl])
    clear, *_ = planner.evaluate(base, cyl, via, False)
    assert clear[0] >= cfg.hand_clearance
    # the target standing on segment 1 (its middle)
    seg1 = plan.segments[0]
    on = seg1[len(seg1) // 2]
    tgt = Cylinder((on[0], on[1], 0.70), 0.02, 0.20, "target")
    hit, *_ = planner.evaluate(dataclasses.replace(base, target=tgt), cyl, via, False)
    assert hit[0] < cfg.hand_clearance


def test_lookup_integrates_the_gated_eye_from_its_start_phase(human_timed_cds):
    """With a start phase the lookup integrates what the controller's ``CDS.step`` does with
    4-tuples: the eye held by its gate, then the saccade, as the open-gate flow under the
    warped time, and the coupling's boost ``1 + lambda (1 - a)``. Sample for sample, segment
    paths (the table at the onset, integrated while the gate holds the eye, interpolated
    past its opening) and mid-reach rollouts stay within 3 % of the start distance of
    Algorithm 1's Euler sub-steps from the same phase (measured <= 2.5 %; Euler in warped time
    against Euler in real time), and arrive within a sample of them; the open-gate lookup is
    more than 10 % away from the gated reach (measured 126 %). Phase 1 is the open gate, as
    None is."""
    cds = human_timed_cds
    ref = model_references(cds)[0]
    look = EyeArmLookup(cds, ref, dt=0.04, horizon_s=8.0, eye_grid_px=480.0, eye_grid_n=33)
    rng = np.random.default_rng(3)
    worst, open_gap = 0.0, 0.0
    for _ in range(4):
        xi_e = np.clip(rng.normal(size=2) * 150.0, -400.0, 400.0)
        for phase in (0.0, 0.5, 0.9):
            for start, path in (
                (ref, look.segment_paths(xi_e[None], phase)[0]),
                (0.6 * ref, look.rollout(xi_e[None], 0.6 * ref[None], phase)[0]),
            ):
                euler, _ = predict_arm_path(cds, xi_e, start, 0.04, 8.0, phase=phase)
                n = min(len(euler), len(path))
                err = np.linalg.norm(euler[:n] - path[:n], axis=1).max() / np.linalg.norm(start)
                worst = max(worst, err)
                assert err <= 0.03, (phase, err)
                assert abs(len(euler) - len(path)) <= 1
        gated, _ = predict_arm_path(cds, xi_e, ref, 0.04, 8.0, phase=0.0)
        free = look.segment_paths(xi_e[None])[0]
        n = min(len(gated), len(free))
        gap = np.linalg.norm(gated[:n] - free[:n], axis=1).max() / np.linalg.norm(ref)
        open_gap = max(open_gap, gap)
    assert open_gap > 0.10, open_gap  # the phase matters: the bound above can fail
    # phase 1 (and None) is the open gate, in the lookup and in Algorithm 1's Euler steps
    e, a = np.array([[120.0, -60.0]]), np.array([0.7 * ref])
    for f in (
        lambda p: look.segment_paths(e, p)[0],
        lambda p: look.rollout(e, a, p)[0],
        lambda p: predict_arm_path(cds, e[0], a[0], 0.04, 8.0, phase=p)[0],
        lambda p: predict_arm_path(cds, e[0], a[0], 0.04, 8.0, integrator="multirate", phase=p)[0],
    ):
        np.testing.assert_array_equal(f(1.0), f(None))
    # many starts of the same eye state and phase are integrated once: the same paths
    both = look.segment_paths(np.repeat(e, 2, 0), 0.3)
    np.testing.assert_array_equal(both[0], both[1])
