"""The reduced iCub world: URDF rewrite, DoF, objects on the table, contacts, eye camera."""

from __future__ import annotations

import re

import numpy as np
import pytest
from _params import config, world_config
from scipy.spatial import ConvexHull

from sim.robot.camera import interaction_matrix, project
from sim.robot.collision_shapes import (
    COLLISION_LINKS,
    fitted_primitives,
    link_vertices,
    matrix_rpy,
    rpy_matrix,
)
from sim.robot.icub_model import (
    ACTIVE_JOINTS,
    FROZEN_JOINTS,
    icub_dir,
    reduced_urdf,
    rewrite_urdf_text,
)
from sim.robot.world import World


@pytest.fixture(scope="module")
def world():
    w = World(world_config())
    yield w
    w.close()


def test_rewrite_uses_primitive_collisions_and_fixes_unused_joints():
    root = icub_dir()
    text = rewrite_urdf_text((root / "full.urdf").read_text(), root)
    collisions = re.findall(r"<collision>.*?</collision>", text, flags=re.S)
    assert len(collisions) == len(COLLISION_LINKS)
    for c in collisions:  # primitives, or a single convex hull of an arm link's mesh
        assert "<box" in c or "<capsule" in c or re.search(r'filename="hull_r_\w+\.obj"', c), c
        assert "meshes/" not in c
    assert "<visual>" not in text  # no mesh to parse at every rebuild
    assert "package://" not in text
    movable = re.findall(r'<joint name="([^"]+)" type="revolute"', text)
    assert sorted(movable) == sorted(ACTIVE_JOINTS)
    assert not any(n.startswith(("l_hip", "l_shoulder", "r_knee", "l_hand")) for n in movable)
    assert not set(FROZEN_JOINTS) & set(movable)
    # the legs, the left arm and the head have no collision geometry at all
    for link in ("l_foot", "r_lower_leg", "l_hand", "l_forearm", "head", "r_eye"):
        block = re.search(rf'<link name="{link}">.*?</link>', text, flags=re.S).group(0)
        assert "<collision>" not in block, link


def test_rewrite_can_keep_the_vhacd_decompositions():
    root = icub_dir()
    text = rewrite_urdf_text((root / "full.urdf").read_text(), root, "vhacd", visuals=True)
    collisions = re.findall(r"<collision>.*?</collision>", text, flags=re.S)
    assert collisions
    assert all("meshes/vhacd/" in c and "meshes/visual/" not in c for c in collisions)
    assert "<visual>" in text
    with pytest.raises(ValueError, match="collision model"):
        rewrite_urdf_text(text, root, "spheres")


def test_primitives_enclose_their_link_meshes():
    """Each hull and box contains every vertex of its link's mesh; each capsule every vertex up
    to 3 mm (its round cross-section cuts the edges of the phalanx's square one) and is no
    wider than the phalanx (a fatter finger would touch obstacles the real one misses)."""
    root = icub_dir()
    text = (root / "full.urdf").read_text()
    links = {
        m.group(1): m.group(0)
        for m in re.finditer(r'<link name="([^"]+)">.*?</link>', text, flags=re.S)
    }
    for prim in fitted_primitives(text, root):
        v = link_vertices(links[prim.link], root)
        local = (v - np.asarray(prim.xyz)) @ rpy_matrix(prim.rpy)
        if prim.kind == "hull":
            eq = ConvexHull(np.asarray(prim.vertices)).equations
            assert np.all(v @ eq[:, :3].T + eq[:, 3] <= 1e-9), prim.link
            assert len(prim.vertices) < len(v)
        elif prim.kind == "box":
            half = np.asarray(prim.size) / 2.0
            assert np.all(np.abs(local) <= half + 1e-9), prim.link
        else:
            radius, length = prim.size
            z = np.clip(local[:, 2], -length / 2.0, length / 2.0)
            dist = np.linalg.norm(local - np.column_stack([0 * z, 0 * z, z]), axis=1)
            assert np.all(dist <= radius + 3e-3), prim.link
            assert radius <= 0.5 * np.ptp(local[:, :2], axis=0).max() + 1e-9, prim.link


def test_rpy_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi])
        np.testing.assert_allclose(
            rpy_matrix(matrix_rpy(rpy_matrix(rpy))), rpy_matrix(rpy), atol=1e-12
        )


