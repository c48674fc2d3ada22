"""Section: what a reviewer asks for today, beside the paper's fixed-effects ANOVA.

The linear mixed model ``lag ~ condition + (1 | subject)`` (:mod:`analysis.mixed_model`) and the
two-stage cluster bootstrap of the mean lag per condition (:mod:`analysis.bootstrap`), both
computed by the analyze stage (``analysis.json`` ``mixed_model`` and ``bootstrap``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import partial
from typing import Any

import pandas as pd

from analysis import paper_values as pv
from analysis.figures import CONDITION_COLOURS, panels_png
from analysis.figures_stats import plot_intervals
from analysis.report import Figure, Heading, Section, Text, missing, table
from analysis.report_sections._format import get, interval, num, p_value, pm

TITLE = "Beyond the paper: mixed model and cluster bootstrap of the lag"
PAPER_LAG = {"free": pv.LAG_FREE, "obstacle": pv.LAG_OBSTACLE}
_PAPER_EFFECT = "n.s. (F({}, {}) = {:.2f})".format(*pv.ANOVA_OBSTACLE.df, pv.ANOVA_OBSTACLE.F)


def mixed_rows(mm: Mapping[str, Any]) -> list[list[str]]:
    """Fixed effects: term, estimate, se, z, p, CI."""
    lvl = f"{100 * mm.get('ci_level', 0.95):g}%"
    rows = []
    for term, r in (mm.get("fixed") or {}).items():
        label = (
            f"intercept (mean lag, {mm.get('reference', '')})"
            if term == "intercept"
            else f"{term} − {mm.get('reference', '')}"
        )
        rows.append(
            [
                label,
                num(r.get("estimate")),
                num(r.get("se")),
                num(r.get("z")),
                p_value(r.get("p")),
                f"{lvl} {interval(r.get('ci_low'), r.get('ci_high'))}",
            ]
        )
    return rows


def variance_rows(mm: Mapping[str, Any]) -> list[list[str]]:
    r, lrt = mm.get("random") or {}, mm.get("lrt_condition") or {}
    return [
        ["subject sd (random intercept, pp)", num(r.get("subject_sd"))],
        ["residual sd (trial to trial, pp)", num(r.get("residual_sd"))],
        ["intra-class correlation", num(r.get("icc"), ".3f")],
        [
            "likelihood-ratio test of condition (ML fits)",
            f"χ²({num(lrt.get('df'), 'd')}) = {num(lrt.get('chi2'))}, p = {p_value(lrt.get('p'))}",
        ],
        ["converged", num(bool(mm.get("converged")))],
        ["subject variance on the boundary (zero)", num(bool(mm.get("boundary")))],
    ]


def bootstrap_rows(bs: Mapping[str, Any]) -> list[list[str]]:
    lvl = f"{100 * bs.get('ci_level', 0.95):g}%"

    def row(label: str, r: Mapping[str, Any], paper: str) -> list[str]:
        ci = interval(r.get("ci_low"), r.get("ci_high"))
        return [
            label,
            num(r.get("mean")),
            f"{lvl} {ci}",
            num(r.get("se")),
            num(r.get("n"), "d"),
            paper,
        ]

    rows = []
    for cond, r in (bs.get("conditions") or {}).items():
        paper = PAPER_LAG.get(cond)
        rows.append(row(f"mean lag, {cond}", r, pm(paper.mean, paper.sd) if paper else ""))
    for name, r in (bs.get("differences") or {}).items():
        rows.append(
            row(f"difference, {name}", r, _PAPER_EFFECT if name == "obstacle - free" else "")
        )
    return rows


def effect_rows(a: Mapping[str, Any]) -> list[list[str]]:
    """The obstacle effect by the three methods, and the paper's."""
    mm, bs = a.get("mixed_model") or {}, a.get("bootstrap") or {}
    an = get(a, "anova.obstacle", {}) or {}
    eff = get(mm, "fixed.obstacle", {}) or {}
    diff = get(bs, "differences", {}).get("obstacle - free", {}) if bs else {}
    rows = [
        [
            "two-way ANOVA (fixed subjects; paper's method)",
            f"F = {num(an.get('F'))}",
            "",
            p_value(an.get("p")),
        ],
        [
            "mixed model, obstacle − free (random subjects)",
            num(eff.get("estimate")),
            interval(eff.get("ci_low"), eff.get("ci_high")),
            p_value(eff.get("p")),
        ],
        [
            "cluster bootstrap, obstacle − free",
            num(diff.get("mean")),
            interval(diff.get("ci_low"), diff.get("ci_high")),
            "excludes 0" if diff.get("excludes_zero") else "includes 0" if diff else "",
        ],
        ["paper", f"F = {pv.ANOVA_OBSTACLE.F:.2f}", "", "n.s."],
    ]
    present = (bool(an), bool(eff), bool(diff), True)
    return [r for r, ok in zip(rows, present, strict=True) if ok]


