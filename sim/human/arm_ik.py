"""Kinematic model of the right arm on a rotating trunk, and a vectorised IK with a rest posture.

Angles follow ``IMU_JOINTS`` (trunk roll/pitch/yaw, shoulder flexion/abduction/rotation, elbow
flexion/pronation, wrist abduction/flexion), rad. The chain and sign conventions are those of
:class:`sim.human.config.ArmConfig`; positions are in the table frame (m).

IK (one batch of n_samples hand targets at once): weighted damped least squares with a
null-space pull towards a rest posture q_r,

    dq = J_W^+ e + k (I - J_W^+ J) (q_r - q),    J_W^+ = W^-1 J^T (J W^-1 J^T + lambda^2 I)^-1,

whose fixed point is the hand on target with the posture closest to q_r in the W-metric
(the rest-posture secondary objective of the paper's section IV.B.3).
"""

from __future__ import annotations

import numpy as np

from .config import N_JOINTS, ArmConfig

# Chain order of the joints (index into IMU_JOINTS), local rotation axis and sign.
# IMU_JOINTS = roll, pitch, yaw, sh_flex, sh_abd, sh_rot, el_flex, el_pron, wr_abd, wr_flex
_CHAIN: tuple[tuple[int, int, float], ...] = (
    (2, 2, 1.0),  # trunk yaw: z
    (1, 0, -1.0),  # trunk pitch: -x (+ = forward lean)
    (0, 1, 1.0),  # trunk roll: y (+ = lean right)
    (3, 0, 1.0),  # shoulder flexion: x (+ = arm forward/up)
    (4, 1, -1.0),  # shoulder abduction: -y (+ = arm out to the right)
    (5, 2, 1.0),  # shoulder rotation: z
    (6, 0, 1.0),  # elbow flexion: x
    (7, 2, 1.0),  # elbow pronation: z
    (8, 1, 1.0),  # wrist abduction: y
    (9, 0, 1.0),  # wrist flexion: x
)
# After which chain step the segment offsets are applied: 3 trunk -> shoulder, 6 -> elbow,
# 8 -> wrist, 10 -> hand centre.


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) about a principal axis."""
    c, s = np.cos(angle), np.sin(angle)
    n = angle.shape[0]
    R = np.zeros((n, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[:, axis, axis] = 1.0
    R[:, i, i] = c
    R[:, j, j] = c
    R[:, i, j] = -s
    R[:, j, i] = s
    return R


def _offsets(arm: ArmConfig) -> dict[int, np.ndarray]:
    return {
        3: np.asarray(arm.shoulder_offset, float),
        6: np.array([0.0, 0.0, -arm.upper_arm_m]),
        8: np.array([0.0, 0.0, -arm.forearm_m]),
        10: np.asarray(arm.hand_offset, float),
    }


def forward_kinematics(
    q: np.ndarray, arm: ArmConfig, with_jacobian: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """Hand-centre position (n, 3) for joint angles q (n, 10); optionally the Jacobian (n, 3, 10).

    The Jacobian column of a revolute joint with world axis a through point p is a x (h - p).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    offs = _offsets(arm)
    R = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    p = np.broadcast_to(np.asarray(arm.trunk_base, float), (n, 3)).copy()
    axes = np.zeros((n, N_JOINTS, 3))
    points = np.zeros((n, N_JOINTS, 3))
    for step, (j, ax, sign) in enumerate(_CHAIN):
        if step in offs:
            p = p + R @ offs[step]
        axes[:, j] = sign * R[:, :, ax]
        points[:, j] = p
        R = R @ _rot(ax, sign * q[:, j])
    hand = p + R @ offs[10]
    if not with_jacobian:
        return hand, None
    J = np.cross(axes, hand[:, None, :] - points).transpose(0, 2, 1)
    return hand, J


def solve_ik(
    x_target: np.ndarray, q_rest: np.ndarray, arm: ArmConfig, q_init: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (n, 10) placing the hand on x_target (n, 3) with the posture nearest q_rest.

    Returns the angles and the final position error norms (n,) in m. Raises RuntimeError when the
    error stays above ``10 * arm.ik.tol_m`` (target out of reach: move the markers or lengthen
    the arm).
    """
    x_target = np.atleast_2d(np.asarray(x_target, float))
    q_rest = np.atleast_2d(np.asarray(q_rest, float))
    q = (q_rest if q_init is None else np.atleast_2d(q_init)).copy()
    ik = arm.ik
    w_inv = 1.0 / np.asarray(ik.joint_weights, float)
    lam2 = ik.damping**2
    eye_j = np.eye(N_JOINTS)
    # Phase 1: task + null-space posture pull, until the posture settles.
    for _ in range(ik.max_iter):
        h, J = forward_kinematics(q, arm, with_jacobian=True)
        JW = J * w_inv[None, None, :]  # J W^-1
        A = JW @ J.transpose(0, 2, 1) + lam2 * np.eye(3)
        Jp = np.linalg.solve(A, JW).transpose(0, 2, 1)  # (n, 10, 3) = W^-1 J^T A^-1
        N = eye_j - Jp @ J
        dq = (Jp @ (x_target - h)[:, :, None])[:, :, 0]
        dq += ik.null_gain * (N @ (q_rest - q)[:, :, None])[:, :, 0]
        q = q + dq
        if np.abs(dq).max() < 1e-6:
            break
    # Phase 2: a few undamped weighted Gauss-Newton steps on the task alone (quadratic
    # convergence; removes the small residual the damped null-space pull leaves).
    for _ in range(8):
        h, J = forward_kinematics(q, arm, with_jacobian=True)
        e = x_target - h
        if np.linalg.norm(e, axis=1).max() < 0.1 * ik.tol_m:
            break
        JW = J * w_inv[None, None, :]
        Jp = np.linalg.solve(JW @ J.transpose(0, 2, 1), JW).transpose(0, 2, 1)
        q = q + (Jp @ e[:, :, None])[:, :, 0]
    h, _ = forward_kinematics(q, arm)
    err = np.linalg.norm(x_target - h, axis=1)
    if err.max() > 10 * ik.tol_m:
        raise RuntimeError(
            f"arm IK did not converge: hand error {err.max() * 1e3:.3f} mm; the target may be "
            "out of reach (check record.scene markers and record.arm segment lengths)"
        )
    return q, err
