"""Early Cognitive Vision Descriptors (ECVDs) and the detractor fields built on them.

Kroemer et al., section 2.1 (finger goal from a contact-plane estimate) and section 2.2
(Nadaraya-Watson detractor fields for the fingers and the hand). Notation: ``v_i`` descriptor
positions (m), ``e_i`` unit edge directions, ``p`` fingertip and ``q`` end-effector positions,
``x`` the phase of the DMPs' canonical system, ``u`` the detractor entering the DMP as
``ydd = ... - tau^-2 u`` (see :mod:`models.dmp`).
"""

from models.ecvd.descriptors import ECVDs, box_descriptors, edge_descriptors
from models.ecvd.fields import (
    FingerDetractor,
    HandDetractor,
    StrengthProfile,
    detractor,
    edge_offsets,
    finger_forces,
    hand_forces,
    nadaraya_watson_weights,
)
from models.ecvd.finger_goal import contact_plane

__all__ = [
    "ECVDs",
    "FingerDetractor",
    "HandDetractor",
    "StrengthProfile",
    "box_descriptors",
    "contact_plane",
    "detractor",
    "edge_descriptors",
    "edge_offsets",
    "finger_forces",
    "hand_forces",
    "nadaraya_watson_weights",
]
