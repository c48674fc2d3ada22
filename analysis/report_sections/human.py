"""Section: the human analysis of the paper (Lukic et al., section III), ours beside theirs.

Headline comparison, the Fig. 2 profiles and per-trial lags, the two-way ANOVA with its checks
and Tukey HSD, joint effort, the safety distance, estimated against true values (synthetic
cohorts) and the analysis parameters; from ``analysis.json``, ``lags.parquet`` and the clean
samples.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import pandas as pd

from analysis import paper_values as pv
from analysis.figures import report_figures
from analysis.report import Figure, Heading, Section, Text, missing, table
from analysis.report_sections._format import get, num, p_value, pm

PAPER_ANOVA = {"subject": pv.ANOVA_SUBJECT, "obstacle": pv.ANOVA_OBSTACLE}


def comparison_rows(a: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """(quantity, ours, paper) rows of the headline comparison."""
    rows = []
    for cond, label, paper in (
        ("free", "no obstacle", pv.LAG_FREE),
        ("obstacle", "obstacle", pv.LAG_OBSTACLE),
    ):
        rows.append(
            (
                f"gaze at target, % of arm movement time ({label})",
                pm(get(a, f"lag.{cond}.mean"), get(a, f"lag.{cond}.sd")),
                pm(paper.mean, paper.sd),
            )
        )
    rows.append(
        (
            "gaze at obstacle, % of time to closest approach",
            pm(get(a, "lag.to_obstacle.mean"), get(a, "lag.to_obstacle.sd")),
            pm(pv.LAG_TO_OBSTACLE.mean, pv.LAG_TO_OBSTACLE.sd),
        )
    )
    for cond, label, paper in (
        ("free", "no obstacle", pv.DURATION_CV_FREE),
        ("obstacle", "obstacle", pv.DURATION_CV_OBSTACLE),
    ):
        rows.append(
            (
                f"movement-time variability, sd % of mean ({label})",
                num(get(a, f"lag.{cond}.duration_cv_pct")),
                num(paper.mean),
            )
        )
    for eff, pp in PAPER_ANOVA.items():
        r = get(a, f"anova.{eff}", {}) or {}
        ours = (
            f"F({num(r.get('df'), '.0f')}, {num(get(a, 'anova.residual.df'), '.0f')}) = "
            f"{num(r.get('F'))}, p = {p_value(r.get('p'))}"
        )
        paper = f"F({pp.df[0]}, {pp.df[1]}) = {pp.F:.2f}" + (
            f", p = {pp.p}" if pp.p is not None else ", n.s."
        )
        rows.append((f"ANOVA effect of {eff}", ours, paper))
    rows.append(
        (
            "d_safety, minimum hand-obstacle distance (m)",
            pm(get(a, "d_safety.mean"), get(a, "d_safety.sd"), ".3f"),
            pm(pv.D_SAFETY.mean, pv.D_SAFETY.sd, ".3f"),
        )
    )
    rows.append(
        (
            "joints the obstacle changes (effort)",
            ", ".join(get(a, "effort.joints_differ", []) or []) or "none",
            ", ".join(pv.EFFORT_JOINTS),
        )
    )
    return rows


def anova_rows(a: Mapping[str, Any]) -> list[list[str]]:
    """Rows of the ANOVA table: source, SS, df, F, p, partial eta squared."""
    rows = []
    for name in ("subject", "obstacle", "interaction", "residual"):
        r = get(a, f"anova.{name}")
        if not r:
            continue
        rows.append(
            [
                name,
                num(r.get("sum_sq")),
                num(r.get("df"), ".0f"),
                num(r.get("F")),
                p_value(r.get("p")) if "p" in r else "",
                num(r.get("partial_eta_sq"), ".3f") if "partial_eta_sq" in r else "",
            ]
        )
    return rows


def keyed_rows(
    a: Mapping[str, Any], path: str, cells: Callable[[Mapping[str, Any]], list[str]]
) -> list[list[str]]:
    """One table row per entry of the mapping at ``path`` of ``a`` (none when it is missing):
    the entry's key, then ``cells(entry)``."""
    return [[key, *cells(v)] for key, v in (get(a, path, {}) or {}).items()]