def _figure(a: Mapping[str, Any], lags: pd.DataFrame | None) -> Figure | None:
    bs, mm = a.get("bootstrap") or {}, a.get("mixed_model") or {}
    conds = list((bs.get("conditions") or {}).keys())
    if not conds:
        return None
    labels, est, lo, hi, col, pts = [], [], [], [], [], {}
    for c in conds:
        r = bs["conditions"][c]
        labels.append(f"{c} (bootstrap)")
        est.append(r["mean"] if r.get("mean") is not None else float("nan"))
        lo.append(r.get("ci_low") if r.get("ci_low") is not None else float("nan"))
        hi.append(r.get("ci_high") if r.get("ci_high") is not None else float("nan"))
        col.append(CONDITION_COLOURS.get(c, "#555555"))
        if lags is not None and {"subject", "condition", "lag_target"} <= set(lags.columns):
            sub = lags[lags["condition"].astype(str) == c]
            pts[len(labels) - 1] = sub.groupby("subject")["lag_target"].mean().dropna().tolist()
        if c in PAPER_LAG:
            p = PAPER_LAG[c]
            labels.append(f"{c} (paper, ± sd)")
            est.append(p.mean)
            lo.append(p.mean - p.sd)
            hi.append(p.mean + p.sd)
            col.append("#999999")
    left = partial(
        plot_intervals,
        labels=labels,
        estimates=est,
        lows=lo,
        highs=hi,
        colours=col,
        title="Mean lag per condition",
        xlabel="gaze at target, % of arm movement time",
        points=pts,
    )
    draws = [left]
    eff, diff = get(mm, "fixed.obstacle"), get(bs, "differences", {}).get("obstacle - free")
    rows = [(f"mixed model ({num(100 * mm.get('ci_level', 0.95), 'g')}%)", eff, "estimate")]
    rows.append(("cluster bootstrap", diff, "mean"))
    rows = [(lab, r, k) for lab, r, k in rows if r and r.get(k) is not None]
    if rows:
        draws.append(
            partial(
                plot_intervals,
                labels=[lab for lab, _, _ in rows],
                estimates=[r[k] for _, r, k in rows],
                lows=[r["ci_low"] for _, r, _ in rows],
                highs=[r["ci_high"] for _, r, _ in rows],
                colours=["#1b9e77", "#d95f02"],
                title="Obstacle effect (obstacle − free)",
                xlabel="difference of the lag (pp)",
                reference=0.0,
            )
        )
    png = panels_png(draws, size=(11.0, 3.4))
    return Figure(
        "lag-intervals",
        png,
        "Mean lag per condition with cluster-bootstrap intervals (ticks: per-subject means; grey: "
        "the paper's mean ± sd), and the obstacle effect by the mixed model and the bootstrap.",
    )


def human_stats_section(
    analysis: Mapping[str, Any] | None,
    lags: pd.DataFrame | None,
    analysis_path: object = "out/report/analysis.json",
) -> Section:
    """Mixed model and bootstrap, with notes where analysis.json lacks them."""
    if analysis is None:
        return Section(
            "stats", TITLE, (missing("mixed model or bootstrap", analysis_path, "analyze"),)
        )
    blocks: list = [
        Text(
            "The paper tests the obstacle effect with a two-way fixed-effects ANOVA, which treats "
            "its three subjects as the only subjects of interest. A reviewer today would treat "
            "them as a sample of people: a linear mixed model with a random intercept per "
            "subject, and confidence intervals that resample subjects, not only trials.",
            "note",
        ),
        Heading("The obstacle effect, three ways"),
        table(["method", "estimate (pp)", "interval", "p"], effect_rows(analysis)),
    ]
    mm, bs = analysis.get("mixed_model"), analysis.get("bootstrap")
    blocks += _mixed_blocks(mm)
    blocks += _bootstrap_blocks(bs)
    fig = _figure(analysis, lags) if bs and bs.get("available", True) else None
    if fig is not None:
        blocks.append(fig)
    return Section("stats", TITLE, tuple(blocks))


def _mixed_blocks(mm: Mapping[str, Any] | None) -> list:
    head = Heading("Linear mixed model: lag ~ condition + (1 | subject)")
    if not mm:
        return [
            head,
            Text("analysis.json has no mixed_model (rerun the analyze stage).", "missing"),
        ]
    if mm.get("available") is False:
        return [head, Text(f"Mixed model not available: {mm.get('reason', '')}", "missing")]
    blocks = [
        head,
        Text(
            f"{mm.get('method', 'REML')} fit (statsmodels MixedLM) of {mm.get('n')} trials in "
            f"{mm.get('n_groups')} subjects; Wald z tests and intervals. With "
            f"{mm.get('n_groups')} subjects the between-subject variance rests on "
            f"{mm.get('n_groups')} subject means, so the intercept's interval is optimistic; "
            "the within-subject condition effect is not affected in the same way.",
            "note",
        ),
        table(["fixed effect", "estimate (pp)", "se", "z", "p", "interval"], mixed_rows(mm)),
        table(["variance component / test", "value"], variance_rows(mm)),
    ]
    if mm.get("warnings"):
        blocks.append(Text("Fit warnings: " + "; ".join(mm["warnings"]), "note"))
    return blocks


def _multisets(n: Any) -> str:
    """Distinct subject draws of a bootstrap of n subjects: C(2n - 1, n)."""
    return str(math.comb(2 * n - 1, n)) if isinstance(n, int) and 0 < n < 200 else "?"


def _bootstrap_blocks(bs: Mapping[str, Any] | None) -> list:
    head = Heading("Cluster bootstrap of the mean lag per condition")
    if not bs:
        return [head, Text("analysis.json has no bootstrap (rerun the analyze stage).", "missing")]
    if bs.get("available") is False:
        return [head, Text(f"Bootstrap not available: {bs.get('reason', '')}", "missing")]
    n = bs.get("n_subjects")
    return [
        head,
        Text(
            f"{bs.get('method', '')}; {bs.get('n_boot')} replicates, seed {bs.get('seed')} "
            f"(params.yaml analysis.stats), {n} subjects. With few subjects the subject stage "
            f"has few distinct draws ({n} subjects: {_multisets(n)} multisets), so the interval "
            "is coarse and may cover less often than its nominal level.",
            "note",
        ),
        table(
            ["quantity", "estimate (%)", "interval", "bootstrap se", "trials", "paper"],
            bootstrap_rows(bs),
        ),
    ]
