"""Cartesian control of the palm centre: damped-least-squares IK with a rest-posture null space.

One call of :meth:`PalmIK.update` is one control step. With the task error ``e`` (palm position,
and optionally palm orientation, world frame) and the Jacobian ``J`` of the palm centre w.r.t. the
torso + right-arm joints (PyBullet ``calculateJacobian`` at the measured state),

    dq = J^T (J J^T + lambda^2 I)^-1 (K e)  +  (I - J^+ J) K_n S^T (q_rest - S q)

where ``S`` selects the four rest joints of the paper (section IV.B.3: torso pitch, torso yaw,
shoulder abduction ``r_shoulder_roll`` and flexion ``r_shoulder_pitch``) and ``q_rest`` is the
rest posture (e.g. the posterior mean of P(q | x)). The command is integrated,
``q_cmd <- clip(q_cmd + dq)``, so a gravity sag of the position servos is removed by the outer
Cartesian loop. Per-step joint displacement is limited to ``max_dq`` (rad) and the command may
lead the measured joints by at most ``max_lead`` (rad, anti wind-up when the arm is blocked).

Clearance from an obstacle (``avoid``, the robot's estimate of it: a body nothing collides with,
:meth:`sim.robot.world.World.set_obstacle_estimate`): every hand link nearer than
``guard_clearance`` adds a row ``n^T J_c`` (contact normal ``n``, Jacobian ``J_c`` of its closest
point) with the error ``guard_gain (guard_clearance - d)`` to the task, weighted by
``guard_weight``, so the palm waits at the boundary rather than touch the obstacle (a safety
layer under the plan, which keeps ``hand_clearance`` where its forward model is right); every
arm link nearer than ``avoid_clearance`` is pushed out in the palm task's null space.

Frames: world frame, metres; the palm centre is a fixed point of the ``r_hand`` link frame
(:data:`PALM_OFFSET`), the palm normal is the ``-y`` axis of that frame, the fingers point along
``-x`` and the index-to-little axis is ``-z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike, NDArray

from sim.robot.icub_model import REACH_JOINTS, REST_JOINTS, JointInfo, LinkJoints

#: Palm centre in the ``r_hand`` link frame (m): on the palm surface, between the finger bases
#: and the wrist.
PALM_OFFSET: NDArray[np.float64] = np.array([-0.070, -0.009, 0.015])

#: identity matrices by size (read only), built once instead of at every control step
_EYE: dict[int, NDArray[np.float64]] = {n: np.eye(n) for n in (3, 6, len(REACH_JOINTS))}
for _m in _EYE.values():
    _m.flags.writeable = False


def _eye(n: int) -> NDArray[np.float64]:
    """Identity (n, n), from :data:`_EYE` when it has that size."""
    return _EYE[n] if n in _EYE else np.eye(n)


@dataclass(frozen=True)
class IKConfig:
    """Gains of the palm IK (units: 1/control step for gains, rad for damping and limits)."""

    gain: float
    orientation_gain: float
    orientation_weight: float
    damping: float
    null_gain: float
    max_dq: float
    max_lead: float
    #: the arm (upper arm, elbow, forearm, wrist) is kept this far from the body given to
    #: :meth:`PalmIK.update` as ``avoid`` (m; the obstacle): nearer, a task in the palm's null
    #: space moves each link's closest point along the contact normal by ``avoid_gain`` of
    #: its shortfall per step
    avoid_clearance: float = 0.0
    avoid_gain: float = 0.0
    #: the hand (``r_hand`` and the finger links) is kept this far from ``avoid`` (m): nearer,
    #: each link's closest point moves along the contact normal by ``guard_gain`` of its
    #: shortfall per step, a task stacked with the palm's at ``guard_weight`` (so it wins: the
    #: palm waits at the obstacle's boundary rather than touch it); 0 switches it off
    guard_clearance: float = 0.0
    guard_gain: float = 0.0
    guard_weight: float = 10.0


def rotation_error(r_current: NDArray[np.float64], r_target: NDArray[np.float64]) -> NDArray:
    """Axis-angle vector (rad, world frame) rotating ``r_current`` onto ``r_target`` (3x3 each)."""
    r_err = r_target @ r_current.T
    cos_angle = min(max((float(np.trace(r_err)) - 1.0) / 2.0, -1.0), 1.0)
    angle = float(np.arccos(cos_angle))
    e = r_err.tolist()
    axis = np.array([e[2][1] - e[1][2], e[0][2] - e[2][0], e[1][0] - e[0][1]])
    s = math.sqrt(float(axis @ axis))  # np.linalg.norm of a vector, without its overhead
    if s < 1e-9:
        if angle < 1e-6:
            return np.zeros(3)
        # 180 degrees: axis from the symmetric part
        _, v = np.linalg.eigh(r_err + r_err.T)
        return angle * v[:, -1]
    return angle * axis / s


class PalmIK(LinkJoints):
    """Damped-least-squares palm controller on torso + right arm for one PyBullet body.

    Parameters
    ----------
    body, client : PyBullet body and physics client ids.
    joints : movable joints by name (from :func:`sim.robot.icub_model.joint_table`).
    link : link index of ``r_hand``.
    config : gains.
    """

    names = REACH_JOINTS
    config: IKConfig
    #: link indices of the upper arm, elbow, forearm and wrist (set by the world), for the
    #: ``avoid`` task in the null space
    arm_links: tuple[int, ...] = ()
    #: link indices of the hand (palm and fingers, set by the world), for the ``avoid`` guard
    hand_links: frozenset[int] = frozenset()

    def _prepare(self, joints: dict[str, JointInfo]) -> None:
        self.joint_indices = [joints[n].index for n in REACH_JOINTS]
        self.rest_select = np.array([REACH_JOINTS.index(n) for n in REST_JOINTS])

    # -- kinematics at the current simulated state --------------------------------------------
    def palm_pose(self, state=None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Palm centre (3,) in world frame (m) and the ``r_hand`` rotation matrix (3, 3);
        ``state``: a ``getLinkState`` result of the hand link to reuse."""
        if state is None:  # the current pose: once per still stretch of the memo
            pos, rot = self.memo.get(("palm", self.body, self.link), self._palm_pose_now)
            return pos.copy(), rot.copy()
        rot = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.asarray(state[4]) + rot @ PALM_OFFSET, rot

    def _palm_pose_now(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.palm_pose(self.link_state())

    def jacobian(
        self, state=None, q: list[float] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Linear (3, 10) and angular (3, 10) Jacobians of the palm centre w.r.t. REACH_JOINTS
        (``state``, ``q``: the hand link's state and all joint positions, to reuse)."""
        s = self.link_state() if state is None else state
        palm, _ = self.palm_pose(s)
        return self.point_jacobian(palm, s, q)

    def measured(self) -> NDArray[np.float64]:
        states = pb.getJointStates(self.body, self.joint_indices, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    # -- control --------------------------------------------------------------------------------
    def _near_rows(self, avoid: int, q_all, arm: bool) -> tuple[list, list, list, list]:
        """Normal Jacobian rows (each (10,)) and errors (m per step) of the hand links nearer
        than ``guard_clearance`` to the body ``avoid`` and, with ``arm``, of the arm links
        nearer than ``avoid_clearance``: (hand rows, hand errors, arm rows, arm errors)."""
        cfg = self.config
        reach = max(cfg.guard_clearance, cfg.avoid_clearance if arm else 0.0)
        out: tuple[list, list, list, list] = ([], [], [], [])
        if reach <= 0.0:
            return out
        nearest: dict[int, tuple] = {}
        for p in pb.getClosestPoints(self.body, avoid, reach, physicsClientId=self.client):
            if p[3] not in nearest or p[8] < nearest[p[3]][8]:
                nearest[p[3]] = p
        for link, p in nearest.items():
            if link in self.hand_links and p[8] < cfg.guard_clearance:
                rows, errs, err = out[0], out[1], cfg.guard_gain * (cfg.guard_clearance - p[8])
            elif arm and link in self.arm_links and p[8] < cfg.avoid_clearance:
                rows, errs, err = out[2], out[3], cfg.avoid_gain * (cfg.avoid_clearance - p[8])
            else:
                continue
            lin, _ = self.point_jacobian(np.asarray(p[5]), q=list(q_all), link=link)
            normal = np.asarray(p[7])  # on the avoided body, toward the robot
            rows.append(normal @ lin)
            errs.append(err)
        return out

    def update(
        self,
        q_cmd: ArrayLike,
        target_xyz: ArrayLike,
        rest_q: ArrayLike | None = None,
        target_rot: ArrayLike | None = None,
        avoid: int | None = None,
        arm: bool = True,
    ) -> NDArray[np.float64]:
        """One DLS step; returns the new joint command (10,) in REACH_JOINTS order (rad).

        ``target_xyz``: palm centre target (world, m). ``rest_q``: (4,) rest posture of
        REST_JOINTS (rad) or None for no null-space term. ``target_rot``: (3, 3) desired
        ``r_hand`` orientation or None for position only. ``avoid``: a body (the perceived
        obstacle) the hand keeps ``guard_clearance`` from (stacked with the palm task) and,
        with ``arm``, the arm keeps ``avoid_clearance`` from (in its null space), or None.
        """
        cfg = self.config
        q_cmd = np.asarray(q_cmd, dtype=float)
        state = self.link_state()
        q_all = self.all_positions()
        q_meas = np.asarray(q_all)[self.columns]  # REACH_JOINTS, measured
        palm, rot = self.palm_pose(state)
        jl, ja = self.point_jacobian(palm, state, q_all)  # self.jacobian, palm computed once
        err = cfg.gain * (np.asarray(target_xyz, dtype=float) - palm)
        jac = jl
        if target_rot is not None:
            w = cfg.orientation_weight
            e_rot = cfg.orientation_gain * rotation_error(rot, np.asarray(target_rot, dtype=float))
            err = np.concatenate([err, w * e_rot])
            jac = np.vstack([jl, w * ja])
        hand_rows, hand_errs, arm_rows, arm_errs = (
            self._near_rows(avoid, q_all, arm) if avoid is not None else ([], [], [], [])
        )
        if hand_rows:
            w = cfg.guard_weight
            jac = np.vstack([jac, w * np.asarray(hand_rows)])
            err = np.concatenate([err, w * np.asarray(hand_errs)])
        eye = _eye(jac.shape[0])
        jjt = jac @ jac.T + cfg.damping**2 * eye
        j_pinv = jac.T @ np.linalg.solve(jjt, eye)
        dq = j_pinv @ err
        pull = np.zeros(len(q_meas))
        if rest_q is not None:
            pull[self.rest_select] = cfg.null_gain * (
                np.asarray(rest_q, dtype=float) - q_meas[self.rest_select]
            )
        if arm_rows:  # the arm's clearance step, a damped least squares of its normal rows
            jn, e = np.asarray(arm_rows), np.asarray(arm_errs)
            pull = pull + jn.T @ np.linalg.solve(jn @ jn.T + cfg.damping**2 * _eye(len(e)), e)
        if rest_q is not None or arm_rows:
            dq = dq + (_EYE[len(q_meas)] - j_pinv @ jac) @ pull
        # np.minimum / np.maximum: np.clip's result without its Python overhead
        dq = np.minimum(np.maximum(dq, -cfg.max_dq), cfg.max_dq)
        # anti wind-up: the command never leads the measured joints by more than max_lead
        q_new = q_cmd + dq
        q_new = np.minimum(np.maximum(q_new, q_meas - cfg.max_lead), q_meas + cfg.max_lead)
        return np.minimum(np.maximum(q_new, self.lower), self.upper)