def test_reduced_urdf_is_deterministic(tmp_path):
    a = reduced_urdf(tmp_path / "one")
    b = reduced_urdf(tmp_path / "one")
    c = reduced_urdf(tmp_path / "two")  # cold cache: written again, the same bytes
    assert a == b
    assert a.name == c.name and a.read_bytes() == c.read_bytes()
    hulls = re.findall(r'filename="(hull_[^"]+)"', a.read_text())
    assert hulls and all((c.parent / h).is_file() for h in hulls)


def test_world_has_the_task_dof_only(world):
    assert set(world.joints) == set(ACTIVE_JOINTS)
    assert len(world.joints) == 34
    assert world.n_constraints() == 0


def test_target_rests_on_the_table_and_moves_when_placed(world):
    world.reset((0.30, -0.05))
    world.step(20)
    p = world.object_position("target")
    expected_z = world.support_top + world.config.target.height / 2.0
    assert p[2] == pytest.approx(expected_z, abs=2e-3)
    assert world.touching("target", "table")
    assert world.object_tilt("target") < 0.01
    world.place_object("target", (0.25, -0.10))
    world.step(10)
    q = world.object_position("target")
    np.testing.assert_allclose(q[:2], (0.25, -0.10), atol=2e-3)
    assert world.hand_contacts("target") == set()


def test_a_low_3d_target_moves_the_table_a_high_one_stands_on_a_stand(world):
    """A target whose base is below ``table_height`` moves the table down to it; a higher one
    stands on its stand (the table stays, the obstacle gets a stand at the same height, and
    both stands follow their objects when these are placed again)."""
    h = world.config.target.height
    low = world.config.table_height + h / 2.0 - 0.03
    world.reset((0.28, -0.05, low))
    assert world.support_top == pytest.approx(low - h / 2.0)
    world.step(10)
    assert world.object_position("target")[2] == pytest.approx(low, abs=2e-3)
    assert world.touching("target", "table")
    high = world.config.table_height + h / 2.0 + 0.08
    world.reset((0.28, -0.05, high), obstacle_xyz=(0.25, 0.05))
    assert world.support_top == pytest.approx(high - h / 2.0)
    world.step(10)
    for name in ("target", "obstacle"):
        p = world.object_position(name)
        oc = world.config.target if name == "target" else world.config.obstacle
        assert p[2] == pytest.approx(world.support_top + oc.height / 2.0, abs=2e-3), name
        assert not world.touching(name, "table"), name  # 8 cm above it, on the stand
        stand = world.stands[name]
        assert world.min_distance(name, "table") > 0.07
        top = world.stand_top(name)
        np.testing.assert_allclose(top[:2], p[:2], atol=2e-3)
        assert top[2] == pytest.approx(p[2] - oc.height / 2.0, abs=2e-3), (name, stand)
    world.place_object("target", (0.22, -0.10))
    world.step(10)
    np.testing.assert_allclose(world.stand_top("target")[:2], (0.22, -0.10), atol=1e-6)
    np.testing.assert_allclose(world.object_position("target")[:2], (0.22, -0.10), atol=2e-3)
    too_high = world.config.table_height + h / 2.0 + world.config.stand_length + 0.01
    with pytest.raises(ValueError, match="stand_length"):
        world.reset((0.28, -0.05, too_high))


def test_the_obstacle_stand_counts_as_the_obstacle_the_target_stand_as_table(world):
    """The per-step contact read folds the obstacle's stand into the obstacle's contacts and
    the target's stand into the support's: each object is put 12 cm above the palm, so that its
    stand (alone) runs through the palm."""
    h = world.config.target.height
    high = world.config.table_height + h / 2.0 + 0.1
    for name, field, other in (
        ("obstacle", "obstacle_links", "table_links"),
        ("target", "table_links", "obstacle_links"),
    ):
        world.reset((0.28, -0.05, high), obstacle_xyz=(0.25, 0.05))
        world.place_object("obstacle" if name == "target" else "target", None)
        palm = world.palm_position()
        oc = world.config.target if name == "target" else world.config.obstacle
        world.place_object(name, (palm[0], palm[1], palm[2] + 0.12 + oc.height / 2.0))
        assert world.min_distance("robot", name) > 0.0, name  # the object itself is clear
        world.step()
        seen = getattr(world.step_contacts, field)
        assert seen and seen <= set(world.links), (name, seen)
        assert not getattr(world.step_contacts, other), name


