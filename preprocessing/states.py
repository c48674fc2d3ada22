"""The CDS state spaces (DESIGN.md "State spaces", Lukic et al. section IV).

* eye: xi_e = gaze point - target (px, scene-camera image), and its time derivative (px/s);
* arm: xi_a = hand (palm centre) - target (m, table frame), and its derivative (m/s);
* hand: xi_h = q_h - q_h(t_grasp) (rad, the 9 hand DoF minus the grasp configuration), and its
  derivative (rad/s).
"""

from __future__ import annotations

import numpy as np


def eye_state(gaze: np.ndarray, target: np.ndarray) -> np.ndarray:
    """xi_e (n, 2) = gaze - target, px."""
    return np.asarray(gaze, dtype=float) - np.asarray(target, dtype=float)


def arm_state(hand: np.ndarray, target: np.ndarray) -> np.ndarray:
    """xi_a (n, 3) = hand - target, m."""
    return np.asarray(hand, dtype=float) - np.asarray(target, dtype=float)


def hand_state(q: np.ndarray, q_grasp: np.ndarray) -> np.ndarray:
    """xi_h (n, 9) = q - q_grasp, rad."""
    return np.asarray(q, dtype=float) - np.asarray(q_grasp, dtype=float)[None, :]
