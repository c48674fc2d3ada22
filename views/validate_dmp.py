"""Rerun view of the grasping-in-clutter trials (stage ``validate_dmp``): ``validate_dmp.rrd``.

Per representative scene (entity ``/scene_<index>``): the bodies (boxes and cylinders), the two
eye cameras with their images, the descriptors the robot extracted (green: the target's model,
orange: clutter) and the oracle's (grey), the hand detractor of the ECVD-DMP as arrows in its
task plane at a few phases (``phase`` timeline), and every method's planned (thin) and executed
(thick) palm paths with the palm moving along them (``sim_time`` timeline) and its outcome.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from artifacts import rerun_file
from models.ecvd import ECVDs

COLOURS = {
    "via_points": [60, 180, 60],
    "dmp": [60, 110, 230],
    "ecvd_dmp": [220, 50, 220],
    "ecvd_dmp_no_supervisor": [230, 170, 30],
    "ecvd_dmp_no_fields": [40, 200, 210],
    "ecvd_dmp_oracle": [120, 120, 120],
}
FIELD_PHASES: tuple[float, ...] = (0.9, 0.6, 0.35, 0.15)
"""Phases ``x`` of the canonical system at which the hand field is drawn."""


def write_validate_dmp_view(
    scenes: Sequence[tuple[dict[str, Any], dict[str, dict], list[dict]]], path: Path | str
) -> Path:
    """The scenes of ``scenes`` ((observation, logs by method, rows) triples)."""
    with rerun_file(path, "reach_grasp_validate_dmp", "validate_dmp") as stream:
        for obs, logs, rows in scenes:
            _log_scene(stream, obs, logs, rows)
    return Path(path)


def _log_bodies(stream, root: str, scene) -> None:
    import rerun as rr

    for b in scene.bodies:
        for k, p in enumerate(b.parts):
            colour = [int(255 * c) for c in b.rgba[:3]]
            q = rr.Quaternion(xyzw=list(p.quaternion()))
            if p.shape == "box":
                arch = rr.Boxes3D(
                    centers=[p.centre], half_sizes=[[0.5 * s for s in p.size]], quaternions=[q],
                    colors=[colour],
                )  # fmt: skip
            else:
                arch = rr.Cylinders3D(
                    lengths=[p.height], radii=[p.size[0]], centers=[p.centre], colors=[colour]
                )
            stream.log(f"{root}/bodies/{b.name}/{k}", arch, static=True)


def _log_descriptors(stream, root: str, d: ECVDs, target_label: int) -> None:
    import rerun as rr

    for name, keep, colour in (("target", True, [40, 220, 60]), ("clutter", False, [255, 140, 0])):
        part = d.select(target_label, keep=keep)
        if len(part):
            stream.log(
                f"{root}/{name}",
                rr.LineStrips3D(part.segments(0.004), colors=colour, radii=0.0008),
                static=True,
            )


def _log_cameras(stream, root: str, obs: dict[str, Any]) -> None:
    import rerun as rr

    for eye in ("left", "right"):
        rgb = obs[f"{eye}_rgb"]
        pos, rot, f = obs[f"{eye}_pose"]
        h, w = rgb.shape[:2]
        base = f"{root}/camera_{eye}"
        stream.log(base, rr.Transform3D(translation=pos, mat3x3=rot), static=True)
        stream.log(
            f"{base}/image",
            rr.Pinhole(focal_length=f, width=w, height=h, camera_xyz=rr.ViewCoordinates.RDF),
            static=True,
        )
        stream.log(f"{base}/image", rr.Image(rgb), static=True)


def _log_field(stream, root: str, log: dict[str, Any]) -> None:
    import rerun as rr

    from sim.robot.clutter_controllers import field_grid

    field = log.get("hand_field")
    info = log.get("plan_info", {})
    if field is None:
        return
    frame = info.get("frame")
    palm = np.asarray(log["plan_palm"])
    g = palm[-1]
    if frame is not None:
        local_start = (palm[0] - palm[0]) @ np.asarray(frame).T
        local_goal = (g - palm[0]) @ np.asarray(frame).T
        lo = np.minimum(local_start, local_goal)[:2] - 0.08
        hi = np.maximum(local_start, local_goal)[:2] + 0.08
        extent = (lo[0], hi[0], lo[1], hi[1])
        origin = palm[0]
    else:
        origin = np.array([*g[:2], g[2]])
        extent = (-0.3, 0.1, -0.3, 0.1)
    for x in FIELD_PHASES:
        stream.set_time("phase", duration=float(1.0 - x))
        pts, push = field_grid(field, frame, origin, x, extent, 15)
        scale = 0.02 / max(float(np.max(np.linalg.norm(push, axis=1))), 1e-9)
        stream.log(
            f"{root}/hand_field", rr.Arrows3D(origins=pts, vectors=scale * push, radii=0.0006)
        )


def _log_methods(stream, root: str, logs: dict[str, dict], rows: list[dict]) -> None:
    import rerun as rr

    outcome = {r["method"]: r for r in rows}
    for method, log in logs.items():
        colour = COLOURS.get(method, [200, 200, 200])
        base = f"{root}/methods/{method}"
        if "plan_palm" in log:
            stream.log(
                f"{base}/planned",
                rr.LineStrips3D([log["plan_palm"]], colors=colour, radii=0.0008),
                static=True,
            )
        palm = np.asarray(log["palm"])
        if len(palm):
            stream.log(
                f"{base}/executed",
                rr.LineStrips3D([palm], colors=colour, radii=0.002),
                static=True,
            )
            t = np.asarray(log["t"])
            stream.send_columns(
                f"{base}/palm",
                indexes=[rr.TimeColumn("sim_time", duration=t)],
                columns=rr.Points3D.columns(positions=palm, radii=np.full(len(t), 0.008)),
            )
        r = outcome.get(method, {})
        stream.log(
            f"{base}/outcome",
            rr.TextDocument(
                f"{method}: success={r.get('success')} failure={r.get('failure')}\n{r.get('cause')}"
            ),
            static=True,
        )


def _log_scene(stream, obs: dict[str, Any], logs: dict[str, dict], rows: list[dict]) -> None:
    import rerun as rr

    from sim.robot.clutter_scene import TARGET_LABEL

    scene = obs["scene"]
    root = f"/scene_{scene.index:02d}"
    g = scene.grasp
    stream.log(
        root,
        rr.TextDocument(
            f"scene {scene.index} (seed {scene.seed}): approach yaw {g.approach_yaw:.2f} rad, "
            f"palm {g.height:+.3f} m above the target centre, {len(scene.obstacles)} obstacles"
        ),
        static=True,
    )
    _log_bodies(stream, root, scene)
    _log_cameras(stream, root, obs)
    _log_descriptors(stream, f"{root}/descriptors/seen", obs["seen"], TARGET_LABEL)
    stream.log(
        f"{root}/descriptors/oracle",
        rr.LineStrips3D(obs["oracle"].segments(0.003), colors=[150, 150, 150], radii=0.0004),
        static=True,
    )
    stream.log(
        f"{root}/grasp",
        rr.Arrows3D(origins=[np.asarray(g.point) - 0.08 * g.approach], vectors=[0.08 * g.approach]),
        static=True,
    )
    if "ecvd_dmp" in logs:
        _log_field(stream, root, logs["ecvd_dmp"])
    _log_methods(stream, root, logs, rows)