def test_reset_without_rebuild_gives_the_rebuilt_home_posture(world):
    """The trial layouts read the home posture of a reset without a rebuild: after any motion
    it must be the rebuilt world's, bit for bit."""
    rng = np.random.default_rng(3)
    for target in rng.uniform((0.20, -0.13, 0.62), (0.35, 0.02, 0.77), size=(3, 3)):
        world.reset((0.30, -0.05, 0.70))
        world.set_hand(np.full(9, 0.7))
        for _ in range(30):  # move the arm, gaze and fingers away from home
            world.set_palm_target(world.palm_position() + np.array([0.004, 0.003, 0.002]))
            world.gaze_step(np.array([20.0, -10.0]))
            world.step()
        world.reset(target, rebuild=False)
        kept = (world.palm_position(), world.grasp_point(), world.reach_positions())
        world.reset(target, rebuild=True)
        fresh = (world.palm_position(), world.grasp_point(), world.reach_positions())
        for a, b in zip(kept, fresh, strict=True):
            assert a.tobytes() == b.tobytes()


def test_two_worlds_do_not_share_state(world):
    other = World(world_config())
    try:
        assert other.client != world.client
        world.reset((0.30, -0.05))
        other.reset((0.22, -0.10))
        assert not np.allclose(world.object_position("target"), other.object_position("target"))
    finally:
        other.close()


def test_projection_of_the_optical_axis_is_the_image_centre():
    cfg = world_config().camera
    rng = np.random.default_rng(0)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    pos = rng.normal(size=3)
    depths = np.array([0.3, 0.7, 1.5])
    pts = pos + depths[:, None] * rot[:, 2]
    uv, z = project(pts, pos, rot, cfg)
    np.testing.assert_allclose(uv, [[cfg.width / 2, cfg.height / 2]] * 3, atol=1e-9)
    np.testing.assert_allclose(z, depths)


def test_interaction_matrix_matches_finite_differences():
    rng = np.random.default_rng(1)
    cfg = world_config().camera
    p_cam = np.array([0.05, -0.03, 0.4])
    jac = interaction_matrix(p_cam, cfg.focal_px)
    twist = rng.normal(size=6) * 1e-6
    v, w = twist[:3], twist[3:]
    p_new = p_cam - v - np.cross(w, p_cam)  # point relative to the moved camera, 1 unit of time
    uv0, _ = project(p_cam, np.zeros(3), np.eye(3), cfg)
    uv1, _ = project(p_new, np.zeros(3), np.eye(3), cfg)
    np.testing.assert_allclose(uv1[0] - uv0[0], jac @ twist, rtol=1e-3, atol=1e-9)


def test_gaze_controller_foveates_the_target(world):
    world.reset((0.30, -0.05))
    e0 = np.linalg.norm(world.eye_retinal_error())
    for _ in range(90):
        world.gaze_step(-3.0 * world.eye_retinal_error())
        world.step()
    e1 = np.linalg.norm(world.eye_retinal_error())
    assert e0 > 20.0
    assert e1 < 0.15 * e0


def _drive(world: World, n: int) -> None:
    """Move the arm, gaze and fingers for ``n`` control steps."""
    for _ in range(n):
        world.set_palm_target(world.palm_position() + np.array([0.004, 0.003, -0.002]))
        world.gaze_step(np.array([20.0, -10.0]))
        world.step()


def test_still_block_hands_out_the_fresh_reads_and_forgets_them_on_change(world):
    """Inside World.still() each state is read once; the values are those of a fresh read,
    the results are copies, and a call that changes the simulation forgets them."""
    world.reset((0.30, -0.05, 0.70))
    world.set_hand(np.full(9, 0.5))
    _drive(world, 5)

    def reads():
        pos, rot = world.camera.pose()
        return (
            world.palm_position(),
            world.palm_rotation(),
            world.object_position("target"),
            world.hand_closure(),
            np.asarray(world.ik.all_positions()),
            pos,
            rot,
        )

    fresh = reads()
    with world.still():
        first = reads()
        first[0][:] = 0.0  # the caller's copy: the memo's stays intact
        again = reads()
        world.place_object("target", (0.25, -0.08))  # a change: read again
        moved = world.object_position("target")
    for a, b in zip(fresh[1:], again[1:], strict=True):
        assert a.tobytes() == b.tobytes()
    assert fresh[0].tobytes() == again[0].tobytes()
    np.testing.assert_allclose(moved[:2], (0.25, -0.08))
    _drive(world, 1)
    with world.still():  # after a step, the new state
        assert (
            world.palm_position().tobytes()
            == world.ik.palm_pose(world.ik.link_state())[0].tobytes()
        )
    assert not world._memo.active


