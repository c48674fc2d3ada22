"""The vocabulary of the raw recording format: topics, devices, names and orders of every field.

One MCAP file per trial, JSON messages with JSON Schemas (:mod:`recording.schemas`), documented in
``docs/recording-format.md``. This package is the single definition of the format: the synthetic
rig (``sim.human``) writes it through :mod:`recording.writer`, the stages read it through
:mod:`recording.reader`, and nothing else spells a topic or a joint name.

Clocks: every message's ``log_time`` is in nanoseconds on the clock of the device that produced it
(``TopicSpec.device``). The experiment-control computer is the master clock; ``/events`` is
stamped on it. Each device sees every sync pulse on its own clock, so ``/sync`` holds one message
per (pulse, device), and a device's offset and drift to the master clock follow from a linear fit.

Frames and units: SI units and radians. Stereo points are in the table frame (origin at the
table-top marker under the hand's start pose, x to the subject's right, y away from the subject,
z up). Gaze and image positions are pixels in the head-mounted scene camera (u right, v down,
origin at the top-left pixel).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

FORMAT_NAME = "reach-grasp-recording"
FORMAT_VERSION = 1

IMU_JOINTS: tuple[str, ...] = (
    "trunk_roll",
    "trunk_pitch",
    "trunk_yaw",
    "shoulder_flexion",
    "shoulder_abduction",
    "shoulder_rotation",
    "elbow_flexion",
    "elbow_pronation",
    "wrist_abduction",
    "wrist_flexion",
)
"""Order of the ten IMU-suit joint angles in ``/imu/joints`` ``angles`` (rad)."""

GLOVE_SENSORS: tuple[str, ...] = (
    "thumb_flex_1",
    "thumb_flex_2",
    "index_flex_1",
    "index_flex_2",
    "middle_flex_1",
    "middle_flex_2",
    "ring_flex_1",
    "ring_flex_2",
    "little_flex_1",
    "little_flex_2",
    "thumb_index_abd",
    "index_middle_abd",
    "middle_ring_abd",
    "ring_little_abd",
)
"""Order of the 14 data-glove sensors in ``/glove`` ``counts`` (raw 12-bit counts, 0..4095)."""

HAND_DOF: tuple[str, ...] = (
    "thumb_oppose",
    "thumb_proximal",
    "thumb_distal",
    "index_proximal",
    "index_distal",
    "middle_proximal",
    "middle_distal",
    "ring_little",
    "finger_adduction",
)
"""The 9 hand degrees of freedom (iCub's 9 hand motors, rad) that the glove calibration yields.
``finger_adduction`` is the motor that spreads the fingers (larger = more spread)."""

DEVICES: tuple[str, ...] = ("gaze", "imu", "glove", "stereo")
Device = Literal["gaze", "imu", "glove", "stereo"]
"""A device name, as a type (configs keyed by device use ``dict[Device, ...]``)."""
assert get_args(Device) == DEVICES
EVENTS: tuple[str, ...] = ("start_cue", "grasped")
CONDITIONS: tuple[str, ...] = ("free", "obstacle")
Condition = Literal["free", "obstacle"]
"""A trial condition, as a type (configs that choose conditions use ``tuple[Condition, ...]``)."""
assert get_args(Condition) == CONDITIONS
HANDEDNESS: tuple[str, ...] = ("right",)
"""Allowed metadata ``handedness``: format v1 describes right-hand reaches (the IMU suit's arm
joints are the right arm's, x points to the subject's right)."""
Handedness = Literal["right"]
assert get_args(Handedness) == HANDEDNESS

GLOVE_MAX_COUNT = 4095


REST_JOINTS: tuple[str, ...] = (
    "trunk_pitch",
    "trunk_yaw",
    "shoulder_abduction",
    "shoulder_flexion",
)
"""The rest posture q of the IK secondary task (Lukic et al., section IV.B.3), as IMU joints: the
four joints whose effort differs between free and obstacle reaches (section III.C)."""


@dataclass(frozen=True)
class TopicSpec:
    """What one topic carries: its schema, the device (clock) that stamps it, nominal rate."""

    topic: str
    schema_name: str
    device: str
    rate_hz: float | None
    required: bool


TOPICS: dict[str, TopicSpec] = {
    "/gaze": TopicSpec("/gaze", "reach_grasp.Gaze", "gaze", 25.0, True),
    "/imu/joints": TopicSpec("/imu/joints", "reach_grasp.ImuJoints", "imu", 25.0, True),
    "/glove": TopicSpec("/glove", "reach_grasp.Glove", "glove", 25.0, True),
    "/stereo/points": TopicSpec(
        "/stereo/points", "reach_grasp.StereoPoints", "stereo", 100.0, True
    ),
    "/sync": TopicSpec("/sync", "reach_grasp.SyncPulse", "sync", None, False),
    "/events": TopicSpec("/events", "reach_grasp.Event", "master", None, True),
}
"""Every topic of the format. ``/sync`` is stamped per message on the clock of its ``device``."""

METADATA_RECORDING = "recording"
METADATA_GLOVE = "glove_calibration"
METADATA_CAMERA = "camera_intrinsics"
METADATA_TRUTH = "ground_truth"

REQUIRED_RECORDING_KEYS: tuple[str, ...] = (
    "format",
    "format_version",
    "subject",
    "trial",
    "condition",
    "handedness",
)


NAME_LISTS: dict[str, tuple[str, ...]] = {
    "joint_names": IMU_JOINTS,
    "glove_sensors": GLOVE_SENSORS,
    "hand_dof": HAND_DOF,
}
"""Optional ``recording`` metadata keys that restate an order of the format (JSON lists); a file
that has one must have the format's order."""


PAYLOAD_FIELDS: dict[str, tuple[str, ...]] = {
    "/gaze": ("seq", "gaze_px", "target_px", "obstacle_px"),
    "/imu/joints": ("seq", "angles"),
    "/glove": ("seq", "counts"),
    "/stereo/points": ("seq", "hand", "target", "obstacle"),
    "/sync": ("pulse", "device"),
    "/events": ("event",),
}
"""The fields of each topic's JSON payload, in the order the writer emits them."""

NULLABLE_FIELDS: frozenset[str] = frozenset({"obstacle_px", "obstacle"})
"""Payload fields that are ``null`` when no obstacle is on the table."""

VECTOR_COLUMNS: dict[str, dict[str, tuple[str, ...]]] = {
    "/gaze": {
        "gaze_px": ("gaze_u", "gaze_v"),
        "target_px": ("target_u", "target_v"),
        "obstacle_px": ("obstacle_u", "obstacle_v"),
    },
    "/imu/joints": {"angles": IMU_JOINTS},
    "/glove": {"counts": GLOVE_SENSORS},
    "/stereo/points": {
        "hand": ("hand_x", "hand_y", "hand_z"),
        "target": ("target_x", "target_y", "target_z"),
        "obstacle": ("obstacle_x", "obstacle_y", "obstacle_z"),
    },
}
"""Column names of each vector field of the device topics, as the reader's frames hold them."""

FRAME_COLUMNS: dict[str, tuple[str, ...]] = {
    topic: tuple(c for names in vectors.values() for c in names)
    for topic, vectors in VECTOR_COLUMNS.items()
}
"""Value columns of each device topic's frame, in payload order (after ``log_time_ns``, ``seq``)."""
