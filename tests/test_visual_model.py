"""The OBJ reader of the robot's visual meshes: numpy's fast path and the line parser agree."""

from __future__ import annotations

import numpy as np

from sim.robot.visual_model import _load_obj_lines, load_obj

PLAIN = "# a tetrahedron\nv 0 0 0\nv 1.5 0 0\nv 0 2.25 0\nv 0 0 -3e-2\nf 1 2 3\nf 1 2 4\nf 2 3 4\n"


def test_plain_triangles_take_the_fast_path_and_match_the_line_parser(tmp_path):
    path = tmp_path / "plain.obj"
    path.write_text(PLAIN)
    v, f = load_obj(path)
    v_ref, f_ref = _load_obj_lines(PLAIN)
    assert v.dtype == np.float32 and f.dtype == np.int32
    assert v.shape == (4, 3) and f.shape == (3, 3)
    assert v.tobytes() == v_ref.tobytes() and f.tobytes() == f_ref.tobytes()
    assert f.min() == 0 and f.max() == 3  # 0-based


def test_polygons_slashes_and_negative_indices_go_line_by_line(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\nf -1 -2 -3\n"
    path = tmp_path / "poly.obj"
    path.write_text(text)
    v, f = load_obj(path)
    assert v.shape == (4, 3)
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3], [3, 2, 1]])