def tukey_rows(a: Mapping[str, Any]) -> list[list[str]]:
    """Tukey HSD pairs: mean difference, its interval, adjusted p, rejected."""
    return keyed_rows(
        a,
        "anova.tukey",
        lambda v: [
            num(v.get("meandiff")),
            f"[{num(v.get('lower'))}, {num(v.get('upper'))}]",
            p_value(v.get("p_adj")),
            num(bool(v.get("reject"))),
        ],
    )


def effort_rows(a: Mapping[str, Any]) -> list[list[str]]:
    """Per joint: free and obstacle mean ± sd, the test statistic, p, Holm's p, differs."""
    return keyed_rows(
        a,
        "effort.joints",
        lambda r: [
            pm(r.get("free_mean"), r.get("free_sd"), ".3f"),
            pm(r.get("obstacle_mean"), r.get("obstacle_sd"), ".3f"),
            num(r.get("statistic")),
            p_value(r.get("p")),
            p_value(r.get("p_holm")),
            num(bool(r.get("differs"))),
        ],
    )


def truth_rows(a: Mapping[str, Any]) -> list[list[str]]:
    """Per subject: estimated and true lag, the error (pp), the number of trials."""
    return keyed_rows(
        a,
        "truth.subjects",
        lambda v: [
            num(v.get("estimated")),
            num(v.get("true")),
            num(v.get("error_pp"), "+.2f"),
            num(v.get("n"), "d"),
        ],
    )


