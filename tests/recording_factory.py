"""A tiny hand-made trial in the recording format, for format and ingest tests.

Independent of the synthetic rig on purpose: the format tests must not depend on the generator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from recording import vocabulary as fmt

POSTURE = np.array([0.0, 0.1, 0.0, 0.5, 0.2, 0.2, 1.2, 0.2, 0.0, 0.1])
"""A seated reaching posture (rad, order of ``IMU_JOINTS``), well inside the joints' ranges."""


@dataclass
class SimpleTrial:
    metadata: dict
    glove_calibration: dict
    camera_intrinsics: dict
    truth: dict
    streams: dict = field(default_factory=dict)


def make_trial(condition: str = "free", duration_s: float = 2.0, seed: int = 0) -> SimpleTrial:
    """A constant-speed reach with clocks offset per device; values are simple and finite."""
    rng = np.random.default_rng(seed)
    offsets = {"gaze": 0.1, "imu": -0.05, "glove": 0.02, "stereo": 0.2}
    streams: dict[str, dict[str, np.ndarray]] = {}

    def clock(dev: str, t: np.ndarray) -> np.ndarray:
        return np.round((t + offsets[dev]) * 1e9).astype(np.int64) + 1_000_000_000

    def times(rate: float) -> np.ndarray:
        return np.arange(0.0, duration_s, 1.0 / rate)

    t = times(25.0)
    n = len(t)
    obst = condition == "obstacle"
    gaze = {
        "log_time_ns": clock("gaze", t),
        "seq": np.arange(n),
        "gaze_px": np.c_[320 + 10 * t, 240 - 5 * t],
        "target_px": np.tile([400.0, 200.0], (n, 1)),
    }
    if obst:
        gaze["obstacle_px"] = np.tile([350.0, 220.0], (n, 1))
    streams["/gaze"] = gaze
    streams["/imu/joints"] = {
        "log_time_ns": clock("imu", t),
        "seq": np.arange(n),
        "angles": POSTURE + 0.1 * rng.standard_normal((n, len(fmt.IMU_JOINTS))),
    }
    streams["/glove"] = {
        "log_time_ns": clock("glove", t),
        "seq": np.arange(n),
        "counts": rng.integers(1000, 3000, (n, len(fmt.GLOVE_SENSORS))),
    }
    ts = times(100.0)
    m = len(ts)
    stereo = {
        "log_time_ns": clock("stereo", ts),
        "seq": np.arange(m),
        "hand": np.c_[0.1 * ts, 0.2 * ts, 0.05 + 0 * ts],
        "target": np.tile([0.2, 0.4, 0.08], (m, 1)),
    }
    if obst:
        stereo["obstacle"] = np.tile([0.1, 0.2, 0.1], (m, 1))
    streams["/stereo/points"] = stereo
    pulses = np.arange(int(duration_s))
    devs = np.repeat(np.array(fmt.DEVICES), len(pulses))
    pidx = np.tile(pulses, len(fmt.DEVICES))
    sync_t = np.concatenate([clock(d, pulses + 0.5) for d in fmt.DEVICES])
    order = np.argsort(sync_t, kind="stable")
    streams["/sync"] = {"log_time_ns": sync_t[order], "pulse": pidx[order], "device": devs[order]}
    streams["/events"] = {
        "log_time_ns": np.array([1_300_000_000, 1_000_000_000 + int(duration_s * 0.9e9)]),
        "event": np.array(["start_cue", "grasped"]),
    }
    return SimpleTrial(
        metadata={"subject": "S01", "trial": 1, "condition": condition, "handedness": "right"},
        glove_calibration={"offset": [2000.0] * 14, "gain": np.zeros((14, 9)).tolist()},
        camera_intrinsics={"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480},
        truth={"clocks": {d: {"offset_s": o, "drift": 0.0} for d, o in offsets.items()}},
        streams=streams,
    )
