"""The report's sections: each table's content from known inputs, the notes of absent inputs,
the banner's verdicts, and the field projection's closed forms."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from _params import raw

from analysis import paper_values as pv
from analysis.figures_models import field_slice, plane_basis
from analysis.report import Figure, Table, Text
from analysis.report_sections.banner import banner, paper_matches, provenance_section
from analysis.report_sections.bench import bench_rows, bench_section
from analysis.report_sections.cohort import cell_rows, flagged_rows, metric_rows
from analysis.report_sections.human_stats import (
    bootstrap_rows,
    effect_rows,
    human_stats_section,
    mixed_rows,
    variance_rows,
)
from analysis.report_sections.models import (
    chosen_rows,
    cv_rows,
    lag_rows,
    rollout_summary_rows,
)
from analysis.report_sections.robot import outcome_rows, robot_section, wilson_interval

RECORD = raw("record")


def _texts(section):
    return [b.text for b in section.blocks if isinstance(b, Text)]


# ------------------------------------------------------------------------------------ cohort
def _trials():
    return pd.DataFrame(
        {
            "trial_id": ["S01_T01_free", "S01_T01_obstacle", "S02_T01_free", "S02_T01_obstacle"],
            "subject": ["S01", "S01", "S02", "S02"],
            "condition": ["free", "obstacle", "free", "obstacle"],
            "duration_s": [1.0, 1.4, 1.2, np.nan],
            "max_gap_s": [0.1, 0.3, 0.2, np.nan],
            "partial": [False, True, False, False],
            "rejected": [False, False, False, True],
            "reason": ["", "", "", "no sync pulses"],
            "flags": ["", "", "glove saturated", ""],
        }
    )


def test_cohort_cells_count_kept_rejected_and_partial():
    rows = {(r[0], r[1]): r[2:] for r in cell_rows(_trials())}
    assert rows[("S01", "obstacle")] == ["1", "1", "0", "1", "1.400", "0.300"]
    assert rows[("S02", "obstacle")] == ["1", "0", "1", "0", "–", "–"]  # rejected: no duration


def test_cohort_lists_rejected_partial_and_flagged_with_reasons():
    rows = flagged_rows(_trials())
    assert [r[0] for r in rows] == ["S01_T01_obstacle", "S02_T01_free", "S02_T01_obstacle"]
    assert rows[1][3:] == ["kept", "", "glove saturated"]
    assert rows[2][3:] == ["rejected", "no sync pulses", ""]


def test_preprocess_metrics_get_labels_and_nested_counts():
    rows = metric_rows({"spike_recall": 0.98765, "rejected": {"no sync": 2}, "new_key": 3.25})
    assert rows == [
        ["spike recall", "spike_recall", "0.9877"],
        ["rejected", "rejected", "no sync: 2"],
        ["new_key", "new_key", "3.25"],
    ]


# ----------------------------------------------------------------------- mixed model, bootstrap
MM = {
    "model": "lag ~ condition + (1 | subject)",
    "method": "REML",
    "n": 48,
    "n_groups": 3,
    "reference": "free",
    "ci_level": 0.9,
    "fixed": {
        "intercept": {
            "estimate": 45.0,
            "se": 3.5,
            "z": 12.9,
            "p": 1e-30,
            "ci_low": 39.2,
            "ci_high": 50.8,
        },
        "obstacle": {
            "estimate": -0.5,
            "se": 3.0,
            "z": -0.17,
            "p": 0.87,
            "ci_low": -5.4,
            "ci_high": 4.4,
        },
    },
    "random": {"subject_sd": 4.9, "residual_sd": 10.5, "icc": 0.179},
    "lrt_condition": {"chi2": 0.03, "df": 1, "p": 0.86},
    "converged": True,
    "boundary": False,
    "warnings": [],
}
BS = {
    "method": "two-stage",
    "n_boot": 2000,
    "seed": 7,
    "ci_level": 0.95,
    "n_subjects": 3,
    "conditions": {
        "free": {"mean": 45.8, "ci_low": 39.8, "ci_high": 52.4, "se": 3.2, "n": 24},
        "obstacle": {"mean": 45.3, "ci_low": 38.0, "ci_high": 52.7, "se": 3.8, "n": 24},
    },
    "differences": {
        "obstacle - free": {
            "mean": -0.46,
            "ci_low": -7.7,
            "ci_high": 7.1,
            "se": 3.9,
            "n": 48,
            "excludes_zero": False,
        },
    },
}


def test_mixed_model_rows():
    rows = mixed_rows(MM)
    assert rows[0] == [
        "intercept (mean lag, free)",
        "45.00",
        "3.50",
        "12.90",
        "< 0.0001",
        "90% [39.20, 50.80]",
    ]
    assert rows[1][0] == "obstacle − free" and rows[1][4] == "0.8700"
    var = dict(variance_rows(MM))
    assert var["intra-class correlation"] == "0.179"
    assert var["likelihood-ratio test of condition (ML fits)"] == "χ²(1) = 0.03, p = 0.8600"


def test_bootstrap_rows_carry_the_paper_beside():
    rows = bootstrap_rows(BS)
    assert rows[0] == [
        "mean lag, free",
        "45.80",
        "95% [39.80, 52.40]",
        "3.20",
        "24",
        f"{pv.LAG_FREE.mean:.2f} ± {pv.LAG_FREE.sd:.2f}",
    ]
    assert rows[2][0] == "difference, obstacle - free" and rows[2][5].startswith("n.s.")


def test_effect_rows_show_only_the_methods_present():
    a = {"anova": {"obstacle": {"F": 0.02, "p": 0.88}}, "mixed_model": MM, "bootstrap": BS}
    rows = effect_rows(a)
    assert [r[0].split(" ")[0] for r in rows] == ["two-way", "mixed", "cluster", "paper"]
    assert rows[1][1:] == ["-0.50", "[-5.40, 4.40]", "0.8700"]
    assert rows[2][3] == "includes 0"
    assert [r[0] for r in effect_rows({"anova": {"obstacle": {"F": 1.0}}})][-1] == "paper"
    assert len(effect_rows({"anova": {"obstacle": {"F": 1.0}}})) == 2


def test_stats_section_notes_what_analysis_json_lacks():
    s = human_stats_section({"anova": {}}, None)
    texts = _texts(s)
    assert any("no mixed_model" in t for t in texts) and any("no bootstrap" in t for t in texts)
    s = human_stats_section({"mixed_model": {"available": False, "reason": "singular"}}, None)
    assert any("not available: singular" in t for t in _texts(s))
    s = human_stats_section(None, None, "x/analysis.json")
    assert _texts(s) == [
        "No mixed model or bootstrap: x/analysis.json is missing (run the analyze stage)."
    ]


def test_stats_section_draws_the_intervals():
    lags = pd.DataFrame(
        {
            "subject": ["A", "B"] * 2,
            "condition": ["free"] * 2 + ["obstacle"] * 2,
            "lag_target": [40.0, 50.0, 41.0, 49.0],
        }
    )
    s = human_stats_section({"mixed_model": MM, "bootstrap": BS, "anova": {}}, lags)
    figs = [b for b in s.blocks if isinstance(b, Figure)]
    assert [f.name for f in figs] == ["lag-intervals"] and figs[0].png[:4] == b"\x89PNG"
    assert "3 subjects: 10 multisets" in " ".join(_texts(s))


# -------------------------------------------------------------------------------- models
def _grid(k: int, objective: str) -> dict:
    return {"n_components": k, "objective": objective, "max_iter": 300}


def _scores(params: dict, rmse, sd, stable, velocity, direction) -> dict:
    """One grid point's cross-validation result, as model selection writes it."""
    return {
        "params": params,
        "mean_rmse": rmse,
        "std_rmse": sd,
        "all_stable": stable,
        "test_velocity_rmse": velocity,
        "test_direction_error": direction,
    }