def test_finger_motors_get_the_rate_limited_targets_until_the_goal(world):
    """Once the finger targets reach their goal, the skipped rate-limiter steps leave the
    targets sent to the motors as they were (bit for bit, step after step)."""
    world.reset((0.30, -0.05, 0.70))
    world.set_hand(np.full(9, 0.6))
    sent = []
    for _ in range(60):
        world.step()
        sent.append(list(world._hand_sent))
    goal = world._hand_goal[world._hand_cols].tolist()
    assert sent[-1] == goal  # reached (closing at hand_max_velocity takes < 1 s)
    assert world._hand_still
    k = sent.index(goal)
    assert all(s == goal for s in sent[k:])
    world.set_hand(np.full(9, 0.2))  # a new goal starts the rate limiter again
    world.step()
    assert not world._hand_still
    assert world._hand_sent != goal


def test_clearance_below_a_known_minimum_gives_the_same_minimum(world):
    """World.step(clearance_below=...) resolves the robot-obstacle distance only below the
    given value: a known minimum above the true one gives the same bits, below it inf."""
    target = (0.30, -0.05, 0.70)

    def run(below):
        world.reset(target, rebuild=True)
        world.place_object("obstacle", world.palm_position()[:2] + np.array([0.0, 0.06]))
        seen = []
        for _ in range(4):
            world.step(clearance_below=below)
            seen.append(world.step_contacts.obstacle_clearance)
        return seen

    full = run(np.inf)
    assert all(np.isfinite(full)) and min(full) > 0.0
    assert run(max(full) + 1e-3) == full
    assert run(min(full) - 1e-3) == [np.inf] * 4


def test_table_contacts_are_read_at_every_physics_step(world):
    """The robot on the table: nothing at home; the palm driven down into the table top is seen
    by the per-step contact read, with the links that touched it."""
    world.reset((0.30, -0.05))
    world.step(5)
    assert world.step_contacts.table_links == set() and world.step_contacts.n_table_steps == 0
    below = world.palm_position().copy()
    below[2] = world.support_top - 0.05
    steps = 0
    for _ in range(120):
        world.set_palm_target(below)
        world.step()
        steps += world.step_contacts.n_table_steps
        if world.step_contacts.table_links:
            break
    touched = world.step_contacts.table_links
    assert touched and touched <= set(world.links), touched
    assert 0 < steps <= world.step_contacts.n_physics_steps * 120


def test_the_arm_clearance_task_moves_the_forearm_off_an_obstacle_not_the_palm(world):
    """``avoid`` (the IK's arm-clearance task in the palm's null space): an obstacle 7 mm from
    the forearm is pushed to at least 1.5 cm (``avoid_clearance`` 3 cm) while the palm stays
    within 3 mm; without it the arm stays put. Kinematic: the joints are set, not simulated."""
    import pybullet as pb

    world.reset((0.30, -0.05, 0.70))
    for _ in range(60):
        world.set_palm_target(world.grasp_point())
        world.step()
    ik, c = world.ik, world.client
    forearm = np.array(pb.getLinkState(world.robot, world.links["r_forearm"], physicsClientId=c)[4])
    world.place_object("obstacle", (forearm[0], forearm[1] - 0.065, forearm[2]))
    obstacle = world.objects["obstacle"]
    q0, palm0, rot0 = world.reach_positions().copy(), world.palm_position(), world.palm_rotation()

    def set_joints(q):
        for j, v in zip(world._reach_idx, q, strict=True):
            pb.resetJointState(world.robot, j, v, physicsClientId=c)
        world._memo.clear()

    def arm_clearance():
        return min(
            p[8]
            for link in ik.arm_links
            for p in pb.getClosestPoints(world.robot, obstacle, 0.1, link, physicsClientId=c)
        )

    before = arm_clearance()
    assert 0.0 < before < 0.012
    for avoid, low, high in ((None, before - 1e-4, before + 1e-4), (obstacle, 0.015, 0.05)):
        set_joints(q0)
        q = q0.copy()
        for _ in range(80):
            q = ik.update(q, palm0, None, rot0, avoid)
            set_joints(q)
        assert low <= arm_clearance() <= high, avoid
        assert np.linalg.norm(world.palm_position() - palm0) < 0.003
    set_joints(q0)


