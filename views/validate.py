"""Rerun view of the robot trials (stage ``validate``): ``out/rerun/validate_<experiment>.rrd``.

The representative trials: the robot (its visual meshes, animated by per-step link transforms),
the objects (cylinders), the gaze ray, the palm path, the ``||xi_e||``, ``||xi_a||``,
``||xi_h||`` time series and the perturbation markers, with a blueprint that puts the 3D view
beside the state plots.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from artifacts import rerun_file
from sim.robot.visual_model import LinkVisual, load_obj


def write_validate_view(
    logs: Sequence[tuple[dict, dict]],
    path: Path | str,
    every: int = 2,
    visuals: Sequence[LinkVisual] = (),
) -> Path:
    """The trials of ``logs`` ((row, log) pairs), every ``every``-th control step; the robot is
    drawn with its visual meshes (``visuals``, :func:`sim.robot.visual_model.link_visuals`), or
    with a box per link where none are given."""
    names = [f"{row['scenario']}_seed{row['seed']}" for row, _ in logs]
    first = names[0] if names else "trial"
    with rerun_file(path, "reach_grasp_validate", "validate", _blueprint(first)) as stream:
        for name, (row, log) in zip(names, logs, strict=True):
            _log_trial(stream, f"/{name}", row, log, every, visuals)
    return Path(path)


def _log_meshes(stream, root: str, link_names: Sequence[str], visuals: Sequence[LinkVisual]):
    """The visual meshes, static, each in its link's frame (a child entity of the link)."""
    import rerun as rr

    for k, v in enumerate(visuals):
        vertices, triangles = load_obj(v.mesh)
        ent = f"{root}/robot/{link_names[v.link + 1]}/visual_{k}"
        stream.log(
            ent,
            rr.Transform3D(translation=v.pose[:3], quaternion=v.pose[3:], scale=v.scale),
            static=True,
        )
        color = (np.asarray(v.rgba) * 255).astype(np.uint8)
        stream.log(
            ent,
            rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles, albedo_factor=color),
            static=True,
        )


def _blueprint(first: str) -> Any:
    import rerun.blueprint as rrb

    plots = [
        rrb.TimeSeriesView(name=label, origin=f"/states/{first}/{key}")
        for key, label in (
            ("xi_e", "||xi_e|| (px)"),
            ("xi_a", "||xi_a|| (m)"),
            ("xi_h", "||xi_h||"),
        )
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="robot", origin=f"/{first}"),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _log_trial(
    stream, root: str, row: dict, log: dict, every: int, visuals: Sequence[LinkVisual]
) -> None:
    import rerun as rr

    t = np.asarray(log["t"])[::every]
    times = [rr.TimeColumn("sim_time", duration=t)]
    stream.log(
        root,
        rr.TextDocument(
            f"{row['scenario']} seed {row['seed']}: success={row['success']} "
            f"failure={row['failure']} ({row['cause']})"
        ),
        static=True,
    )
    if "links" in log:
        poses = np.asarray(log["links"])[::every]
        for k, (lname, box) in enumerate(zip(log["link_names"], log["link_boxes"], strict=True)):
            ent = f"{root}/robot/{lname}"
            stream.send_columns(
                ent,
                indexes=times,
                columns=rr.Transform3D.columns(
                    translation=poses[:, k, :3], quaternion=poses[:, k, 3:]
                ),
            )
            if not visuals and np.any(box[3:] > 0):
                stream.log(
                    ent,
                    rr.Boxes3D(centers=[box[:3]], half_sizes=[box[3:]], colors=[[180, 180, 190]]),
                    static=True,
                )
        if visuals:
            _log_meshes(stream, root, log["link_names"], visuals)
    for obj, color, size in (
        ("target", [220, 40, 40], row.get("_target_size")),
        ("obstacle", [230, 200, 50], row.get("_obstacle_size")),
    ):
        pos = np.asarray(log[obj])[::every]
        ok = np.all(np.isfinite(pos), axis=1)
        if not ok.any():
            continue
        radius, height = size if size else (0.02, 0.2)
        ent = f"{root}/{obj}"
        stream.send_columns(
            ent,
            indexes=[rr.TimeColumn("sim_time", duration=t[ok])],
            columns=rr.Transform3D.columns(translation=pos[ok]),
        )
        stream.log(
            ent, rr.Cylinders3D(lengths=[height], radii=[radius], colors=[color]), static=True
        )
    palm = np.asarray(log["palm"])
    stream.log(f"{root}/palm_path", rr.LineStrips3D([palm], colors=[[60, 120, 230]]), static=True)
    if "eye" in log:
        eye = np.asarray(log["eye"])[::every]
        gaze = np.asarray(log["gaze_point"])[::every]
        strips = np.stack([eye, gaze], axis=1)
        stream.send_columns(
            f"{root}/gaze_ray",
            indexes=times,
            columns=rr.LineStrips3D.columns(strips=strips).partition([1] * len(strips)),
        )
    name = root.strip("/")
    for key in ("xi_e", "xi_a", "xi_h"):
        norms = np.linalg.norm(np.asarray(log[key]), axis=1)[::every]
        stream.send_columns(
            f"/states/{name}/{key}",
            indexes=times,
            columns=rr.Scalars.columns(scalars=norms),
        )
    for ev in log.get("events", []):
        stream.set_time("sim_time", duration=float(ev["t"]))
        stream.log(f"{root}/events", rr.TextLog(f"{ev['kind']} -> {np.round(ev['to'], 3)}"))
        stream.log(
            f"{root}/perturbation",
            rr.Points3D([np.asarray(ev["to"], float)[:3]], radii=[0.01], colors=[[255, 0, 255]]),
        )
        for key in ("xi_e", "xi_a", "xi_h"):
            stream.log(f"/states/{name}/perturbation_{key}", rr.TextLog(ev["kind"]))