def truth_summary_rows(a: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for key, label, spec in (
        ("lag_target_pp", "target lag per trial (pp)", ".2f"),
        ("lag_obstacle_pp", "obstacle lag per trial (pp)", ".2f"),
        ("movement_time_ms", "arm movement time (ms)", ".1f"),
        ("d_safety_mm", "d_safety (mm)", ".2f"),
    ):
        r = get(a, f"truth.{key}")
        if r:
            rows.append(
                [
                    label,
                    num(r.get("bias"), "+" + spec),
                    num(r.get("rmse"), spec),
                    num(r.get("max_abs"), spec),
                    num(r.get("n"), "d"),
                ]
            )
    return rows


def method_text(a: Mapping[str, Any]) -> str:
    prm = a.get("params", {}) or {}
    return (
        f"Two-way ANOVA, model {get(a, 'anova.model', '')}, fitted by OLS (statsmodels) and "
        f"tested with Type {get(a, 'anova.ss_type', 2)} sums of squares: each main effect is "
        "tested after the other main effect (the interaction is reported on its own row; with "
        "equal trials per cell Types I, II and III agree). Effect size: partial η² = SS / (SS + "
        f"SS_residual). n = {get(a, 'anova.n', '')} trials. Lag: first entry of the retinal "
        f"error under {prm.get('fixation_threshold_px', '')} px for at least "
        f"{prm.get('min_dwell_s', '')} s, over the arm's movement time (arrival: "
        f"{prm.get('arm_method', '')} method)."
    )


def checks_text(a: Mapping[str, Any]) -> str:
    sh, lv = get(a, "anova.shapiro", {}) or {}, get(a, "anova.levene", {}) or {}
    return (
        f"Shapiro-Wilk on the residuals: W = {num(sh.get('W'), '.3f')}, p = "
        f"{p_value(sh.get('p'))}; Levene (median-centred) across the subject × obstacle cells: "
        f"W = {num(lv.get('W'), '.3f')}, p = {p_value(lv.get('p'))}."
    )


def _summary_blocks(a: Mapping[str, Any]) -> list:
    n = a.get("n_trials", {}) or {}
    return [
        Text(
            f"{n.get('analysed', '?')} trials analysed of {n.get('total', '?')} "
            f"({n.get('rejected', 0)} rejected by preprocessing, "
            f"{n.get('lag_undetected', 0)} without a detected gaze arrival)."
        ),
        Heading("Summary: ours beside the paper"),
        table(["quantity", "ours", "paper (Lukic et al.)"], comparison_rows(a)),
    ]


def _anova_blocks(a: Mapping[str, Any]) -> list:
    differ = ", ".join(get(a, "effort.joints_differ", []) or []) or "none"
    return [
        Heading("Two-way ANOVA of the lag (subject × obstacle)"),
        Text(method_text(a), "note"),
        table(["source", "sum of squares", "df", "F", "p", "partial η²"], anova_rows(a)),
        Text(checks_text(a), "note"),
        Heading("Tukey HSD between subjects"),
        table(
            ["subjects", "mean difference (pp)", "95% CI", "p (adjusted)", "differ"], tukey_rows(a)
        ),
        Heading("Joint effort (amplitude of joint motion)"),
        Text(
            f"{get(a, 'effort.test', '')} test of the obstacle effect per joint, Holm correction "
            f"at α = {get(a, 'effort.alpha', '')}. Joints that differ (the robot's rest-posture "
            f"joints): {differ}.",
            "note",
        ),
        table(
            ["joint", "free (rad)", "obstacle (rad)", "statistic", "p", "p (Holm)", "differs"],
            effort_rows(a),
        ),
        Heading("Safety distance"),
        Text(
            f"d_safety = {pm(get(a, 'd_safety.mean'), get(a, 'd_safety.sd'), '.3f')} m over "
            f"{get(a, 'd_safety.n', 0)} obstacle trials (minimum "
            f"{num(get(a, 'd_safety.min'), '.3f')} m); paper: "
            f"{pm(pv.D_SAFETY.mean, pv.D_SAFETY.sd, '.3f')} m."
        ),
    ]


def _truth_blocks(a: Mapping[str, Any]) -> list:
    rows = truth_rows(a)
    if not rows:
        return []
    return [
        Heading("Estimated against true values (synthetic cohort)"),
        Text(
            f"Largest per-subject error of the mean lag: {num(get(a, 'truth.lag_error_pp_max'))} "
            f"pp (per subject and condition: {num(get(a, 'truth.lag_error_pp_max_cell'))} pp)."
        ),
        table(["subject", "estimated mean lag (%)", "true mean lag (%)", "error (pp)", "n"], rows),
        table(["quantity", "bias", "rmse", "max |error|", "n"], truth_summary_rows(a)),
    ]


def human_section(
    analysis: Mapping[str, Any] | None,
    samples: pd.DataFrame | None,
    lags: pd.DataFrame | None,
    profile_points: int,
    analysis_path: object = "out/report/analysis.json",
) -> Section:
    """The section of the paper's human analysis (degrades to a note without analysis.json)."""
    title = "Human analysis: the paper's lag, ANOVA and effort"
    if analysis is None:
        return Section("human", title, (missing("human analysis", analysis_path, "analyze"),))
    blocks: list = _summary_blocks(analysis)
    blocks.append(Heading("Eye and arm approaching the target and the obstacle (Fig. 2 a-c)"))
    if samples is None:
        blocks.append(missing("Fig. 2 profiles", "data/clean/samples.parquet", "preprocess"))
        samples = pd.DataFrame({"condition": pd.Series(dtype=str)})
    figs = report_figures(analysis, samples, lags, profile_points)
    blocks += [Figure(name, png, caption) for name, (png, caption) in figs.items()]
    blocks += _anova_blocks(analysis)
    blocks += _truth_blocks(analysis)
    prm = analysis.get("params", {}) or {}
    blocks += [
        Heading("Parameters of the analysis"),
        table(["parameter", "value"], [[k, v] for k, v in prm.items()]),
    ]
    return Section("human", title, tuple(blocks))