def test_the_hand_guard_stops_the_hand_at_the_perceived_obstacle_and_only_there(world):
    """``guard_clearance`` (the IK's hand task, stacked with the palm's): a palm target 4 cm
    inside the *perceived* obstacle (:meth:`World.set_obstacle_estimate`, a body nothing
    collides with) leaves the hand links at least ~guard_clearance from it, while without the
    guard the hand goes into it; the guard reads the estimate, not the simulator's obstacle
    (parked). Kinematic: the joints are set, not simulated."""
    import pybullet as pb

    world.reset((0.30, -0.05, 0.70))
    for _ in range(60):
        world.set_palm_target(world.grasp_point())
        world.step()
    ik, c = world.ik, world.client
    assert ik.config.guard_clearance > 0.0 and ik.hand_links
    palm0, rot0 = world.palm_position(), world.palm_rotation()
    q0 = world.reach_positions().copy()
    radius = world.config.obstacle.radius
    est = palm0 + np.array([radius + 0.03, 0.0, 0.0])  # in front of the palm, along +x
    world.set_obstacle_estimate(est)
    assert not world.object_present("obstacle")
    ghost = world.obstacle_estimate
    goal = palm0 + np.array([0.07, 0.0, 0.0])  # 4 cm past the estimate's near surface

    def set_joints(q):
        for j, v in zip(world._reach_idx, q, strict=True):
            pb.resetJointState(world.robot, j, v, physicsClientId=c)
        world._memo.clear()

    def hand_clearance():
        pts = pb.getClosestPoints(world.robot, ghost, 0.2, physicsClientId=c)
        return min(p[8] for p in pts if p[3] in ik.hand_links)

    reached = {}
    for avoid in (None, ghost):
        set_joints(q0)
        q = q0.copy()
        for _ in range(120):
            q = ik.update(q, goal, None, rot0, avoid, arm=False)
            set_joints(q)
        reached[avoid is not None] = (hand_clearance(), world.palm_position())
    unguarded, guarded = reached[False][0], reached[True][0]
    assert unguarded < 0.0  # the hand in the obstacle without the guard
    assert guarded > 0.5 * ik.config.guard_clearance, guarded
    # the guard holds the palm back along the push only: it still moves toward the goal
    assert reached[True][1][0] - palm0[0] > 0.005
    world.set_obstacle_estimate(None)
    set_joints(q0)


def test_the_grasp_posture_puts_the_palm_at_the_grasp_point_and_leaves_the_robot_as_it_was(world):
    """:meth:`World.grasp_posture`: the palm IK iterated kinematically reaches the grasp point
    (within 2 mm, in the grasp rotation) from the home posture, and the robot's joints are the
    ones it had before; a goal out of the arm's reach raises."""
    world.reset((0.28, -0.06, 0.68))
    q_home, palm_home = world.reach_positions().copy(), world.palm_position()
    goal = world.grasp_point()
    assert np.linalg.norm(palm_home - goal) > 0.1  # the home palm is far from it
    q = world.grasp_posture()
    np.testing.assert_allclose(world.reach_positions(), q_home, atol=1e-9)
    with world.posed(q):
        assert np.linalg.norm(world.palm_position() - goal) <= 0.002
        rot = world.grasp_rotation(world.config.approach_yaw)
        assert np.linalg.norm(world.palm_rotation() - rot) < 0.1
    np.testing.assert_allclose(world.palm_position(), palm_home, atol=1e-9)
    world.reset((0.95, -0.06, 0.68))  # 95 cm in front of the robot
    with pytest.raises(RuntimeError, match="grasp posture"):
        world.grasp_posture()


def test_unknown_clearance_modes_are_errors(world):
    """``keep_clear`` of :meth:`World.set_palm_target` and ``arm_clearance`` of the controller
    name their known values."""
    from dataclasses import replace

    from sim.robot.controller import ControllerConfig
    from stages.validate import ValidateConfig

    world.reset((0.30, -0.05, 0.70))
    with pytest.raises(ValueError, match="'off', 'hand' or 'arm'"):
        world.set_palm_target(world.grasp_point(), keep_clear="sometimes")
    ccfg = config("validate", ValidateConfig).trial.controller
    assert isinstance(ccfg, ControllerConfig)
    with pytest.raises(ValueError, match="'off', 'grasp' or 'always'"):
        replace(ccfg, arm_clearance="sometimes")
