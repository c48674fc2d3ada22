"""Model files: round trips without pickle, headers, version and format errors."""

import json

import numpy as np
import pytest

from models.cds import CDS, HUMAN_TIMING, CDSConfig
from models.gmr import GMR
from models.model_io import (
    FORMAT,
    FORMAT_VERSION,
    ModelFileError,
    load_model,
    read_header,
    save_model,
)
from models.rest_posture import RestPostureModel
from models.seds import SEDS
from tests._shapes import make_cds_demos, make_demos, split, stack


@pytest.fixture(scope="module")
def seds():
    X, V = stack(split(make_demos("spiral", n_samples=200))[0])
    return SEDS(n_components=3, max_iter=40).fit(X, V), X


@pytest.fixture(scope="module")
def cds():
    demos = make_cds_demos(n_demos=4, dt=0.02)
    return CDS(CDSConfig(max_iter=40), random_state=1).fit(demos), demos


def test_gmr_round_trip(tmp_path):
    X = np.random.default_rng(0).normal(size=(300, 4))
    m = GMR(n_components=2, reg_covar=1e-5).fit(X).precompute([0, 2], [1, 3])
    path = save_model(tmp_path / "gmr.npz", m)
    back = load_model(path)
    assert isinstance(back, GMR) and back.reg_covar == 1e-5
    np.testing.assert_array_equal(back.predict(X[:, [0, 2]]), m.predict(X[:, [0, 2]]))


def test_seds_round_trip_and_header(tmp_path, seds):
    m, X = seds
    path = save_model(tmp_path / "seds.npz", m)
    back = load_model(path)
    np.testing.assert_array_equal(back.predict(X), m.predict(X))
    np.testing.assert_array_equal(back.A_, m.A_)
    assert back.n_iter_ == m.n_iter_ and back.objective == m.objective
    head = read_header(path)
    assert head["format"] == FORMAT and head["version"] == FORMAT_VERSION
    assert head["class"] == "SEDS"
    assert head["fitted"]["n_dims"] == 3 and head["hyper_parameters"]["n_components"] == 3
    assert head["arrays"]["A"]["shape"] == [3, 3, 3]
    with np.load(path, allow_pickle=False) as npz:  # no object arrays inside
        assert all(npz[k].dtype != object for k in npz.files)


def test_rest_posture_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.uniform(size=(400, 3))
    q = np.sin(x @ rng.normal(size=(3, 4)))
    m = RestPostureModel(n_components=3).fit(x, q)
    back = load_model(save_model(tmp_path / "rest.npz", m))
    np.testing.assert_array_equal(back.predict(x), m.predict(x))


def test_cds_round_trip(tmp_path, cds):
    m, demos = cds
    back = load_model(save_model(tmp_path / "sub" / "cds.npz", m))
    d = demos[0]
    a = m.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], 0.02, 100)
    b = back.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], 0.02, 100)
    for key in ("xi_e", "xi_a", "xi_h"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert back.config == m.config and back.arm_tol_ == m.arm_tol_


def test_gated_cds_round_trip(tmp_path):
    demos = make_cds_demos(n_demos=4, dt=0.02, seed=2, saccade_s=0.06)
    m = CDS(CDSConfig(max_iter=40, **HUMAN_TIMING), random_state=1).fit(demos)
    back = load_model(save_model(tmp_path / "gated_cds.npz", m))
    assert back.gated and back.config == m.config and back.speed_a_ == m.speed_a_
    d = demos[0]
    a = m.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], 0.02, 100)
    b = back.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], 0.02, 100)
    for key in ("xi_e", "xi_a", "xi_h", "phase"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_atomic_write_leaves_no_temporaries(tmp_path, seds):
    save_model(tmp_path / "m.npz", seds[0])
    save_model(tmp_path / "m.npz", seds[0])  # overwrite
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]


