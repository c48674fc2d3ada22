"""Rerun view of one raw recording: every stream on its own device timeline.

Gaze in the scene-camera image plane, stereo points as 3D trajectories, IMU joint angles and
glove sensors as time series. Bulk data goes through ``send_columns``; the file carries a default
blueprint so it opens laid out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from artifacts import rerun_file
from recording import vocabulary as fmt
from recording.reader import Recording

_TIMELINE = {topic: f"{spec.device}_clock" for topic, spec in fmt.TOPICS.items()}


def _seconds(frame) -> np.ndarray:
    return frame["log_time_ns"].to_numpy(dtype=np.int64) * 1e-9


def blueprint() -> rrb.Blueprint:
    """Gaze image, 3D stereo scene, and the joint and glove time series side by side."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="gaze (scene camera, px)", origin="/gaze"),
                rrb.Spatial3DView(name="stereo points (table frame, m)", origin="/stereo"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="IMU joints (rad)", origin="/imu"),
                rrb.TimeSeriesView(name="glove (counts)", origin="/glove"),
            ),
        ),
        collapse_panels=True,
    )


def log_recording(rec: Recording, stream: rr.RecordingStream) -> None:
    """Log one recording's raw streams into ``stream``."""
    label = f"{rec.metadata['subject']} trial {rec.metadata['trial']} ({rec.metadata['condition']})"
    stream.log("/", rr.TextDocument(f"Raw recording {rec.path.name}: {label}"), static=True)

    gaze = rec.frames["/gaze"]
    if rec.camera_intrinsics:
        w, h = rec.camera_intrinsics["width"], rec.camera_intrinsics["height"]
        stream.log(
            "/gaze/frame",
            rr.LineStrips2D([[[0, 0], [w, 0], [w, h], [0, h], [0, 0]]], colors=[[90, 90, 90]]),
            static=True,
        )
    for name, color in (
        ("gaze", [255, 200, 0]),
        ("target", [0, 200, 80]),
        ("obstacle", [220, 40, 40]),
    ):
        u, v = gaze[f"{name}_u"].to_numpy(), gaze[f"{name}_v"].to_numpy()
        ok = np.isfinite(u)
        if not ok.any():
            continue
        stream.send_columns(
            f"/gaze/{name}",
            indexes=[rr.TimeColumn(_TIMELINE["/gaze"], duration=_seconds(gaze)[ok])],
            columns=rr.Points2D.columns(positions=np.c_[u[ok], v[ok]]),
        )
        stream.log(
            f"/gaze/{name}", rr.Points2D.from_fields(colors=[color], radii=[4.0]), static=True
        )

    stereo = rec.frames["/stereo/points"]
    ts = _seconds(stereo)
    for name, color in (
        ("hand", [255, 200, 0]),
        ("target", [0, 200, 80]),
        ("obstacle", [220, 40, 40]),
    ):
        xyz = stereo[[f"{name}_x", f"{name}_y", f"{name}_z"]].to_numpy()
        ok = np.isfinite(xyz).all(axis=1)
        if not ok.any():
            continue
        stream.send_columns(
            f"/stereo/{name}",
            indexes=[rr.TimeColumn(_TIMELINE["/stereo/points"], duration=ts[ok])],
            columns=rr.Points3D.columns(positions=xyz[ok]),
        )
        stream.log(
            f"/stereo/{name}", rr.Points3D.from_fields(colors=[color], radii=[0.01]), static=True
        )
    hand = stereo[["hand_x", "hand_y", "hand_z"]].to_numpy()
    stream.log("/stereo/hand_path", rr.LineStrips3D([hand], colors=[[255, 200, 0]]), static=True)

    for topic, names, root in (
        ("/imu/joints", fmt.IMU_JOINTS, "/imu"),
        ("/glove", fmt.GLOVE_SENSORS, "/glove"),
    ):
        frame = rec.frames[topic]
        t = _seconds(frame)
        for name in names:
            stream.send_columns(
                f"{root}/{name}",
                indexes=[rr.TimeColumn(_TIMELINE[topic], duration=t)],
                columns=rr.Scalars.columns(scalars=frame[name].to_numpy(dtype=float)),
            )

    events = rec.frames["/events"]
    for t_ns, event in zip(events["log_time_ns"], events["event"], strict=True):
        stream.set_time(_TIMELINE["/events"], duration=t_ns * 1e-9)
        stream.log("/events", rr.TextLog(str(event)))


def write_record_view(rec: Recording, path: Path | str) -> Path:
    """Write ``path`` (an ``.rrd``) with the view of one recording and its blueprint."""
    with rerun_file(path, "reach_grasp_record", f"record-{rec.path.stem}", blueprint()) as stream:
        log_recording(rec, stream)
    return Path(path)
