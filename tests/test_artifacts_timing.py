"""Wall-clock measurements split off results by name, and put back."""

import pandas as pd

from artifacts.timing import is_timing, merge_timing, split_timing, split_timing_columns


def test_timing_names_and_results_apart():
    for name in ("wall_time_s", "cpu_time_s", "ctrl_ms_max", "replan_ms_max", "fit_time_s",
                 "mean_fit_time_s", "timing_s", "realtime_factor_median", "real_time_factor",
                 "plan_compute_within_control_period", "trial_wall_s_mean"):  # fmt: skip
        assert is_timing(name), name
    for name in ("sim_time_s", "jump_time_s", "completion_time_s", "grasp_error_ms",
                 "clock_offset_error_ms", "timeout_s", "replan_latency_steps", "velocity_rmse",
                 "wall_timeout"):  # fmt: skip
        assert not is_timing(name), name


def test_split_and_merge_nested_summaries():
    data = {
        "n": 3,
        "timing_s": {"total": 1.0, "fit": 0.5},
        "scenarios": {"free": {"success_rate": 1.0, "wall_time_s_mean": 2.0}},
        "only_timing": {"ctrl_ms_max": 4.0},
        "empty": {},
        "done": {"ok": True, "realtime_factor_median_ge_3": False},
        "results": [{"k": 2, "mean_fit_time_s": 0.1}, {"k": 3, "mean_fit_time_s": 0.2}],
        "plain": [{"k": 1}],
        "numbers": [1, 2],
    }
    kept, timed = split_timing(data)
    assert kept == {
        "n": 3,
        "scenarios": {"free": {"success_rate": 1.0}},
        "empty": {},
        "done": {"ok": True},
        "results": [{"k": 2}, {"k": 3}],
        "plain": [{"k": 1}],
        "numbers": [1, 2],
    }
    assert timed == {
        "timing_s": {"total": 1.0, "fit": 0.5},
        "scenarios": {"free": {"wall_time_s_mean": 2.0}},
        "only_timing": {"ctrl_ms_max": 4.0},
        "done": {"realtime_factor_median_ge_3": False},
        "results": [{"mean_fit_time_s": 0.1}, {"mean_fit_time_s": 0.2}],
    }
    assert merge_timing(kept, timed) == data


def test_split_columns_keeps_rows_and_ids():
    t = pd.DataFrame({"id": [1, 2], "sim_time_s": [1.0, 2.0], "wall_time_s": [0.3, 0.4]})
    kept, timing = split_timing_columns(t, ["id"])
    assert list(kept.columns) == ["id", "sim_time_s"]
    assert list(timing.columns) == ["id", "wall_time_s"]
    assert timing["wall_time_s"].tolist() == [0.3, 0.4]
