"""Limits of the recording format: physical ranges of every field, sizes, counts and id patterns.

A recording is untrusted input. Besides its JSON Schemas (:mod:`recording.schemas`, which fix the
structure), a file of the format must stay inside these limits, and the reader
(:mod:`recording.reader`) rejects one that does not, naming the file, the topic, the field, the
value, the limit and the time. The limits are part of format version 1; they are not written
into the files (the schemas registered in every file are unchanged, so the files written before
the limits existed keep their bytes), and ``docs/recording-format.md`` lists them (generated from
this module by :mod:`recording.docgen`).

Ranges are deliberately generous: they reject values that cannot be physical (a hand 1e12 m
from the table, an elbow bent by 40 rad), not values that are merely unusual. Angles use the
conventions of :mod:`recording.vocabulary` (all zero: upright trunk, right arm hanging down;
trunk pitch + = forward lean, roll + = lean right; shoulder abduction + = arm out to the right).

Sizes bound the memory the reader needs: a file over :attr:`Limits.max_file_bytes` is refused
before it is opened, every record is read only after its length has been checked, and a chunk is
decompressed into at most :attr:`Limits.max_chunk_bytes`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from recording.vocabulary import GLOVE_MAX_COUNT, GLOVE_SENSORS, IMU_JOINTS

KiB = 1024
MiB = 1024 * KiB


@dataclass(frozen=True)
class Limits:
    """Sizes and counts that a recording must stay within (bytes, messages, seconds).

    ``max_file_bytes``: the file on disk (checked before reading). ``max_record_bytes``: any
    record the reader loads other than a chunk (metadata, schema, channel, statistics...);
    records the reader does not need (attachments, indexes) are skipped without being read.
    ``max_chunk_bytes``: a chunk, compressed and decompressed. ``max_message_bytes``: one
    message payload. ``max_total_message_bytes``: the payloads of all messages of the file
    together. ``max_messages``: messages per topic (a topic of another format counts against
    ``max_other_messages``). ``max_span_s``: the time from a topic's first to its last message
    on one device clock (a trial is one reach; ten minutes is far more than any trial needs).
    ``max_records``: schemas, channels and metadata records, each.
    """

    max_file_bytes: int
    max_record_bytes: int
    max_chunk_bytes: int
    max_message_bytes: int
    max_total_message_bytes: int
    max_messages: dict[str, int]
    max_other_messages: int
    max_span_s: float
    max_records: int


LIMITS = Limits(
    max_file_bytes=256 * MiB,
    max_record_bytes=32 * MiB,
    max_chunk_bytes=32 * MiB,
    max_message_bytes=4 * KiB,
    max_total_message_bytes=64 * MiB,
    max_messages={
        "/gaze": 30_000,  # 25 Hz x 600 s x 2
        "/imu/joints": 30_000,
        "/glove": 30_000,
        "/stereo/points": 120_000,  # 100 Hz x 600 s x 2
        "/sync": 24_000,  # 4 devices x 10 Hz x 600 s
        "/events": 1_000,
    },
    max_other_messages=100_000,
    max_span_s=600.0,
    max_records=256,
)
"""The limits of format version 1."""

MAX_SEQ = 2**32 - 1
"""Largest device sample counter ``seq`` (a 32-bit counter)."""

MAX_PULSE = 100_000
"""Largest sync pulse index."""

MAX_LOG_TIME_NS = 2**63 - 1
"""Largest ``log_time`` (ns): times are signed 64-bit nanoseconds once read."""

IMAGE_MARGIN = 0.5
"""Image positions (px) may lie outside the scene-camera image by this fraction of its width
(u) or height (v) on each side: a gaze point off the image is legal, one kilometre off is not."""

MAX_IMAGE_PX = 16_384
"""Largest scene-camera width or height (px) in ``camera_intrinsics``."""


@dataclass(frozen=True)
class Range:
    """The closed interval ``[lo, hi]`` a value must lie in, its unit and why."""

    lo: float
    hi: float
    unit: str
    why: str

    def interval(self) -> str:
        """``[lo, hi]`` with the unit, e.g. ``[-2, 2] m``."""
        unit = f" {self.unit}" if self.unit else ""
        return f"[{_number(self.lo)}, {_number(self.hi)}]{unit}"


def _number(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else f"{v:g}"


_POS = Range(-2.0, 2.0, "m", "within 2 m of the table origin")
_HEIGHT = Range(-1.0, 2.0, "m", "from 1 m under the table top to 2 m above it")

JOINT_RANGES: dict[str, Range] = {
    "trunk_roll": Range(-0.8, 0.8, "rad", "lateral trunk flexion, about +-45 deg"),
    "trunk_pitch": Range(-0.6, 1.6, "rad", "trunk extension 35 deg to forward flexion 90 deg"),
    "trunk_yaw": Range(-1.0, 1.0, "rad", "trunk axial rotation, about +-55 deg"),
    "shoulder_flexion": Range(-1.1, 3.2, "rad", "shoulder extension 60 deg to flexion 180 deg"),
    "shoulder_abduction": Range(-0.8, 3.2, "rad", "adduction 45 deg to abduction 180 deg"),
    "shoulder_rotation": Range(-1.7, 1.7, "rad", "internal / external rotation, about +-95 deg"),
    "elbow_flexion": Range(-0.35, 2.8, "rad", "hyperextension 20 deg to flexion 160 deg"),
    "elbow_pronation": Range(-1.7, 1.7, "rad", "pronation / supination, about +-95 deg"),
    "wrist_abduction": Range(-0.8, 0.8, "rad", "radial / ulnar deviation, about +-45 deg"),
    "wrist_flexion": Range(-1.4, 1.5, "rad", "wrist extension 80 deg to flexion 85 deg"),
}
"""Anatomical limits of the IMU-suit joints (rad), generous by 10-20 degrees."""
assert tuple(JOINT_RANGES) == IMU_JOINTS

_GLOVE = Range(0, GLOVE_MAX_COUNT, "counts", "12-bit sensor counts")
_SEQ = Range(0, MAX_SEQ, "", "32-bit device sample counter")

RANGES: dict[str, dict[str, Range]] = {
    "/gaze": {"seq": _SEQ},
    "/imu/joints": {"seq": _SEQ, **JOINT_RANGES},
    "/glove": {"seq": _SEQ, **{name: _GLOVE for name in GLOVE_SENSORS}},
    "/stereo/points": {
        "seq": _SEQ,
        **{
            f"{point}_{axis}": _HEIGHT if axis == "z" else _POS
            for point in ("hand", "target", "obstacle")
            for axis in "xyz"
        },
    },
    "/sync": {"pulse": Range(0, MAX_PULSE, "", "sync pulse index")},
}
"""Fixed ranges of the frame columns of each topic (inclusive). The image positions of
``/gaze`` (``gaze_u`` ... ``obstacle_v``) are checked against the camera's image instead, with
:data:`IMAGE_MARGIN` (:func:`image_range`)."""


def image_range(axis: str, width: int, height: int) -> Range:
    """The range of an image coordinate (``"u"`` or ``"v"``) for an image of ``width`` x
    ``height`` px: the image and :data:`IMAGE_MARGIN` of its size on each side."""
    size = width if axis == "u" else height
    return Range(
        -IMAGE_MARGIN * size,
        (1 + IMAGE_MARGIN) * size,
        "px",
        f"within {IMAGE_MARGIN:g} image {'widths' if axis == 'u' else 'heights'} of the image",
    )


SUBJECT_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,31}")
"""A subject id (metadata ``subject``): 1 to 32 ASCII letters, digits, ``_`` or ``-``, starting
with a letter or digit (e.g. ``S01``)."""

TRIAL_PATTERN = re.compile(r"[1-9][0-9]{0,3}")
"""A trial number (metadata ``trial``): a decimal integer 1 to 9999, without leading zeros."""

TRIAL_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A trial id (the file name without ``.mcap``): 1 to 64 ASCII letters, digits, ``_``, ``-``
or ``.``, starting with a letter or digit (e.g. ``S01_T03_obstacle``). Ids become file names,
table keys and report text, so nothing else is allowed in them."""

METADATA_KEY_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
"""A key of the ``recording`` metadata record."""


def id_problem(kind: str, value: object) -> str | None:
    """Why ``value`` is not a valid ``kind`` id (``"subject"``, ``"trial"``, ``"trial id"``),
    or None when it is."""
    pattern = {"subject": SUBJECT_PATTERN, "trial": TRIAL_PATTERN, "trial id": TRIAL_ID_PATTERN}[
        kind
    ]
    if isinstance(value, str) and pattern.fullmatch(value):
        return None
    shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
    return f"{kind} {shown} does not match the pattern {pattern.pattern!r}"
