"""The raw recording format: one MCAP file per trial, JSON messages with JSON Schemas.

This module is the single source of truth for the format documented in
``docs/recording-format.md``: the writer (``stages.record``) registers these schemas in every file
and the reader (``stages.ingest``) validates every message against them.

Clocks: every message's ``log_time`` is in nanoseconds on the clock of the device that produced it
(``DEVICE_OF_TOPIC``). The experiment-control computer is the master clock; ``/events`` is stamped
on it. Each device sees every sync pulse on its own clock, so ``/sync`` holds one message per
(pulse, device), and a device's offset and drift to the master clock follow from a linear fit.

Frames and units: SI units and radians. Stereo points are in the table frame (origin at the
table-top marker under the hand's start pose, x to the subject's right, y away from the subject,
z up). Gaze and image positions are pixels in the head-mounted scene camera (u right, v down,
origin at the top-left pixel).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import fastjsonschema
import numpy as np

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
"""The 9 hand degrees of freedom (iCub's 9 hand motors, rad) that the glove calibration yields."""

DEVICES: tuple[str, ...] = ("gaze", "imu", "glove", "stereo")
EVENTS: tuple[str, ...] = ("start_cue", "grasped")
CONDITIONS: tuple[str, ...] = ("free", "obstacle")

GLOVE_MAX_COUNT = 4095

_DRAFT = "http://json-schema.org/draft-07/schema#"


def _vec(n: int, description: str, minimum: float | None = None, maximum: float | None = None):
    item: dict[str, Any] = {"type": "number"}
    if minimum is not None:
        item["minimum"] = minimum
    if maximum is not None:
        item["maximum"] = maximum
    return {
        "type": "array",
        "items": item,
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


_SEQ = {"type": "integer", "minimum": 0, "description": "device sample counter"}

SCHEMAS: dict[str, dict[str, Any]] = {
    "reach_grasp.Gaze": {
        "$schema": _DRAFT,
        "title": "reach_grasp.Gaze",
        "description": "Head-mounted eye tracker sample: gaze and object positions in the scene "
        "camera image (px, u right, v down). Blinks are gaps in the stream.",
        "type": "object",
        "properties": {
            "seq": _SEQ,
            "gaze_px": _vec(2, "gaze point (u, v) in px"),
            "target_px": _vec(2, "target object centre (u, v) in px"),
            "obstacle_px": {
                "oneOf": [_vec(2, "obstacle centre (u, v) in px"), {"type": "null"}],
                "description": "null when no obstacle is on the table",
            },
        },
        "required": ["seq", "gaze_px", "target_px", "obstacle_px"],
        "additionalProperties": False,
    },
    "reach_grasp.ImuJoints": {
        "$schema": _DRAFT,
        "title": "reach_grasp.ImuJoints",
        "description": "IMU suit joint angles (rad), right arm and trunk, order: "
        + ", ".join(IMU_JOINTS),
        "type": "object",
        "properties": {"seq": _SEQ, "angles": _vec(len(IMU_JOINTS), "joint angles (rad)")},
        "required": ["seq", "angles"],
        "additionalProperties": False,
    },
    "reach_grasp.Glove": {
        "$schema": _DRAFT,
        "title": "reach_grasp.Glove",
        "description": "Data glove raw sensor counts (0..4095), order: " + ", ".join(GLOVE_SENSORS),
        "type": "object",
        "properties": {
            "seq": _SEQ,
            "counts": {
                "type": "array",
                "items": {"type": "integer", "minimum": 0, "maximum": GLOVE_MAX_COUNT},
                "minItems": len(GLOVE_SENSORS),
                "maxItems": len(GLOVE_SENSORS),
            },
        },
        "required": ["seq", "counts"],
        "additionalProperties": False,
    },
    "reach_grasp.StereoPoints": {
        "$schema": _DRAFT,
        "title": "reach_grasp.StereoPoints",
        "description": "Stereo tracker 3D points in the table frame (m).",
        "type": "object",
        "properties": {
            "seq": _SEQ,
            "hand": _vec(3, "hand centre (m)"),
            "target": _vec(3, "target object centre (m)"),
            "obstacle": {
                "oneOf": [_vec(3, "obstacle centre (m)"), {"type": "null"}],
                "description": "null when no obstacle is on the table",
            },
        },
        "required": ["seq", "hand", "target", "obstacle"],
        "additionalProperties": False,
    },
    "reach_grasp.SyncPulse": {
        "$schema": _DRAFT,
        "title": "reach_grasp.SyncPulse",
        "description": "A sync-box pulse as seen by one device, stamped on that device's clock.",
        "type": "object",
        "properties": {
            "pulse": {"type": "integer", "minimum": 0},
            "device": {"enum": list(DEVICES)},
        },
        "required": ["pulse", "device"],
        "additionalProperties": False,
    },
    "reach_grasp.Event": {
        "$schema": _DRAFT,
        "title": "reach_grasp.Event",
        "description": "Experiment-control event, stamped on the master clock.",
        "type": "object",
        "properties": {"event": {"enum": list(EVENTS)}},
        "required": ["event"],
        "additionalProperties": False,
    },
}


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


@dataclass(frozen=True)
class GloveCalibration:
    """Linear per-sensor calibration: ``counts = offset + gain @ hand_dof`` (counts per rad).

    ``gain`` has shape (14, 9): each sensor is a linear mix of the 9 hand DoF; the inverse map
    (least squares) recovers the hand DoF from the counts.
    """

    offset: np.ndarray
    gain: np.ndarray

    def to_json(self) -> str:
        return json.dumps({"offset": self.offset.tolist(), "gain": self.gain.tolist()})

    @classmethod
    def from_json(cls, text: str) -> GloveCalibration:
        d = json.loads(text)
        offset = np.asarray(d["offset"], dtype=float)
        gain = np.asarray(d["gain"], dtype=float)
        if offset.shape != (len(GLOVE_SENSORS),) or gain.shape != (len(GLOVE_SENSORS), 9):
            raise ValueError(
                f"glove calibration must have offset (14,) and gain (14, 9), got "
                f"{offset.shape} and {gain.shape}"
            )
        return cls(offset=offset, gain=gain)


def schema_bytes(schema_name: str) -> bytes:
    """The schema as registered in MCAP files (compact, key-sorted JSON: stable bytes)."""
    return json.dumps(SCHEMAS[schema_name], sort_keys=True, separators=(",", ":")).encode()


_VALIDATORS = {name: fastjsonschema.compile(schema) for name, schema in SCHEMAS.items()}


def validator(schema_name: str):
    """A compiled validator for one schema of the format: call it on a decoded message; it
    raises ``fastjsonschema.JsonSchemaException`` on the first violation."""
    return _VALIDATORS[schema_name]


def first_schema_error(schema_name: str, message: Any) -> str | None:
    """The first validation error of ``message`` against the schema, as one line, or None."""
    try:
        _VALIDATORS[schema_name](message)
    except fastjsonschema.JsonSchemaException as exc:
        return exc.message
    return None
