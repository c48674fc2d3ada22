"""Kinematics of the iCub's fingers for the finger DMPs: fingertips as functions of the closure.

The finger DMPs of Kroemer et al. (sections 2.1-2.2, 3.1) drive one *opening* per finger
(``1 - closure`` of the finger's motors, :mod:`sim.robot.hand`): index (motors
``index_proximal``, ``index_distal``), middle (``middle_*``) and ring-little (``ring_little``;
its fingertip is the mean of the ring and little tips). The detractor field and the
contact-plane goal need where a fingertip is for an opening, in the palm frame: origin at the
palm centre (:data:`sim.robot.ik.PALM_OFFSET`), axes those of the ``r_hand`` link (fingers along
``-x``, palm normal ``-y``, index-to-little ``-z``). :func:`hand_kinematics` samples it once from
the robot's URDF by forward kinematics (joints set kinematically, restored afterwards): the
fingertip is the far end of the distal phalanx, found by casting a ray back along the straight
finger onto its collision shape. The thumb stays unopposed during the approach and is not part
of the finger DMPs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike, NDArray

from sim.robot import hand as hand_map
from sim.robot.icub_model import HAND_JOINTS

#: the finger DMPs: name -> (motor indices of :data:`sim.robot.hand.HAND_MOTORS`, distal links)
FINGERS: dict[str, tuple[tuple[int, ...], tuple[str, ...]]] = {
    "index": ((3, 4), ("r_hand_index_3",)),
    "middle": ((5, 6), ("r_hand_middle_3",)),
    "ring_little": ((7,), ("r_hand_ring_3", "r_hand_little_3")),
}
FINGER_NAMES: tuple[str, ...] = tuple(FINGERS)


@dataclass(frozen=True)
class HandKinematics:
    """Fingertips and finger bases of the finger DMPs in the palm frame (module docstring).

    ``closures`` (n_grid,) increasing in [0, 1]; ``tips`` (n_grid, n_fingers, 3) m; ``bases``
    (n_fingers, 3) m, the proximal flexion joints.
    """

    closures: NDArray[np.float64]
    tips: NDArray[np.float64]
    bases: NDArray[np.float64]

    @property
    def n_fingers(self) -> int:
        return self.tips.shape[1]

    def fingertips(self, opening: ArrayLike) -> NDArray[np.float64]:
        """Fingertips (..., n_fingers, 3) in the palm frame for openings (..., n_fingers),
        linear between the sampled closures (openings outside [0, 1] are clipped)."""
        o = np.asarray(opening, dtype=float)
        c = np.clip(1.0 - o, self.closures[0], self.closures[-1])
        out = np.empty((*o.shape, 3))
        for f in range(self.n_fingers):
            for k in range(3):
                out[..., f, k] = np.interp(c[..., f], self.closures, self.tips[:, f, k])
        return out

    def to_world(self, points: NDArray, palm: NDArray, rotation: NDArray) -> NDArray:
        """Palm-frame points (..., 3) at a palm pose (centre (3,), ``r_hand`` axes (3, 3))."""
        return np.asarray(points) @ np.asarray(rotation).T + np.asarray(palm)

    def motor_closures(self, opening: ArrayLike, base: ArrayLike) -> NDArray[np.float64]:
        """The 9 motor closures (..., 9): ``base`` (9,) with each finger's motors at
        ``1 - opening`` (..., n_fingers), clipped to [0, 1]."""
        o = np.asarray(opening, dtype=float)
        q9 = np.broadcast_to(np.asarray(base, dtype=float), (*o.shape[:-1], 9)).copy()
        for f, (motors, _) in enumerate(FINGERS.values()):
            for m in motors:
                q9[..., m] = np.clip(1.0 - o[..., f], 0.0, 1.0)
        return q9


def _palm_frame(world) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return world.ik.palm_pose()


def _link_frame(world, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    s = pb.getLinkState(
        world.robot, world.links[name], computeForwardKinematics=True, physicsClientId=world.client
    )
    return np.asarray(s[4]), np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)


def _set_hand(world, q9: NDArray) -> None:
    idx = [world.joints[n].index for n in HAND_JOINTS]
    lo = np.array([world.joints[n].lower for n in HAND_JOINTS])
    hi = np.array([world.joints[n].upper for n in HAND_JOINTS])
    q = hand_map.motor_to_joints(hand_map.closure_to_motor(q9), lo, hi)
    for i, v in zip(idx, q, strict=True):
        pb.resetJointState(world.robot, i, float(v), 0.0, physicsClientId=world.client)


def _tip_offset(world, link: str) -> NDArray[np.float64]:
    """The far end of a straight finger's distal phalanx in its link frame (m)."""
    p3, r3 = _link_frame(world, link)
    p2, _ = _link_frame(world, link[:-1] + "2")
    d = (p3 - p2) / np.linalg.norm(p3 - p2)
    hit = pb.rayTest((p3 + 0.05 * d).tolist(), p3.tolist(), physicsClientId=world.client)[0]
    if hit[0] != world.robot or hit[1] != world.links[link]:
        raise RuntimeError(f"the ray along {link} missed it (hit body {hit[0]}, link {hit[1]})")
    return (np.asarray(hit[3]) - p3) @ r3


def hand_kinematics(world, n_grid: int) -> HandKinematics:
    """Sample the finger DMPs' fingertips on ``n_grid`` closures in [0, 1] (module docstring).

    ``world`` is a :class:`sim.robot.world.World`; its hand joints are set kinematically and
    restored, nothing is simulated."""
    if n_grid < 2:
        raise ValueError(f"n_grid must be >= 2, got {n_grid}")
    c = world.client
    idx = [world.joints[n].index for n in HAND_JOINTS]
    saved = [s[0] for s in pb.getJointStates(world.robot, idx, physicsClientId=c)]
    try:
        _set_hand(world, np.zeros(9))
        offsets = {ln: _tip_offset(world, ln) for _, links in FINGERS.values() for ln in links}
        palm, rot = _palm_frame(world)
        bases = np.array(
            [
                np.mean([_link_frame(world, ln[:-1] + "1")[0] for ln in links], axis=0)
                for _, links in FINGERS.values()
            ]
        )
        bases = (bases - palm) @ rot
        closures = np.linspace(0.0, 1.0, n_grid)
        tips = np.empty((n_grid, len(FINGERS), 3))
        for k, cl in enumerate(closures):
            q9 = np.zeros(9)
            for motors, _ in FINGERS.values():
                q9[list(motors)] = cl
            _set_hand(world, q9)
            palm, rot = _palm_frame(world)
            for f, (_, links) in enumerate(FINGERS.values()):
                pts = []
                for ln in links:
                    p, r = _link_frame(world, ln)
                    pts.append(p + r @ offsets[ln])
                tips[k, f] = (np.mean(pts, axis=0) - palm) @ rot
    finally:
        for i, v in zip(idx, saved, strict=True):
            pb.resetJointState(world.robot, i, float(v), 0.0, physicsClientId=c)
    return HandKinematics(closures, tips, bases)
