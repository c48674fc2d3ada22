"""LASA .mat loader on files written with scipy (cell array and struct array layouts)."""

import numpy as np
import pytest
import scipy.io

from models.lasa import LasaFormatError, load_lasa


def _demo(rng, n=50, dt=0.01):
    pos = np.cumsum(rng.normal(size=(2, n)), axis=1)
    vel = np.gradient(pos, dt, axis=1)
    acc = np.gradient(vel, dt, axis=1)
    return {"pos": pos, "vel": vel, "acc": acc, "t": np.arange(n)[None] * dt, "dt": dt}


def test_cell_array_of_structs(tmp_path):
    rng = np.random.default_rng(0)
    raw = [_demo(rng, n=40 + i) for i in range(3)]
    cell = np.empty((1, 3), dtype=object)
    for i, d in enumerate(raw):
        cell[0, i] = d
    path = tmp_path / "Angle.mat"
    scipy.io.savemat(path, {"demos": cell, "dt": 0.01})
    demos = load_lasa(path)
    assert len(demos) == 3
    for d, r in zip(demos, raw, strict=True):
        assert d.pos.shape == (r["pos"].shape[1], 2)
        np.testing.assert_array_equal(d.pos, r["pos"].T)
        np.testing.assert_array_equal(d.vel, r["vel"].T)
        np.testing.assert_array_equal(d.acc, r["acc"].T)
        np.testing.assert_allclose(d.t, r["t"].ravel())
        assert d.dt == pytest.approx(0.01)


def test_struct_array(tmp_path):
    rng = np.random.default_rng(1)
    raw = [_demo(rng, n=30) for _ in range(2)]
    dtype = [(k, object) for k in ("pos", "vel", "acc", "t", "dt")]
    arr = np.empty((1, 2), dtype=dtype)
    for i, d in enumerate(raw):
        for k in d:
            arr[0, i][k] = d[k]
    path = tmp_path / "S.mat"
    scipy.io.savemat(path, {"demos": arr})
    demos = load_lasa(path)
    assert len(demos) == 2
    np.testing.assert_array_equal(demos[1].pos, raw[1]["pos"].T)


def test_file_level_dt_and_missing_acc(tmp_path):
    d = _demo(np.random.default_rng(2), dt=0.02)
    del d["dt"], d["acc"]
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = d
    path = tmp_path / "x.mat"
    scipy.io.savemat(path, {"demos": cell, "dt": 0.02})
    (demo,) = load_lasa(path)
    assert demo.dt == pytest.approx(0.02)
    np.testing.assert_allclose(demo.acc, np.gradient(d["vel"].T, 0.02, axis=0))


def _write(tmp_path, demo, name="bad.mat"):
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = demo
    path = tmp_path / name
    scipy.io.savemat(path, {"demos": cell})
    return path


def test_bad_files(tmp_path):
    rng = np.random.default_rng(3)
    no_demos = tmp_path / "nodemos.mat"
    scipy.io.savemat(no_demos, {"other": np.zeros(3)})
    with pytest.raises(LasaFormatError, match="no variable 'demos'"):
        load_lasa(no_demos)
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"this is not a mat file at all" * 10)
    with pytest.raises(LasaFormatError, match="not a readable"):
        load_lasa(junk)
    with pytest.raises(FileNotFoundError):
        load_lasa(tmp_path / "missing.mat")
    d = _demo(rng)
    del d["pos"]
    with pytest.raises(LasaFormatError, match="missing field 'pos'"):
        load_lasa(_write(tmp_path, d))
    d = _demo(rng)
    d["vel"] = d["vel"][:, :-5]
    with pytest.raises(LasaFormatError, match="'vel' has"):
        load_lasa(_write(tmp_path, d))
    d = _demo(rng)
    d["pos"][0, 3] = np.nan
    with pytest.raises(LasaFormatError, match="NaN"):
        load_lasa(_write(tmp_path, d))
    d = _demo(rng)
    d["vel"] = d["vel"][:1]
    with pytest.raises(LasaFormatError, match="must be n_dims x N"):
        load_lasa(_write(tmp_path, d))
