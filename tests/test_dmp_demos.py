"""Demonstrations of the grasping DMPs from the clean cohort's tables."""

import numpy as np
import pandas as pd
import pytest
from _params import config

from learning.dmp_demos import (
    TABLE_TO_WORLD,
    DmpDemoConfig,
    PrimitivesConfig,
    finger_opening,
    fit_primitives,
    grasp_demos,
    reproduction_errors,
)
from sim.robot.hand import MOTOR_RANGES


def _tables(n=4):
    """Clean tables of ``n`` free and ``n`` obstacle trials: the hand moves 0.3 m away from
    the subject (table +y) and 0.05 m to the right (+x) and up; one trial is rejected."""
    rows, trials = [], []
    for k in range(2 * n):
        cond = "free" if k < n else "obstacle"
        tid = f"S01_T{k:02d}_{cond}"
        t = np.arange(0, 31) * 0.04
        s = 10 * (t / t[-1]) ** 3 - 15 * (t / t[-1]) ** 4 + 6 * (t / t[-1]) ** 5
        q = np.outer(1 - s, np.full(9, 0.2)) + np.outer(s, np.full(9, 0.8))
        for i, ti in enumerate(t):
            row = {"trial_id": tid, "condition": cond, "t": ti + 3.0}
            row.update(hand_x=0.05 * s[i], hand_y=0.3 * s[i], hand_z=0.03 + 0.05 * s[i])
            row.update({f"q_h_{j}": q[i, j] for j in range(9)})
            rows.append(row)
        trials.append({"trial_id": tid, "condition": cond, "rejected": k == 1})
    return pd.DataFrame(trials), pd.DataFrame(rows)


CFG = DmpDemoConfig(("free",), 0.25, (3, 4, 5, 6, 7))


def test_demos_are_kept_free_trials_in_the_robots_axes():
    trials, samples = _tables()
    demos = grasp_demos(samples, trials, CFG, MOTOR_RANGES)
    assert [d["trial_id"] for d in demos] == ["S01_T00_free", "S01_T02_free", "S01_T03_free"]
    d = demos[0]
    assert d["t"][0] == 0.0 and d["t"][-1] == pytest.approx(1.2)
    np.testing.assert_allclose(d["hand"][0], 0.0)
    # away from the subject is the robot's forward (+x), the subject's right its -y
    np.testing.assert_allclose(d["hand"][-1], [0.3, -0.05, 0.05], atol=1e-12)
    np.testing.assert_allclose(TABLE_TO_WORLD @ [0.05, 0.3, 0.05], [0.3, -0.05, 0.05])
    assert d["approach"] @ np.array([0.3, -0.05, 0.05]) / np.linalg.norm([0.3, -0.05, 0.05]) > 0.99


def test_finger_opening_is_one_minus_the_motor_closure():
    q = MOTOR_RANGES[:, 0] + 0.25 * (MOTOR_RANGES[:, 1] - MOTOR_RANGES[:, 0])
    np.testing.assert_allclose(finger_opening(q[None], MOTOR_RANGES, (3, 4, 5, 6, 7)), 0.75)


def test_no_usable_demonstration_says_what_to_check():
    trials, samples = _tables()
    with pytest.raises(ValueError, match=r"train_dmp\.demos\.conditions"):
        grasp_demos(samples, trials, DmpDemoConfig(("perturbed",), 0.25, (3,)), MOTOR_RANGES)
    with pytest.raises(ValueError, match="finger_motors"):
        DmpDemoConfig(("free",), 0.25, (9,))


def test_both_models_reproduce_their_demonstrations():
    trials, samples = _tables()
    demos = grasp_demos(samples, trials, CFG, MOTOR_RANGES)
    cfg = config("train_dmp.primitives", PrimitivesConfig)
    models = fit_primitives(demos, cfg)
    assert models["ecvd"].task_frame and models["ecvd"].eta == cfg.eta
    assert not models["standard"].task_frame and models["standard"].eta is None
    err = reproduction_errors(demos, models)
    for e in err.values():
        assert e["transport_rms_m"] < 0.01 and e["fingers_rms"] < 0.03
