"""The simulated world: reduced iCub, table, target and obstacle cylinders (PyBullet DIRECT).

Frames and units
----------------
World frame: metres, radians, z up, origin on the ground plane right below the iCub root link
(pelvis); the robot faces +x and its right arm is on the -y side. The table is a static box whose
top is horizontal; objects are upright cylinders whose position is their centre (3D, world
frame). Objects stand on the support surface at ``World.support_top`` (m; the robot root is at
0.64 m): the table top, or the top of the stands under a high target; every position, also "on
the table", is reported in the world frame. Default workspace of the target centre: the 15 cm
cube x in [0.20, 0.35], y in [-0.13, 0.02], z in [0.62, 0.77]. A 3-vector target whose base is
above ``table_height`` stands on a stand (``support = "stands"``: a static column of the
object's own radius, one under the target and one under the obstacle, which therefore stand at
the same height as on a raised table) while the table stays at ``table_height``; below it, and
always with ``support = "table"``, the table itself is moved to the target's base. A raised
table reaches the height of the arm's elbow for the highest targets, and the forearm then rests
and drags on it (measured: 7 of 20 free trials, up to 0.86 s, stick-slip knocks).

Control (a controller-agnostic API for the CDS, one call of each per control step):
``set_palm_target(xyz, rest_q)`` (palm centre, world m; rest posture of the 4 rest joints, rad),
``set_hand(q9)`` (9 motor closures in [0, 1]), ``gaze_step(xi_e_dot)`` (desired retinal-error
rate, px/s), then ``step()`` (one control step = ``control_substeps`` physics steps of
``1 / physics_hz`` s). State: ``palm_position()``, ``arm_state()`` (``xi_a`` = palm minus
``grasp_point()``), ``eye_retinal_error()`` (``xi_e``, px), ``hand_closure()`` (measured q9).
By default the palm keeps the side-grasp orientation ``grasp_rotation(approach_yaw)``.
No constraint or weld ever holds an object: grasps are by contact friction only.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike, NDArray

from sim.robot import hand as hand_map
from sim.robot.camera import GAZE_JOINTS, CameraConfig, EyeCamera
from sim.robot.icub_model import (
    ACTIVE_JOINTS,
    ARM_JOINTS,
    HAND_DRIVEN_JOINTS,
    HAND_JOINTS,
    HAND_LINKS,
    REACH_JOINTS,
    TORSO_JOINTS,
    StateMemo,
    icub_dir,
    joint_table,
    link_table,
    reduced_urdf,
)
from sim.robot.ik import IKConfig, PalmIK

OBJECT_NAMES: tuple[str, ...] = ("target", "obstacle")


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (PyBullet's URDF loader) for the duration of the block."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured / replaced stdout
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


@dataclass(frozen=True)
class ObjectConfig:
    """An upright cylinder (m, kg; friction coefficients dimensionless)."""

    radius: float
    height: float
    mass: float
    lateral_friction: float
    spinning_friction: float
    rolling_friction: float
    rgba: tuple[float, float, float, float]


@dataclass
class StepContacts:
    """What the physics steps of the last :meth:`World.step` call saw (every physics step).

    ``obstacle_links``: robot links with a contact point on the obstacle (a point within
    Bullet's contact margin, about a millimetre, counts: conservative); ``obstacle_clearance``:
    the smallest robot-obstacle distance (m; negative = penetration; inf when nothing was within
    ``WorldConfig.clearance_range``); ``target_depth``: the deepest hand-target
    interpenetration (m, >= 0); ``table_links``: robot links touching the table, and
    ``n_table_steps`` the physics steps in which one did (the target's stand is part of the
    support and counts as table; the obstacle's stand counts as the obstacle).
    """

    obstacle_links: set[str] = field(default_factory=set)
    obstacle_clearance: float = math.inf
    target_depth: float = 0.0
    table_links: set[str] = field(default_factory=set)
    n_table_steps: int = 0
    n_physics_steps: int = 0


@dataclass(frozen=True)
class WorldConfig:
    """Everything tunable about the world (see module docstring for frames and units)."""

    physics_hz: float
    control_substeps: int
    #: constraint-solver iterations per physics step; each costs ~17 us per 34 motor rows
    #: plus the contacts (50 iterations: 1.3 ms per step, 20: 0.8 ms)
    solver_iterations: int
    robot_base_xyz: tuple[float, float, float]
    table_center_xy: tuple[float, float]
    table_size: tuple[float, float, float]
    table_height: float
    table_friction: float
    #: what a high 3-D target stands on: "stands" (the table stays at ``table_height``, a
    #: column under each object) or "table" (the table moved up to the target's base)
    support: Literal["table", "stands"]
    #: length of a stand column (m); at least the height of the workspace above the table
    stand_length: float
    target: ObjectConfig
    obstacle: ObjectConfig
    finger_friction: float
    torso_force: float
    arm_force: float
    #: finger motor torques (N m): weak, as on the iCub (tendon-driven phalanges). A held
    #: 50 g glass needs well under 1 N of grip; 0.3 / 0.5 N m squeezed it with some 200 N and
    #: drove the phalanges 5-19 mm into it; 0.02-0.03 no longer hold the open fingers' pose
    #: during a fast reach (the thumb sags onto its joint limit, the fingertips clip the glass:
    #: 2 of 20 free reaches at 0.04), 0.05 / 0.08 squeeze the glass out of the lifted hand (5 of
    #: 40 obstacle trials): the grasp is sensitive to these two numbers
    hand_force: float
    thumb_force: float
    head_force: float
    arm_position_gain: float
    hand_position_gain: float
    hand_max_velocity: float
    #: start posture (rad) of the REACH_JOINTS (torso pitch, roll, yaw, then the 7 arm joints)
    home_q: tuple[float, ...]
    #: start gaze (rad) of (eyes_tilt, eye pan, neck_pitch, neck_yaw): looking down at the table
    home_gaze: tuple[float, float, float, float]
    #: side power grasp: palm normal yaw (rad, from +x toward +y; pi/2 = palm facing the body
    #: midline, fingers forward), palm centre height above the target centre (m) and the gap
    #: between palm and cylinder surface (m)
    approach_yaw: float
    grasp_height: float
    grasp_gap: float
    ik: IKConfig
    camera: CameraConfig
    cache_dir: str | None
    #: robot model: "primitive" (capsule per phalanx, box palm, hulls and boxes on the arm and
    #: trunk, none on links that cannot touch anything; :mod:`sim.robot.collision_shapes`),
    #: "vhacd" (the shipped convex decompositions, several hundred hulls on the hand), or
    #: "shipped" (the package's ``full.urdf`` loaded with no change at all: 75 joints, visual
    #: meshes as collision meshes, touching the ground; a benchmark peer)
    collision_model: Literal["primitive", "vhacd", "shipped"]
    #: load the robot's visual meshes (only a rendered camera image needs them; parsing them
    #: takes most of the 1-2 s of a rebuild)
    visuals: bool
    #: robot-obstacle distances are resolved up to this range (m) at every physics step
    clearance_range: float
    #: error reduction of contacts (fraction of the penetration removed per physics step);
    #: Bullet's 0.2 lets the phalanges sink 3-6 mm into a held glass at 20 solver iterations,
    #: 0.8 keeps them mostly under 1 mm
    contact_erp: float


@functools.lru_cache(maxsize=64)
def _grasp_rotation(approach_yaw: float) -> NDArray[np.float64]:
    """:meth:`World.grasp_rotation`, computed once per yaw (every control step asks for it)."""
    n = np.array([np.cos(approach_yaw), np.sin(approach_yaw), 0.0])
    y_l = -n
    z_l = np.array([0.0, 0.0, 1.0])
    x_l = np.cross(y_l, z_l)
    return np.column_stack([x_l, y_l, z_l])


class World:
    """A PyBullet DIRECT world with the reduced iCub, a table, a target and an obstacle."""

    def __init__(self, config: WorldConfig) -> None:
        self.config = config
        self.client = pb.connect(pb.DIRECT)
        #: PyBullet state reads shared while the simulation stands still (:meth:`still`)
        self._memo = StateMemo()
        if self.config.collision_model == "shipped":
            self._urdf = str(icub_dir() / "full.urdf")
            # its mesh paths are package://iCub/...: found from the package's folder
            pb.setAdditionalSearchPath(str(icub_dir().parent), physicsClientId=self.client)
        else:
            cfg = self.config
            self._urdf = str(reduced_urdf(cfg.cache_dir, cfg.collision_model, cfg.visuals))
        self._build()
        self.reset(target_xyz=None, rebuild=False)

    def _build(self) -> None:
        """(Re)create every body in an empty simulation."""
        cfg = self.config
        c = self.client
        self._memo.clear()
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / cfg.physics_hz,
            numSolverIterations=cfg.solver_iterations,
            contactERP=cfg.contact_erp,
            physicsClientId=c,
        )
        self.dt = cfg.control_substeps / cfg.physics_hz
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
        self.ground = pb.createMultiBody(0, plane, physicsClientId=c)
        with _quiet_stdout():  # the URDF merger prints every merged link
            self.robot = pb.loadURDF(
                self._urdf,
                list(cfg.robot_base_xyz),
                pb.getQuaternionFromEuler((0.0, 0.0, np.pi)),
                useFixedBase=True,
                flags=pb.URDF_MERGE_FIXED_LINKS,
                physicsClientId=c,
            )
        self.joints = joint_table(self.robot, c)
        self.links = link_table(self.robot, c)
        # the robot stands on a fixed base above the ground: no contact search against the
        # ground plane (whose infinite bounding box overlaps every link)
        for link in self.links.values() if cfg.collision_model != "shipped" else ():
            pb.setCollisionFilterPair(self.ground, self.robot, -1, link, 0, physicsClientId=c)
        missing = [n for n in ACTIVE_JOINTS if n not in self.joints]
        if missing:
            raise RuntimeError(f"reduced iCub URDF lacks joints {missing}")
        self.hand_link_ids = {self.links[n]: n for n in HAND_LINKS}
        for link in self.hand_link_ids:
            pb.changeDynamics(
                self.robot, link, lateralFriction=cfg.finger_friction, physicsClientId=c
            )
        half = np.asarray(cfg.table_size) / 2.0
        tbox = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        tvis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=[0.6, 0.45, 0.3, 1], physicsClientId=c
        )
        self.table = pb.createMultiBody(0, tbox, tvis, [0, 0, 0], physicsClientId=c)
        pb.changeDynamics(self.table, -1, lateralFriction=cfg.table_friction, physicsClientId=c)
        self.objects = {
            "target": self._make_cylinder(cfg.target),
            "obstacle": self._make_cylinder(cfg.obstacle),
        }
        #: the static column under each object when the objects stand above the table
        self.stands = {
            "target": self._make_stand(cfg.target),
            "obstacle": self._make_stand(cfg.obstacle),
        }
        self._stands_used = False
        #: the obstacle as the robot perceives it (:meth:`set_obstacle_estimate`): a copy of its
        #: cylinder, extended down by a stand's length, that touches nothing (no collision
        #: group): the IK's distances to it are the robot's own knowledge, not the simulator's
        self.obstacle_estimate = self._make_estimate(cfg.obstacle)
        self._estimate_set = False
        memo = self._memo
        self.ik = PalmIK(self.robot, c, self.joints, self.links["r_hand"], cfg.ik, memo)
        self.ik.arm_links = tuple(
            self.links[n] for n in ("r_shoulder_3", "r_elbow_1", "r_forearm", "r_wrist_1")
        )
        self.ik.hand_links = frozenset(self.hand_link_ids)
        self.camera = EyeCamera(self.robot, c, self.joints, self.links["r_eye"], cfg.camera, memo)
        self._idx = {n: self.joints[n].index for n in ACTIVE_JOINTS}
        self._link_names = {v: k for k, v in self.links.items()}
        self._reach_idx = [self._idx[n] for n in REACH_JOINTS]
        self._reach_forces = [cfg.torso_force] * len(TORSO_JOINTS) + [cfg.arm_force] * len(
            ARM_JOINTS
        )
        self._reach_gains = [cfg.arm_position_gain] * len(REACH_JOINTS)
        self._head_idx = [self._idx[n] for n in GAZE_JOINTS]
        self._head_forces = [cfg.head_force] * len(self._head_idx)
        self._hand_idx = [self._idx[n] for n in HAND_DRIVEN_JOINTS]
        self._hand_cols = [HAND_JOINTS.index(n) for n in HAND_DRIVEN_JOINTS]
        self._hand_dofs = [self.ik.dof_indices.index(j) for j in self._hand_idx]
        self._hand_gains = [cfg.hand_position_gain] * len(HAND_DRIVEN_JOINTS)
        self._present = dict.fromkeys(OBJECT_NAMES, False)
        self.step_contacts = StepContacts()
        self._hand_forces = [
            cfg.thumb_force if "thumb" in n else cfg.hand_force for n in HAND_DRIVEN_JOINTS
        ]
        # frozen finger joints (fixed in the URDF) have the limits [0, 0]
        self._hand_lower = np.array(
            [self.joints[n].lower if n in self.joints else 0.0 for n in HAND_JOINTS]
        )
        self._hand_upper = np.array(
            [self.joints[n].upper if n in self.joints else 0.0 for n in HAND_JOINTS]
        )
        self._gaze_lower = self.camera.lower
        self._gaze_upper = self.camera.upper
        self.support_top = cfg.table_height
        for name in OBJECT_NAMES:
            self.place_object(name, None)

    # -- construction ---------------------------------------------------------------------------
    def _make_cylinder(self, oc: ObjectConfig) -> int:
        c = self.client
        col = pb.createCollisionShape(
            pb.GEOM_CYLINDER, radius=oc.radius, height=oc.height, physicsClientId=c
        )
        vis = pb.createVisualShape(
            pb.GEOM_CYLINDER,
            radius=oc.radius,
            length=oc.height,
            rgbaColor=list(oc.rgba),
            physicsClientId=c,
        )
        body = pb.createMultiBody(oc.mass, col, vis, [0, 0, -1], physicsClientId=c)
        pb.changeDynamics(
            body,
            -1,
            lateralFriction=oc.lateral_friction,
            spinningFriction=oc.spinning_friction,
            rollingFriction=oc.rolling_friction,
            physicsClientId=c,
        )
        return body

    def _make_stand(self, oc: ObjectConfig) -> int:
        c = self.client
        length = self.config.stand_length
        col = pb.createCollisionShape(
            pb.GEOM_CYLINDER, radius=oc.radius, height=length, physicsClientId=c
        )
        vis = pb.createVisualShape(
            pb.GEOM_CYLINDER, radius=oc.radius, length=length, rgbaColor=[0.35, 0.35, 0.38, 1],
            physicsClientId=c,
        )  # fmt: skip
        body = pb.createMultiBody(0, col, vis, [0, 0, -1], physicsClientId=c)
        pb.changeDynamics(body, -1, lateralFriction=self.config.table_friction, physicsClientId=c)
        return body

    def _make_estimate(self, oc: ObjectConfig) -> int:
        c = self.client
        col = pb.createCollisionShape(
            pb.GEOM_CYLINDER, radius=oc.radius, height=oc.height + self.config.stand_length,
            physicsClientId=c,
        )  # fmt: skip
        body = pb.createMultiBody(0, col, -1, [7.0, 0.0, -1.0], physicsClientId=c)
        pb.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=c)
        return body

    def set_obstacle_estimate(self, xyz: ArrayLike | None) -> None:
        """Where the robot believes the obstacle's centre is (world m), for the IK's clearance
        tasks (``set_palm_target(keep_clear=...)``); None: no obstacle known."""
        self._estimate_set = xyz is not None
        if xyz is None:
            pos = [7.0, 0.0, -1.0]
        else:
            p = np.asarray(xyz, dtype=float)
            pos = [p[0], p[1], p[2] - self.config.stand_length / 2.0]  # the top at the object's
        pb.resetBasePositionAndOrientation(
            self.obstacle_estimate, pos, [0, 0, 0, 1], physicsClientId=self.client
        )

    def close(self) -> None:
        """Disconnect the physics client."""
        if self.client >= 0 and pb.isConnected(physicsClientId=self.client):
            pb.disconnect(physicsClientId=self.client)
        self.client = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def still(self) -> Iterator[None]:
        """A block in which the simulation stands still (one control step's reads and
        commands, before :meth:`step`): the robot's link and joint states and the object poses
        are read from PyBullet once and handed out again, as the same values. Any call that
        changes the simulation (:meth:`step`, :meth:`reset`, :meth:`place_object`,
        :meth:`hand_points`) forgets them; PyBullet calls from outside the world must not be
        made inside the block. Nested blocks share the outer one's reads."""
        memo = self._memo
        if memo.active:
            yield
            return
        memo.start()
        try:
            yield
        finally:
            memo.stop()

    # -- reset ------------------------------------------------------------------------------------
    def reset(
        self,
        target_xyz: ArrayLike | None,
        obstacle_xyz: ArrayLike | None = None,
        table_height: float | None = None,
        settle_steps: int = 20,
        rebuild: bool = True,
    ) -> None:
        """Robot to the home posture, table and objects placed, commands cleared.

        ``target_xyz`` / ``obstacle_xyz``: (x, y) on the support or (x, y, z) cylinder centres
        (world, m); with a 3-vector for the target, the support top is ``z - height / 2`` so
        that the target stands on it (a 3-D workspace; on stands or a moved table, module
        docstring). ``table_height`` (m): the support top when the target is not a 3-vector.
        None parks the object away from the scene (below the ground plane, frozen).
        ``rebuild`` recreates the simulation from scratch (about 1 s) so that a trial never
        depends on the trials before it (PyBullet's saveState / restoreState does not restore
        the contact-pair cache order).
        """
        cfg = self.config
        c = self.client
        self._memo.clear()
        if rebuild:
            self._build()
        if cfg.support not in ("table", "stands"):
            raise ValueError(f"support must be 'table' or 'stands', got {cfg.support!r}")
        on_stands = False
        if target_xyz is not None and len(target_xyz) == 3:
            table_height = float(target_xyz[2]) - cfg.target.height / 2.0
            on_stands = cfg.support == "stands" and table_height > cfg.table_height
        self.support_top = cfg.table_height if table_height is None else float(table_height)
        if on_stands and self.support_top - cfg.table_height > cfg.stand_length:
            raise ValueError(
                f"a target at z = {float(target_xyz[2]):.3f} m stands "
                f"{self.support_top - cfg.table_height:.3f} m above the table: longer than "
                f"stand_length ({cfg.stand_length} m)"
            )
        self._stands_used = on_stands
        table_top = cfg.table_height if on_stands else self.support_top
        tz = table_top - cfg.table_size[2] / 2.0
        pb.resetBasePositionAndOrientation(
            self.table, [*cfg.table_center_xy, tz], [0, 0, 0, 1], physicsClientId=c
        )
        for name, xyz in (("target", target_xyz), ("obstacle", obstacle_xyz)):
            self.place_object(name, xyz)
        self.set_obstacle_estimate(None)
        for k, n in enumerate(REACH_JOINTS):
            pb.resetJointState(self.robot, self._idx[n], cfg.home_q[k], 0.0, physicsClientId=c)
        for n in HAND_DRIVEN_JOINTS + GAZE_JOINTS:
            pb.resetJointState(self.robot, self._idx[n], 0.0, 0.0, physicsClientId=c)
        self.q_gaze = np.asarray(cfg.home_gaze, dtype=float).copy()
        for n, q in zip(GAZE_JOINTS, self.q_gaze, strict=True):
            pb.resetJointState(self.robot, self._idx[n], q, 0.0, physicsClientId=c)
        self.q_reach = np.asarray(cfg.home_q, dtype=float).copy()
        self.q9 = hand_map.OPEN.copy()
        self.time = 0.0
        self.n_steps = 0
        self._hand_q = self._hand_targets()
        self._hand_goal = self._hand_q
        self._hand_goal_of = self.q9.tobytes()  # the closures _hand_goal was computed from
        self._hand_sent: list[float] | None = None  # the finger targets last sent to the motors
        self._hand_still = False  # the finger targets reached _hand_goal and were sent
        self.step_contacts = StepContacts()
        for k, n in zip(self._hand_cols, HAND_DRIVEN_JOINTS, strict=True):
            pb.resetJointState(self.robot, self._idx[n], self._hand_q[k], 0.0, physicsClientId=c)
        for _ in range(settle_steps):
            self._apply_motors()
            pb.stepSimulation(physicsClientId=c)

    def place_object(self, name: str, xyz: ArrayLike | None) -> None:
        """Put an object at ``xyz`` (centre, world m; 2-vector = standing on the support), at
        rest; on stands, its stand moves under it.

        None parks it below the ground, out of reach. Used for perturbations (object jumps).
        """
        body = self.objects[name]
        stand = self.stands.get(name)
        oc = self.config.target if name == "target" else self.config.obstacle
        self._memo.clear()
        self._present[name] = xyz is not None
        if xyz is None:
            pos = [5.0 + OBJECT_NAMES.index(name), 0.0, -1.0]
            pb.resetBasePositionAndOrientation(body, pos, [0, 0, 0, 1], physicsClientId=self.client)
            pb.changeDynamics(body, -1, mass=0.0, physicsClientId=self.client)
        else:
            p = np.asarray(xyz, dtype=float)
            z = self.support_top + oc.height / 2.0 + 1e-4 if len(p) == 2 else p[2]
            pb.changeDynamics(body, -1, mass=oc.mass, physicsClientId=self.client)
            pb.resetBasePositionAndOrientation(
                body, [p[0], p[1], z], [0, 0, 0, 1], physicsClientId=self.client
            )
        if stand is not None:
            if xyz is None or not self._stands_used:
                spos = [5.0 + OBJECT_NAMES.index(name), 1.0, -1.0]
            else:
                top = self.support_top if len(p) == 2 else z - oc.height / 2.0
                spos = [p[0], p[1], top - self.config.stand_length / 2.0]
            pb.resetBasePositionAndOrientation(
                stand, spos, [0, 0, 0, 1], physicsClientId=self.client
            )
        pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    move_object = place_object

    def stand_top(self, name: str) -> NDArray[np.float64]:
        """Centre of the top face of object ``name``'s stand (3,), world m."""
        pos, _ = self._base_pose(self.stands[name])
        return np.array([pos[0], pos[1], pos[2] + self.config.stand_length / 2.0])

    # -- commands -----------------------------------------------------------------------------
    def set_palm_target(
        self,
        xyz: ArrayLike,
        rest_q: ArrayLike | None = None,
        rotation: ArrayLike | str | None = "grasp",
        keep_clear: str = "hand",
    ) -> None:
        """One IK step toward palm centre ``xyz`` (world, m); see :class:`sim.robot.ik.PalmIK`.

        ``keep_clear``: with an obstacle estimate set (:meth:`set_obstacle_estimate`), "hand"
        keeps the hand the IK's ``guard_clearance`` from it, "arm" also keeps the arm
        ``avoid_clearance`` from it in the palm task's null space; "off" neither.

        ``rest_q``: (4,) rest posture of (torso pitch, torso yaw, shoulder roll, shoulder pitch),
        rad, or None. ``rotation``: (3, 3) desired ``r_hand`` frame, ``"grasp"`` (default) for
        :meth:`grasp_rotation` at the configured ``approach_yaw``, or None for position only.
        """
        if isinstance(rotation, str):
            if rotation != "grasp":
                raise ValueError(
                    f"rotation must be a 3x3 matrix, 'grasp' or None, not {rotation!r}"
                )
            rotation = _grasp_rotation(float(self.config.approach_yaw))  # read only: no copy
        if keep_clear not in ("off", "hand", "arm"):
            raise ValueError(f"keep_clear must be 'off', 'hand' or 'arm', not {keep_clear!r}")
        avoid = self.obstacle_estimate if keep_clear != "off" and self._estimate_set else None
        self.q_reach = self.ik.update(
            self.q_reach, xyz, rest_q, rotation, avoid, arm=keep_clear == "arm"
        )

    def set_hand(self, q9: ArrayLike, closure: bool = True) -> None:
        """Command the 9 hand motors: closures in [0, 1] (default) or motor angles (rad)."""
        q = np.asarray(q9, dtype=float)
        self.q9 = np.minimum(np.maximum(q, 0.0), 1.0) if closure else hand_map.motor_to_closure(q)

    def gaze_step(self, xi_e_dot: ArrayLike, point: ArrayLike | None = None) -> None:
        """Move eyes + neck so that the retinal error of ``point`` (default: the target
        centre) changes at ``xi_e_dot`` (2,) px/s during the next control step."""
        p = self.object_position("target") if point is None else np.asarray(point, dtype=float)
        qd = self.camera.gaze_velocity(p, xi_e_dot)
        q = np.maximum(self.q_gaze + qd * self.dt, self._gaze_lower)
        self.q_gaze = np.minimum(q, self._gaze_upper)

    # -- stepping -------------------------------------------------------------------------------
    def _hand_targets(self) -> NDArray[np.float64]:
        motor = hand_map.closure_to_motor(self.q9)
        return hand_map.motor_to_joints(motor, self._hand_lower, self._hand_upper)

    def _apply_motors(self, arm_and_head: bool = True) -> None:
        """Send the motor targets; the arm and head targets only change once per control step
        (``arm_and_head=False`` sends the rate-limited finger targets alone)."""
        cfg = self.config
        c = self.client
        if arm_and_head:
            pb.setJointMotorControlArray(
                self.robot,
                self._reach_idx,
                pb.POSITION_CONTROL,
                targetPositions=self.q_reach.tolist(),
                forces=self._reach_forces,
                positionGains=self._reach_gains,
                physicsClientId=c,
            )
            g = self.q_gaze
            pb.setJointMotorControlArray(
                self.robot,
                self._head_idx,
                pb.POSITION_CONTROL,
                targetPositions=g.tolist(),
                forces=self._head_forces,
                physicsClientId=c,
            )
            q9 = self.q9.tobytes()
            if q9 != self._hand_goal_of:  # the same closures give the same joint targets
                self._hand_goal = self._hand_targets()
                self._hand_goal_of = q9
                self._hand_still = False
        if self._hand_still:  # at the goal and sent: the step below would change nothing
            return
        # fingers: a rate-limited target so that closing is slow and contacts stop it
        # (np.minimum / np.maximum: np.clip's result without its Python overhead)
        step = cfg.hand_max_velocity / cfg.physics_hz
        d = np.minimum(np.maximum(self._hand_goal - self._hand_q, -step), step)
        self._hand_q = self._hand_q + d
        targets = self._hand_q[self._hand_cols].tolist()
        if targets != self._hand_sent:  # else the motors hold these targets already
            self._hand_sent = targets
            pb.setJointMotorControlArray(
                self.robot,
                self._hand_idx,
                pb.POSITION_CONTROL,
                targetPositions=targets,
                forces=self._hand_forces,
                positionGains=self._hand_gains,
                physicsClientId=c,
            )
        # d == 0 (exactly +0.0: the goal reached) leaves _hand_q as it is from now on
        self._hand_still = not d.any()

    def step(self, n: int = 1, clearance_below: float = math.inf) -> None:
        """Advance ``n`` control steps (each ``control_substeps`` physics steps).

        After every physics step the contacts that decide a trial are read
        (:attr:`step_contacts`: robot links touching the obstacle or the table, the
        robot-obstacle clearance, the deepest hand-target penetration), so that a touch shorter
        than a control step is not missed. ``clearance_below`` (m): the smallest clearance the
        caller has seen already; distances are then only resolved below it (the clearance
        reported is inf when it was not undercut), which spares the narrow phase the links
        farther away.
        """
        self._memo.clear()
        acc = StepContacts()
        for _ in range(n):
            for k in range(self.config.control_substeps):
                self._apply_motors(arm_and_head=k == 0)
                pb.stepSimulation(physicsClientId=self.client)
                self._watch_contacts(acc, clearance_below)
            self.time += self.dt
            self.n_steps += 1
        self.step_contacts = acc

    def _watch_contacts(self, acc: StepContacts, clearance_below: float = math.inf) -> None:
        """Fold this physics step's obstacle, target and table contacts into ``acc``.

        The robot-obstacle distances are asked for only up to the smallest one known (this
        control step's, ``clearance_below``, ``clearance_range``): a distance above it cannot
        lower the minimum, and Bullet's GJK gives a pair closer than the limit the same value
        whatever the limit (its only use of the limit is an early exit for pairs proven
        farther apart than it), so the minimum is the same bits as with the full range."""
        c, robot = self.client, self.robot
        acc.n_physics_steps += 1
        if self._present["obstacle"]:
            body = self.objects["obstacle"]
            pts = pb.getContactPoints(robot, body, physicsClientId=c)
            if pts:
                acc.obstacle_links |= {self._link_names[p[3]] for p in pts}
                near = pts
            else:
                known = min(acc.obstacle_clearance, clearance_below, self.config.clearance_range)
                near = pb.getClosestPoints(robot, body, max(known, 0.0), physicsClientId=c)
            if near:
                acc.obstacle_clearance = min(acc.obstacle_clearance, min(p[8] for p in near))
        if self._present["target"]:
            pts = pb.getContactPoints(robot, self.objects["target"], physicsClientId=c)
            depth = [-p[8] for p in pts if p[3] in self.hand_link_ids]
            if depth:
                acc.target_depth = max(acc.target_depth, max(depth))
        if self._stands_used and self._present["obstacle"]:
            pts = pb.getContactPoints(robot, self.stands["obstacle"], physicsClientId=c)
            acc.obstacle_links |= {self._link_names[p[3]] for p in pts}
        pts = pb.getContactPoints(robot, self.table, physicsClientId=c)
        if self._stands_used:
            pts = pts + pb.getContactPoints(robot, self.stands["target"], physicsClientId=c)
        if pts:
            acc.table_links |= {self._link_names[p[3]] for p in pts}
            acc.n_table_steps += 1

    # -- state ----------------------------------------------------------------------------------
    def palm_position(self) -> NDArray[np.float64]:
        """Palm centre (3,), world frame, m."""
        return self.ik.palm_pose()[0]

    def palm_rotation(self) -> NDArray[np.float64]:
        """``r_hand`` frame axes (3, 3, columns), world frame; palm normal = -column 1."""
        return self.ik.palm_pose()[1]

    def object_position(self, name: str) -> NDArray[np.float64]:
        """Centre of object ``name`` (3,), world frame, m."""
        body = self.objects[name]
        pos, _ = self._memo.get(("base", body), functools.partial(self._base_pose, body))
        return np.asarray(pos)

    def _base_pose(self, body: int):
        return pb.getBasePositionAndOrientation(body, physicsClientId=self.client)

    def object_tilt(self, name: str) -> float:
        """Angle (rad) between the object's axis and the vertical."""
        body = self.objects[name]
        _, quat = self._memo.get(("base", body), functools.partial(self._base_pose, body))
        rot = np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        return float(np.arccos(np.clip(rot[2, 2], -1.0, 1.0)))

    def eye_retinal_error(self, point: ArrayLike | None = None) -> NDArray[np.float64]:
        """``xi_e`` (2,): target (or ``point``) projection minus image centre, px."""
        p = self.object_position("target") if point is None else point
        return self.camera.retinal_error(p)

    def hand_closure(self) -> NDArray[np.float64]:
        """Measured 9 hand motor closures (least squares from the 20 finger joints)."""
        q = np.zeros(len(HAND_JOINTS))
        if self._memo.active:  # the joint positions the IK and gaze have read already
            q_all = self.ik.all_positions()
            q[self._hand_cols] = [q_all[k] for k in self._hand_dofs]
        else:
            states = pb.getJointStates(self.robot, self._hand_idx, physicsClientId=self.client)
            q[self._hand_cols] = [s[0] for s in states]
        return hand_map.motor_to_closure(hand_map.joints_to_motor(q))

    def reach_positions(self) -> NDArray[np.float64]:
        """Measured REACH_JOINTS angles (10,), rad."""
        return self.ik.measured()

    # -- contacts -------------------------------------------------------------------------------
    def object_present(self, name: str) -> bool:
        """Whether object ``name`` is in the scene (placed, not parked)."""
        return self._present[name]

    def contact_links(self, name: str) -> set[str]:
        """Names of robot links touching object ``name`` (``"table"`` for the table) now."""
        body = self.table if name == "table" else self.objects[name]
        pts = pb.getContactPoints(self.robot, body, physicsClientId=self.client)
        return {self._link_names[p[3]] for p in pts}

    def hand_contacts(self, name: str) -> set[str]:
        """Hand links (palm, finger segments) touching object ``name``."""
        return {n for n in self.contact_links(name) if n in HAND_LINKS}

    def robot_contacts(self, name: str) -> list[tuple[str, float, float]]:
        """Contacts of the robot with ``name``: (link, signed distance m, normal force N)."""
        body = self.table if name == "table" else self.objects[name]
        pts = pb.getContactPoints(self.robot, body, physicsClientId=self.client)
        return [(self._link_names[p[3]], float(p[8]), float(p[9])) for p in pts]

    def touching(self, a: str, b: str) -> bool:
        """Whether bodies ``a`` and ``b`` ("target", "obstacle", "table", "robot") touch."""
        bodies = {**self.objects, "table": self.table, "robot": self.robot}
        pts = pb.getContactPoints(bodies[a], bodies[b], physicsClientId=self.client)
        return len(pts) > 0

    def min_distance(self, a: str, b: str, max_distance: float = 0.5) -> float:
        """Smallest distance (m) between bodies ``a`` and ``b`` (negative = penetration)."""
        bodies = {**self.objects, "table": self.table, "robot": self.robot}
        pts = pb.getClosestPoints(bodies[a], bodies[b], max_distance, physicsClientId=self.client)
        return min((p[8] for p in pts), default=max_distance)

    def n_constraints(self) -> int:
        """Number of user constraints in the world (always 0: no welds)."""
        return pb.getNumConstraints(physicsClientId=self.client)

    def _set_joints(self, indices: list[int], q: ArrayLike) -> None:
        for j, v in zip(indices, np.asarray(q, dtype=float), strict=True):
            pb.resetJointState(self.robot, j, float(v), 0.0, physicsClientId=self.client)
        self._memo.clear()

    @contextlib.contextmanager
    def _joints_set(self, indices: list[int], q: ArrayLike) -> Iterator[None]:
        """Joints ``indices`` set to ``q`` (rad, at rest) inside the block; their positions and
        velocities restored after it, so the simulation goes on as before."""
        saved = pb.getJointStates(self.robot, indices, physicsClientId=self.client)
        try:
            self._set_joints(indices, q)
            yield
        finally:
            for j, st in zip(indices, saved, strict=True):
                pb.resetJointState(self.robot, j, st[0], st[1], physicsClientId=self.client)
            self._memo.clear()

    def posed(self, q_reach: ArrayLike) -> contextlib.AbstractContextManager[None]:
        """The arm and torso set to ``q_reach`` (REACH_JOINTS, rad) inside the block, for
        kinematic queries (distances); positions and velocities restored after it."""
        return self._joints_set(self._reach_idx, q_reach)

    def grasp_posture(self, iterations: int = 150, tol: float = 0.002) -> NDArray[np.float64]:
        """REACH_JOINTS (10,) that put the palm at :meth:`grasp_point` in the grasp rotation:
        the palm IK iterated kinematically from the current posture (the robot's own geometry,
        no learned model); the robot is left as it was. Raises when the palm stays farther
        than ``tol`` (m) from the grasp point."""
        goal = self.grasp_point()
        rot = _grasp_rotation(float(self.config.approach_yaw))
        q = self.reach_positions()
        with self.posed(q):
            for _ in range(iterations):
                err = float(np.linalg.norm(self.palm_position() - goal))
                if err <= tol:
                    return q
                q = self.ik.update(q, goal, None, rot)
                self._set_joints(self._reach_idx, q)
            err = float(np.linalg.norm(self.palm_position() - goal))
        if err > tol:
            raise RuntimeError(f"the grasp posture's palm stays {err * 1e3:.1f} mm from the goal")
        return q

    # -- grasp geometry -----------------------------------------------------------------------
    @staticmethod
    def grasp_rotation(approach_yaw: float) -> NDArray[np.float64]:
        """``r_hand`` frame for a side power grasp of an upright cylinder.

        Palm normal horizontal at yaw ``approach_yaw`` (rad, from +x toward +y), index finger
        on top (hand ``+z`` = world up), fingers pointing along palm-normal x up.
        """
        return _grasp_rotation(float(approach_yaw)).copy()

    def grasp_point(
        self,
        approach_yaw: float | None = None,
        centre: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Palm centre goal (world, m) for grasping the target: against the cylinder surface
        (plus ``grasp_gap``) on the side the palm normal comes from, ``grasp_height`` above the
        target centre. ``centre`` overrides the target's actual centre; ``approach_yaw``
        defaults to the configured one. The CDS arm state is ``xi_a = palm - grasp_point``."""
        cfg = self.config
        yaw = cfg.approach_yaw if approach_yaw is None else approach_yaw
        c = self.object_position("target") if centre is None else np.asarray(centre, float)
        n = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return c - n * (cfg.target.radius + cfg.grasp_gap) + np.array([0.0, 0.0, cfg.grasp_height])

    def hand_points(self, q9: ArrayLike, spacing: float = 0.005) -> NDArray[np.float64]:
        """Points (n, 3) on the collision shapes of the hand links and the wrist with the hand
        at closures ``q9`` (9,), relative to the palm centre, in world axes with the palm at
        the grasp orientation (m; the planner's hand extent, :mod:`sim.robot.hand_extent`).

        Capsules are sampled every ``spacing`` along their axis, each sample with the points
        of its sphere on the three axes; boxes by their corners, hulls by their vertices. The
        finger joints are set to the closure for the computation and restored (state and
        velocity), so the simulation goes on as before; the result is cached per closure.
        """
        key = tuple(round(float(v), 9) for v in np.asarray(q9, dtype=float))
        cache = self.__dict__.setdefault("_hand_points", {})
        if key in cache:
            return cache[key].copy()
        self._memo.clear()  # the finger joints are moved and put back
        if self.config.collision_model != "primitive":
            raise ValueError("hand_points needs the primitive collision model")
        from sim.robot.collision_shapes import HAND_EXTENT_LINKS, primitive_points

        c, body = self.client, self.robot
        motor = hand_map.closure_to_motor(np.clip(np.asarray(q9, dtype=float), 0.0, 1.0))
        q = hand_map.motor_to_joints(motor, self._hand_lower, self._hand_upper)
        links = [self.links[n] for n in HAND_EXTENT_LINKS]
        with self._joints_set(self._hand_idx, np.asarray(q)[self._hand_cols]):
            states = pb.getLinkStates(body, links, computeForwardKinematics=True, physicsClientId=c)
        palm, rot = self.ik.palm_pose()
        to_grasp = self.grasp_rotation(self.config.approach_yaw) @ rot.T  # palm -> grasp frame
        pts = []
        for name, st in zip(HAND_EXTENT_LINKS, states, strict=True):
            r = np.array(pb.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            local = primitive_points(name, spacing)
            pts.append((np.asarray(st[4]) + local @ r.T - palm) @ to_grasp.T)
        out = np.vstack(pts)
        cache[key] = out
        return out.copy()

    def arm_state(self) -> NDArray[np.float64]:
        """``xi_a`` (3,): palm centre minus the grasp point (world, m)."""
        return self.palm_position() - self.grasp_point()