SELECTION = {
    "metric": "trajectory_rmse",
    "n_folds": 2,
    "grid": {"n_components": [2, 4]},
    "parts": {
        "arm": {
            "best_params": _grid(4, "mse"),
            "results": [
                _scores(_grid(2, "mse"), 0.03, 0.004, True, 0.1, 0.19),
                _scores(_grid(4, "mse"), 0.02, 0.002, True, 0.08, 0.15),
            ],
        },
        "eye": {
            "best_params": _grid(2, "likelihood"),
            "results": [_scores(_grid(2, "likelihood"), 29.8, 19.6, False, 88.0, 0.87)],
        },
    },
}


def test_selection_tables_mark_the_chosen_point_in_display_units():
    chosen = {r[0]: r for r in chosen_rows(SELECTION)}
    assert chosen["arm"] == ["arm", "4", "mse", "300", "20 ± 2 mm", "0.150", "yes"]
    assert chosen["eye"][4] == "29.8 ± 19.6 px" and chosen["eye"][6] == "no"
    rows = cv_rows(SELECTION)
    assert [(r[0], r[-1]) for r in rows] == [("eye", "chosen"), ("arm", ""), ("arm", "chosen")]
    assert rows[1][4] == "30 ± 4 mm"


def test_rollout_summary_and_lag_rows():
    ev = {
        "cds": {
            "held_out_rollouts": {
                "n": 24,
                "all_reached": True,
                "reached_arm": 23,
                "trajectory_rmse": {"arm": 0.0264},
                "lag_conv_pct_mean": 23.08,
            },
            "train_rollouts": {"n": 24, "all_reached": False, "reached_arm": 24},
            "lag": {
                "rollout_held_out_conv_pct": 23.08,
                "human_conv_pct": 60.3,
                "rollout_held_out_analysis_pct": 11.86,
                "human_analysis_pct": 45.76,
            },
        }
    }
    rows = {r[0]: r[1:] for r in rollout_summary_rows(ev)}
    assert rows["rollouts"] == ["24", "24"] and rows["all attractors reached"] == ["yes", "no"]
    assert rows["arm attractor reached"] == ["23", "24"]
    assert rows["arm trajectory RMSE (mm)"] == ["26.4", "–"]
    lag = lag_rows(ev, {"lag": {"free": {"mean": 45.7}}})
    assert lag[0][1:3] == ["23.1", "60.3"]
    assert lag[1][1:] == ["11.9", "45.8", "45.7", f"{pv.LAG_FREE.mean:.2f}"]


