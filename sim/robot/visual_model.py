"""The robot's visual meshes as PyBullet loaded them, placed in each link's URDF frame.

For drawing the robot (the Rerun views): a mesh file per visual shape, its scale and colour, and
its pose in the frame of its link as the trial logs record it (``getLinkState``'s URDF link frame,
index 4 and 5; the base's centre-of-mass pose). PyBullet gives visual frames relative to the
link's centre of mass, so the inertial offset is composed in. Links merged by
``URDF_MERGE_FIXED_LINKS`` carry the visuals of the links merged into them.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as pb
from numpy.typing import NDArray


@dataclass(frozen=True)
class LinkVisual:
    """One visual mesh: the link it moves with (-1 = base), the mesh file, its scale, colour
    (RGBA 0..1) and pose in the link's URDF frame (xyz m, quaternion xyzw)."""

    link: int
    mesh: Path
    scale: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    pose: NDArray[np.float64]


def _inertial_offset(body: int, link: int, client: int) -> tuple[tuple, tuple]:
    """The centre-of-mass frame in the frame the logs record for the link: the URDF link frame
    for links, the centre of mass itself for the base (``getBasePositionAndOrientation``)."""
    if link < 0:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    state = pb.getLinkState(body, link, physicsClientId=client)
    return state[2], state[3]


def link_visuals(body: int, client: int) -> list[LinkVisual]:
    """Every mesh visual shape of ``body`` (other geometry types are left out)."""
    out = []
    for v in pb.getVisualShapeData(body, physicsClientId=client):
        link, geom, scale, filename, pos, orn, rgba = v[1], v[2], v[3], v[4], v[5], v[6], v[7]
        if geom != pb.GEOM_MESH or not filename:
            continue
        com_pos, com_orn = _inertial_offset(body, link, client)
        p, q = pb.multiplyTransforms(com_pos, com_orn, pos, orn)
        out.append(
            LinkVisual(
                link=int(link),
                mesh=Path(filename.decode()),
                scale=tuple(float(s) for s in scale),
                rgba=tuple(float(c) for c in rgba),
                pose=np.asarray([*p, *q], dtype=float),
            )
        )
    return out


#: an OBJ vertex line of three coordinates, and a triangle of positive vertex indices (no
#: texture or normal indices): the lines of the fast path of :func:`load_obj`
_VERTEX = re.compile(r"^v[ \t]+(\S+[ \t]+\S+[ \t]+\S+)[ \t]*$", re.M)
_TRIANGLE = re.compile(r"^f[ \t]+(\d+[ \t]+\d+[ \t]+\d+)[ \t]*$", re.M)


@functools.lru_cache(maxsize=256)
def load_obj(path: Path) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
    """(vertices (n, 3), triangles (m, 3), 0-based) of a triangulated Wavefront OBJ mesh, in the
    file's units (polygons are split into fans; texture and normal indices are dropped).

    A file of plain ``v x y z`` lines and ``f i j k`` triangles (the iCub's meshes) is parsed
    by numpy's C text reader; any other goes line by line (:func:`_load_obj_lines`)."""
    text = Path(path).read_text()
    verts, tris = _VERTEX.findall(text), _TRIANGLE.findall(text)
    n_v = len(re.findall(r"^v\s", text, re.M))
    n_f = len(re.findall(r"^f\s", text, re.M))
    if len(verts) != n_v or len(tris) != n_f:
        return _load_obj_lines(text)
    v = np.fromstring("\n".join(verts), dtype=np.float64, sep=" ").astype(np.float32)
    f = np.fromstring("\n".join(tris), dtype=np.int64, sep=" ")
    if v.size != 3 * n_v or f.size != 3 * n_f:  # a token numpy could not read
        return _load_obj_lines(text)
    return v.reshape(-1, 3), (f.reshape(-1, 3) - 1).astype(np.int32)


def _load_obj_lines(text: str) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
    """:func:`load_obj` of any OBJ text, line by line: polygons as fans, negative indices."""
    vertices, triangles = [], []
    for line in text.splitlines():
        if line.startswith("v "):
            vertices.append(line.split()[1:4])
        elif line.startswith("f "):
            idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
            triangles.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
    v = np.asarray(vertices, dtype=np.float32).reshape(-1, 3)
    f = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    f = np.where(f < 0, f + len(v), f - 1)  # OBJ indices are 1-based, negative from the end
    return v, f.astype(np.int32)


def robot_visuals(config) -> list[LinkVisual]:
    """The visual meshes of the robot of a world configuration (a world is built, then closed)."""
    import dataclasses

    from sim.robot.world import World

    world = World(dataclasses.replace(config, visuals=True))
    try:
        return link_visuals(world.robot, world.client)
    finally:
        world.close()
