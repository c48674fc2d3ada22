"""iCub's 9 hand motors mapped onto the 20 finger joints of the URDF, with the real couplings.

The real iCub hand has 9 motors for 19 joints (iCub arm joints 7..15). Here a motor command is a
closure in [0, 1] (0 = open, 1 = fully flexed) or equivalently a motor angle in radians over the
real motor range (:data:`MOTOR_RANGES`). Couplings (as on the robot, the distal cables drive two
phalanges and the ring-little motor drives all six phalanges of the two fingers):

====  ================  =========================  =====================================
  #   motor             range (deg, real iCub)     URDF joints driven (share of motor)
====  ================  =========================  =====================================
  0   thumb_oppose      10..90                     thumb_0
  1   thumb_proximal    0..90                      thumb_1
  2   thumb_distal      0..180                     thumb_2, thumb_3 (1/2 each)
  3   index_proximal    0..90                      index_1
  4   index_distal      0..180                     index_2, index_3 (1/2 each)
  5   middle_proximal   0..90                      middle_1
  6   middle_distal     0..180                     middle_2, middle_3 (1/2 each)
  7   ring_little       0..250                     ring_1..3, little_1..3 (1/3 each)
  8   finger_abduction  0..60                      index_0 (-), ring_0, little_0 (spread)
====  ================  =========================  =====================================

``finger_abduction`` closure 0 means the fingers are together and 1 spread (it is the only motor
whose "1" is not a flexion). Every URDF joint target is clipped to the URDF joint limits.
The hand state of the CDS is ``xi_h = q9 - q9_grasp`` (DESIGN.md, state spaces).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sim.robot.icub_model import HAND_JOINTS

HAND_MOTORS: tuple[str, ...] = (
    "thumb_oppose",
    "thumb_proximal",
    "thumb_distal",
    "index_proximal",
    "index_distal",
    "middle_proximal",
    "middle_distal",
    "ring_little",
    "finger_abduction",
)
N_MOTORS = len(HAND_MOTORS)

#: Motor ranges (rad), rows = motors, columns = (closure 0, closure 1), from the real iCub.
MOTOR_RANGES: NDArray[np.float64] = np.deg2rad(
    [[10, 90], [0, 90], [0, 180], [0, 90], [0, 180], [0, 90], [0, 180], [0, 250], [0, 60]]
)

# coupling matrix C (20 x 9): joint angle (rad) = C @ motor angle (rad)
_COUPLING = np.zeros((len(HAND_JOINTS), N_MOTORS))
_J = {name: i for i, name in enumerate(HAND_JOINTS)}


def _set(joint: str, motor: str, share: float) -> None:
    _COUPLING[_J[f"r_hand_{joint}_joint"], HAND_MOTORS.index(motor)] = share


_set("thumb_0", "thumb_oppose", 1.0)
_set("thumb_1", "thumb_proximal", 1.0)
for _k in (2, 3):
    _set(f"thumb_{_k}", "thumb_distal", 0.5)
for _f in ("index", "middle"):
    _set(f"{_f}_1", f"{_f}_proximal", 1.0)
    for _k in (2, 3):
        _set(f"{_f}_{_k}", f"{_f}_distal", 0.5)
for _f in ("ring", "little"):
    for _k in (1, 2, 3):
        _set(f"{_f}_{_k}", "ring_little", 1.0 / 3.0)
# abduction spreads index one way and ring / little the other; middle_0 stays at 0
_set("index_0", "finger_abduction", -1.0 / 3.0)
_set("ring_0", "finger_abduction", 1.0 / 3.0)
_set("little_0", "finger_abduction", 1.0 / 3.0)
COUPLING: NDArray[np.float64] = _COUPLING
_COUPLING_PINV_T: NDArray[np.float64] = np.linalg.pinv(COUPLING).T

#: Open hand, closure units: thumb along the index side (not opposed, so that it clears the
#: cylinder on the approach), fingers straight and together.
OPEN: NDArray[np.float64] = np.zeros(9)
#: Pre-shape for the side power grasp: fingers slightly flexed, thumb still not opposed.
PRESHAPE: NDArray[np.float64] = np.array([0.0, 0.0, 0.0, 0.15, 0.15, 0.15, 0.15, 0.15, 0.0])
#: Power grasp closure (the commanded target; contacts stop the fingers before it).
POWER_GRASP: NDArray[np.float64] = np.array([0.9, 0.6, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0])


def closure_to_motor(closure: ArrayLike) -> NDArray[np.float64]:
    """Motor angles (rad) from closures in [0, 1]; shape (..., 9)."""
    c = np.clip(np.asarray(closure, dtype=float), 0.0, 1.0)
    return MOTOR_RANGES[:, 0] + c * (MOTOR_RANGES[:, 1] - MOTOR_RANGES[:, 0])


def motor_to_closure(motor: ArrayLike) -> NDArray[np.float64]:
    """Closures in [0, 1] from motor angles (rad); shape (..., 9)."""
    m = np.asarray(motor, dtype=float)
    return (m - MOTOR_RANGES[:, 0]) / (MOTOR_RANGES[:, 1] - MOTOR_RANGES[:, 0])


def motor_to_joints(
    motor: ArrayLike, lower: ArrayLike | None = None, upper: ArrayLike | None = None
) -> NDArray[np.float64]:
    """URDF finger joint angles (rad, order :data:`HAND_JOINTS`) from motor angles (rad).

    ``lower`` / ``upper`` (20,) clip to the URDF limits when given. Batched over leading axes.
    """
    q = np.asarray(motor, dtype=float) @ COUPLING.T
    if lower is not None or upper is not None:
        q = np.clip(q, lower, upper)
    return q


def joints_to_motor(q_joints: ArrayLike) -> NDArray[np.float64]:
    """Least-squares motor angles (rad) that explain URDF finger joint angles (20,) -> (9,)."""
    q = np.asarray(q_joints, dtype=float)
    return q @ _COUPLING_PINV_T