def _rewrite_header(src, dst, **changes):
    with np.load(src, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    head = json.loads(str(data["__header__"]))
    head.update(changes)
    data["__header__"] = np.array(json.dumps(head))
    np.savez(dst, **data)


def test_wrong_version_format_and_class(tmp_path, seds):
    src = save_model(tmp_path / "ok.npz", seds[0])
    _rewrite_header(src, tmp_path / "v99.npz", version=99)
    with pytest.raises(ModelFileError, match="version 99 is not supported"):
        load_model(tmp_path / "v99.npz")
    _rewrite_header(src, tmp_path / "fmt.npz", format="something-else")
    with pytest.raises(ModelFileError, match="format"):
        load_model(tmp_path / "fmt.npz")
    _rewrite_header(src, tmp_path / "cls.npz", **{"class": "Mystery"})
    with pytest.raises(ModelFileError, match="unknown model class"):
        load_model(tmp_path / "cls.npz")
    np.savez(tmp_path / "plain.npz", a=np.zeros(3))
    with pytest.raises(ModelFileError, match="__header__"):
        load_model(tmp_path / "plain.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="not a readable"):
        load_model(tmp_path / "junk.npz")


def test_save_errors(tmp_path):
    with pytest.raises(ValueError, match="not fitted"):
        save_model(tmp_path / "x.npz", SEDS())
    with pytest.raises(TypeError, match="cannot save"):
        save_model(tmp_path / "x.npz", object())


def _grasp_demos():
    T, H, F, A = [], [], [], []
    for k, dur in enumerate((1.0, 1.3, 1.2)):
        t = np.linspace(0.0, dur, 30 + k)
        s = 10 * (t / dur) ** 3 - 15 * (t / dur) ** 4 + 6 * (t / dur) ** 5
        h = np.stack([0.3 * s, 0.03 * np.sin(np.pi * s), 0.05 * s], axis=1)
        T.append(t)
        H.append(h)
        F.append(0.8 + 0.1 * np.sin(np.pi * s) - 0.1 * s)
        A.append(h[-1] - h[-5])
    return T, H, F, A


def test_dmp_round_trip_predicts_the_same(tmp_path):
    from models.dmp import DMP

    T, H, _, _ = _grasp_demos()
    m = DMP(n_weights_per_dim=8, eta=0.25).fit(T, H)
    back = load_model(save_model(tmp_path / "dmp.npz", m))
    assert isinstance(back, DMP) and back.eta == 0.25 and back.n_demos_ == 3
    t = np.linspace(0.0, 2.0, 50)
    g = np.array([0.2, -0.1, 0.1])
    np.testing.assert_array_equal(back.predict(t, None, g), m.predict(t, None, g))
    np.testing.assert_array_equal(back.unscaled_dims_, m.unscaled_dims_)


def test_grasp_primitives_round_trip_and_header(tmp_path):
    from models.dmp import GraspPrimitives

    T, H, F, A = _grasp_demos()
    m = GraspPrimitives(n_weights_per_dim=8, eta=0.25, task_frame=True).fit(T, H, F, A)
    path = save_model(tmp_path / "grasp.npz", m, created_by="test")
    head = read_header(path)
    assert head["class"] == "GraspPrimitives" and head["hyper_parameters"]["task_frame"] is True
    assert {"transport.weights", "fingers.weights"} <= set(head["arrays"])
    with np.load(path, allow_pickle=False) as npz:  # loads without pickle
        assert "__header__" in npz.files
    back = load_model(path)
    t = np.linspace(0.0, 2.0, 60)
    args = ([0.1, -0.3, 0.7], [0.35, -0.05, 0.72], [0.6, 0.8, 0.0])
    np.testing.assert_array_equal(back.transport(t, *args)[0], m.transport(t, *args)[0])
    np.testing.assert_array_equal(
        back.fingers(t, [1.0, 1.0, 1.0], [0.6, 0.6, 0.7]),
        m.fingers(t, [1.0, 1.0, 1.0], [0.6, 0.6, 0.7]),
    )
