"""Model selection: k-fold CV over demonstrations, grid search, metrics."""

import numpy as np
import pytest

from models.selection import (
    cross_validate,
    grid_search,
    moving_mask,
    trajectory_rmse,
    velocity_metrics,
)
from tests._shapes import ShapeDemo, make_demos


@pytest.fixture(scope="module")
def demos():
    # 5 demos, downsampled to 200 samples each to keep the grid small
    out = []
    for d in make_demos("c_shape", n_demos=5):
        step = 5
        out.append(ShapeDemo(pos=d.pos[::step], vel=d.vel[::step], dt=d.dt * step))
    return out


def test_metrics_closed_form():
    a = np.zeros((4, 2))
    b = np.tile([3.0, 4.0], (4, 1))
    assert trajectory_rmse(a, b) == pytest.approx(np.sqrt(12.5))
    m = velocity_metrics(np.array([[1.0, 0.0], [0.0, 2.0]]), np.array([[2.0, 0.0], [1.0, 0.0]]))
    assert m["direction_error"] == pytest.approx(0.5)  # |1 - 1| and |1 - 0|
    assert m["velocity_rmse"] == pytest.approx(np.mean([np.sqrt(0.5), np.sqrt(2.5)]))


def test_moving_samples_are_over_a_fifth_of_each_demos_peak_speed():
    slow = np.array([[0.0, 0.1], [3.0, 4.0], [0.5, 0.0], [1.1, 0.0]])  # peak 5: over 1 moves
    fast = 10.0 * slow  # its own peak: the same samples move
    mask = moving_mask([slow, fast])
    assert mask.tolist() == [False, True, False, True] * 2


def test_cross_validation_holds_out_every_demo_once(demos):
    res = cross_validate(demos, {"n_components": 2, "max_iter": 30}, n_folds=10)
    assert len(res["demo_rmse"]) == len(demos)  # leave-one-demo-out with 5 demos
    assert res["mean_rmse"] == pytest.approx(np.mean(res["demo_rmse"]))
    assert np.isfinite(res["mean_rmse"]) and res["mean_rmse"] > 0


def test_grid_search_picks_the_lowest_cv_rmse(demos):
    grid = {"n_components": [1, 3], "objective": ["mse"], "max_iter": [5, 80]}
    result = grid_search(demos, grid, n_folds=10, random_state=0)
    assert len(result.results) == 4
    scores = {tuple(sorted(r["params"].items())): r["mean_rmse"] for r in result.results}
    assert result.best_score == min(scores.values())
    assert result.best_params["n_components"] == 3  # one linear DS cannot draw a C
    d = result.to_dict()
    assert d["metric"] == "trajectory_rmse" and d["n_folds"] == 5
    print(f"\n[selection] best {result.best_params} rmse {result.best_score:.3f}")


def test_accepts_mappings_and_validates(demos):
    as_dicts = [{"pos": d.pos, "dt": d.dt} for d in demos[:3]]  # vel differentiated
    res = cross_validate(as_dicts, {"n_components": 1, "max_iter": 10}, n_folds=3)
    assert len(res["demo_rmse"]) == 3
    with pytest.raises(ValueError, match="at least 2"):
        cross_validate(demos[:1], {"n_components": 1})
    with pytest.raises(ValueError, match="'pos'"):
        cross_validate([{"dt": 0.1}, {"dt": 0.1}], {"n_components": 1})
