"""JSON Schemas of the recording format's messages, and compiled validators.

The writer registers :func:`schema_bytes` of each schema in every file; the reader compares the
schema text of each channel with it (after :func:`canonical_schema_bytes`, so whitespace and key
order do not matter) and validates messages with :func:`validator` (fastjsonschema: about 75x
faster than ``jsonschema`` here). The physical ranges of the values are not in these schemas
(they would change the bytes of every file, and image ranges depend on each file's camera); they
are in :mod:`recording.limits`. :data:`METADATA_SCHEMAS` describe metadata records; they are
not registered in files.
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Any

import fastjsonschema

from recording.vocabulary import DEVICES, EVENTS, GLOVE_MAX_COUNT, GLOVE_SENSORS, IMU_JOINTS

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


def _or_null(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema``, or null when no obstacle is on the table."""
    return {
        "oneOf": [schema, {"type": "null"}],
        "description": "null when no obstacle is on the table",
    }


def _message(name: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    """The schema of one message type: an object with exactly ``properties``, all required."""
    return {
        "$schema": _DRAFT,
        "title": name,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


SCHEMAS: dict[str, dict[str, Any]] = {
    schema["title"]: schema
    for schema in (
        _message(
            "reach_grasp.Gaze",
            "Head-mounted eye tracker sample: gaze and object positions in the scene camera image "
            "(px, u right, v down). Blinks are gaps in the stream.",
            {
                "seq": _SEQ,
                "gaze_px": _vec(2, "gaze point (u, v) in px"),
                "target_px": _vec(2, "target object centre (u, v) in px"),
                "obstacle_px": _or_null(_vec(2, "obstacle centre (u, v) in px")),
            },
        ),
        _message(
            "reach_grasp.ImuJoints",
            "IMU suit joint angles (rad), right arm and trunk, order: " + ", ".join(IMU_JOINTS),
            {"seq": _SEQ, "angles": _vec(len(IMU_JOINTS), "joint angles (rad)")},
        ),
        _message(
            "reach_grasp.Glove",
            "Data glove raw sensor counts (0..4095), order: " + ", ".join(GLOVE_SENSORS),
            {
                "seq": _SEQ,
                "counts": {
                    "type": "array",
                    "items": {"type": "integer", "minimum": 0, "maximum": GLOVE_MAX_COUNT},
                    "minItems": len(GLOVE_SENSORS),
                    "maxItems": len(GLOVE_SENSORS),
                },
            },
        ),
        _message(
            "reach_grasp.StereoPoints",
            "Stereo tracker 3D points in the table frame (m).",
            {
                "seq": _SEQ,
                "hand": _vec(3, "hand centre (m)"),
                "target": _vec(3, "target object centre (m)"),
                "obstacle": _or_null(_vec(3, "obstacle centre (m)")),
            },
        ),
        _message(
            "reach_grasp.SyncPulse",
            "A sync-box pulse as seen by one device, stamped on that device's clock.",
            {"pulse": {"type": "integer", "minimum": 0}, "device": {"enum": list(DEVICES)}},
        ),
        _message(
            "reach_grasp.Event",
            "Experiment-control event, stamped on the master clock.",
            {"event": {"enum": list(EVENTS)}},
        ),
    )
}

_NUMBER = {"type": "number"}
_TIMES = {"type": "array", "items": _NUMBER}

METADATA_SCHEMAS: dict[str, dict[str, Any]] = {
    "reach_grasp.GroundTruth": {
        "$schema": _DRAFT,
        "title": "reach_grasp.GroundTruth",
        "description": "The ground_truth metadata record of a synthetic recording (optional). "
        "Only the keys the stages read are described; the generator writes more (sim.human). "
        "Times in s on the master clock, lags as fractions of the movement time.",
        "type": "object",
        "properties": {
            **{
                key: _NUMBER
                for key in (
                    "t_onset",
                    "t_grasp",
                    "t_start_cue",
                    "t_arm_at_target",
                    "t_gaze_target",
                    "gaze_lag_target",
                    "gaze_lag_obstacle",
                    "movement_time",
                    "d_safety",
                )
            },
            "clocks": {
                "type": "object",
                "description": "per device: t_device = t_master * (1 + drift) + offset_s",
                "properties": {
                    d: {
                        "type": "object",
                        "properties": {"offset_s": _NUMBER, "drift": _NUMBER},
                        "required": ["offset_s", "drift"],
                    }
                    for d in DEVICES
                },
                "required": list(DEVICES),
            },
            "spikes": {
                "type": "object",
                "description": "per topic: [seq, channel] of every injected spike",
                "additionalProperties": {
                    "type": "array",
                    "items": {
                        "type": "array",
                        "items": {"type": "integer", "minimum": 0},
                        "minItems": 2,
                        "maxItems": 2,
                    },
                },
            },
            "signals": {
                "type": "object",
                "description": "per topic: noise-free signals at every seq",
                "properties": {
                    "/stereo/points": {
                        "type": "object",
                        "properties": {"t_master": _TIMES, "hand": {"type": "array"}},
                        "required": ["t_master", "hand"],
                    }
                },
            },
            "subject_params": {
                "type": "object",
                "properties": {"lag_mean": _NUMBER, "lag_mean_condition": _NUMBER},
            },
        },
    },
}
"""JSON Schemas of metadata records (validated by the reader, not registered in files)."""


@functools.cache
def schema_bytes(schema_name: str) -> bytes:
    """The schema as registered in MCAP files (compact, key-sorted JSON: stable bytes)."""
    return json.dumps(SCHEMAS[schema_name], sort_keys=True, separators=(",", ":")).encode()


def canonical_schema_bytes(data: bytes) -> bytes | None:
    """A schema text in the form of :func:`schema_bytes` (compact, key-sorted), or None when it
    is not JSON: two schema texts are the same schema when these bytes are equal."""
    try:
        return json.dumps(json.loads(data), sort_keys=True, separators=(",", ":")).encode()
    except (ValueError, RecursionError):
        return None


def schema_sha256(schema_name: str) -> str:
    """The SHA-256 (hex) of :func:`schema_bytes`: a short name for the exact schema text."""
    return hashlib.sha256(schema_bytes(schema_name)).hexdigest()


_VALIDATORS = {
    name: fastjsonschema.compile(schema) for name, schema in {**SCHEMAS, **METADATA_SCHEMAS}.items()
}


def validator(schema_name: str):
    """A compiled validator for one schema of the format: call it on a decoded message; it
    raises ``fastjsonschema.JsonSchemaException`` on the first violation."""
    return _VALIDATORS[schema_name]