def test_plane_basis_is_the_state_axes_in_2d_and_the_demos_plane_above():
    assert np.array_equal(
        plane_basis(np.random.default_rng(0).normal(size=(10, 2)), np.zeros(2)), np.eye(2)
    )
    rng = np.random.default_rng(1)
    b_true = np.linalg.qr(rng.normal(size=(5, 2)))[0].T  # a plane in 5-D through the attractor
    att = rng.normal(size=5)
    pts = att + rng.normal(size=(200, 2)) @ (np.diag([3.0, 1.0]) @ b_true)
    b = plane_basis(pts, att)
    assert b @ b.T == pytest.approx(np.eye(2), abs=1e-12)
    # same plane: projecting the true basis onto it loses nothing
    assert np.linalg.norm(b_true @ b.T @ b - b_true) < 1e-10


def test_field_slice_projects_a_linear_field_exactly():
    a = np.diag([-1.0, -2.0, -3.0])
    att = np.array([0.1, -0.2, 0.3])
    basis = np.array([[1.0, 0.0, 0.0], [0.0, np.sqrt(0.5), np.sqrt(0.5)]])
    f = field_slice(lambda x: (x - att) @ a.T, att, basis, (-1.0, 1.0, -2.0, 2.0), 7)
    uu, vv = np.meshgrid(f["u"], f["v"])
    # on the plane x - att = u b0 + v b1: A (x - att) projected = (-u, -2.5 v)
    assert f["du"] == pytest.approx(-uu) and f["dv"] == pytest.approx(-2.5 * vv)
    assert f["speed"] == pytest.approx(np.sqrt(uu**2 + 4 * vv**2 / 2 + 9 * vv**2 / 2))


# -------------------------------------------------------------------------------- robot
def _robot_table():
    return pd.DataFrame(
        {
            "method": ["cds"] * 5 + ["dmp"] * 2,
            "scenario": ["free"] * 2 + ["obstacle"] * 3 + ["clutter"] * 2,
            "seed": list(range(7)),
            "success": [True, True, True, False, False, True, False],
            "failure": [None, None, None, "obstacle_collision", "timeout", None, "dropped"],
            "cause": [None, None, None, "palm hit the obstacle", "15 s", None, "slipped"],
            "min_obstacle_clearance_m": [np.nan, np.nan, 0.012, 0.0, 0.02, 0.03, 0.01],
            "replan_latency_steps": [np.nan, np.nan, 1.0, 2.0, 1.0, np.nan, np.nan],
            "gaze_arm_lag_pct": [40.0, 50.0, 30.0, np.nan, 20.0, 10.0, 30.0],
            "completion_time_s": [5.0, 6.0, 7.0, 8.0, 9.0, 4.0, 6.0],
            "table_contact_s": [0.0, 0.25, 0.0, 0.0, 0.0, np.nan, np.nan],
        }
    )


def test_wilson_interval_matches_statsmodels():
    from statsmodels.stats.proportion import proportion_confint

    for k, n, level in ((0, 10, 0.95), (19, 20, 0.95), (7, 9, 0.8), (45, 45, 0.99)):
        assert wilson_interval(k, n, level) == pytest.approx(
            proportion_confint(k, n, alpha=1 - level, method="wilson"), abs=1e-12
        )


def test_outcome_rows_per_method_and_scenario():
    rows = {(r[0], r[1]): r[2:] for r in outcome_rows(_robot_table(), 0.95)}
    free = rows[("cds", "free")]
    lo, hi = wilson_interval(2, 2, 0.95)
    assert free[:3] == ["2", f"2/2 = 100% [{100 * lo:.0f}, {100 * hi:.0f}]", "none"]
    assert free[3:5] == ["– / –", "– / –"]  # no obstacle: no clearance, no re-plan
    obst = rows[("cds", "obstacle")]
    assert obst[1].startswith("1/3 = 33%")
    assert obst[2] == "obstacle_collision: 1, timeout: 1"
    assert obst[3] == "10.7 / 0.0" and obst[4] == "1.33 / 2"
    assert obst[5] == "25.0 ± 7.1" and obst[6] == "8.00"
    assert rows[("dmp", "clutter")][1].startswith("1/2 = 50%")
    assert free[7] == "1 (max 0.25 s)" and obst[7] == "0 (max 0.00 s)"
    assert rows[("dmp", "clutter")][7] == "–"  # not recorded


def test_robot_section_copes_with_missing_columns_and_lists_failures():
    from analysis.report_inputs import Experiment

    t = _robot_table().drop(columns=["min_obstacle_clearance_m", "replan_latency_steps"])
    s = robot_section({"x": Experiment("x", t, None, "x.parquet")}, "trials", 0.95, 2)
    tables = [b for b in s.blocks if isinstance(b, Table)]
    assert tables[0].rows[2][5:7] == ("– / –", "– / –")
    failed = tables[-1]
    assert failed.caption == "failed trials (2 of 3 listed)"
    assert failed.rows[0] == ("cds", "obstacle", "3", "obstacle_collision", "palm hit the obstacle")
    empty = robot_section({}, "out/trials", 0.95, 2)
    assert "No robot trials: out/trials holds no" in _texts(empty)[0]


# -------------------------------------------------------------------------------- bench
def test_bench_rows_and_notes():
    rows = bench_rows(
        "m",
        [
            {
                "metric": "fit",
                "unit": "s",
                "ours": 0.5,
                "peer": 2.0,
                "peer_name": "gmr",
                "ratio": 0.25,
            },
            {
                "metric": "size",
                "unit": "MB",
                "ours": 12,
                "peer": None,
                "peer_name": None,
                "ratio": None,
            },
        ],
    )
    assert rows == [
        ["m", "fit", "s", "0.5", "2", "gmr", "0.25"],
        ["m", "size", "MB", "12", "–", "", "–"],
    ]
    assert "Not included" in _texts(bench_section(None))[0]
    assert "no results" in _texts(bench_section({}))[0]
    s = bench_section({"m": [{"metric": "size", "ratio": None}]})
    assert not [b for b in s.blocks if isinstance(b, Figure)]  # no ratio: no bar
    s = bench_section({"m": [{"metric": "fit", "ratio": 0.25}]})
    assert [b.name for b in s.blocks if isinstance(b, Figure)] == ["bench"]


# -------------------------------------------------------------------------------- banner
SYNTH = {"truth": {"available": True, "generator": "sim.human"}}
COHORT = {"source": {"raw": "data/raw", "generate": {"synthetic": "record"}}, "record": RECORD}


def test_default_cohort_is_the_papers_values_so_no_replication():
    (b,) = banner(SYNTH, COHORT)
    assert b.kind == "banner" and b.text.startswith("SYNTHETIC DATA")
    assert "sim.human" in b.text and f"seed {RECORD['seed']}" in b.text
    assert "All 7 generator parameters" in b.text and "not an independent replication" in b.text
    assert all(r[4] == "yes" for r in provenance_section(SYNTH, COHORT).blocks[1].rows)


def test_a_changed_generator_parameter_is_counted():
    record = {**RECORD, "gaze": {**RECORD["gaze"], "lag_mean": 0.5}}
    (b,) = banner(SYNTH, {**COHORT, "record": record})
    assert "5 of 7 generator parameters" in b.text  # lag_mean and lag to the obstacle differ
    equal = {m[0]: m for m in paper_matches(record)}
    assert equal["gaze.lag_mean (%)"][1] == pytest.approx(50.0)


def test_banner_says_what_the_data_cannot_confirm():
    (b,) = banner({"lag": {}}, COHORT)
    assert "cannot be confirmed" in b.text
    (b,) = banner({"lag": {}}, {"source": {"raw": "my/mcap", "generate": {}}, "record": RECORD})
    assert b.text.startswith("Recorded data from my/mcap")
    (b,) = banner(None, COHORT)
    assert b.text.startswith("Provenance unknown")
    assert provenance_section({"lag": {}}, COHORT) is None


def test_report_config_is_read_from_params():
    from _params import config

    from analysis.report_sections import ReportConfig

    cfg = config("report", ReportConfig)
    assert dataclasses.asdict(cfg) == raw("report")


def test_figures_are_byte_identical_for_identical_inputs():
    from analysis.report_inputs import Experiment

    def pngs():
        exp = Experiment("x", _robot_table(), {"d_safety_m": 0.07}, "x.parquet")
        s = robot_section({"x": exp}, "trials", 0.95, 5)
        return [b.png for b in s.blocks if isinstance(b, Figure)]

    first = pngs()
    assert len(first) == 1 and first == pngs()  # DVC: the same inputs give the same bytes
