"""The statistical report: one self-contained HTML page and a Markdown twin.

The HTML embeds its figures as base64 PNG ``<img>`` elements and its style inline; it loads
nothing from the network. Every string that comes from the data (subject and trial ids, joint
names, parameters) is HTML-escaped. The paper's values (Lukic et al., section III.B and V) are
shown beside ours.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping
from typing import Any

from analysis import paper_values as pv

PAPER: dict[str, Any] = {
    "lag.free": (pv.LAG_FREE.mean, pv.LAG_FREE.sd),
    "lag.obstacle": (pv.LAG_OBSTACLE.mean, pv.LAG_OBSTACLE.sd),
    "lag.to_obstacle": (pv.LAG_TO_OBSTACLE.mean, pv.LAG_TO_OBSTACLE.sd),
    "cv.free": pv.DURATION_CV_FREE.mean,
    "cv.obstacle": pv.DURATION_CV_OBSTACLE.mean,
    "anova.subject": {"F": pv.ANOVA_SUBJECT.F, "df": pv.ANOVA_SUBJECT.df, "p": pv.ANOVA_SUBJECT.p},
    "anova.obstacle": {
        "F": pv.ANOVA_OBSTACLE.F,
        "df": pv.ANOVA_OBSTACLE.df,
        "p": pv.ANOVA_OBSTACLE.p,
    },
    "d_safety": (pv.D_SAFETY.mean, pv.D_SAFETY.sd),
    "joints_differ": pv.EFFORT_JOINTS,
}
"""The paper's values (:mod:`analysis.paper_values`) keyed as the report's rows use them."""

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;
max-width:1180px;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:0}h2{border-bottom:1px solid #ccc;padding-bottom:2px;
margin-top:1.6em}.sub{color:#666;margin-top:2px}
table{border-collapse:collapse;margin:8px 0 16px 0;font-size:0.92em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f2f2f2}td.l,th.l{text-align:left}
.figs{display:flex;flex-wrap:wrap;gap:12px}.figs figure{margin:0;flex:1 1 360px}
.figs img{width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:0.85em;color:#555}.yes{color:#b00;font-weight:600}.note{color:#555;
font-size:0.9em}
"""


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: Any, spec: str = ".2f") -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int, float)):
        if isinstance(x, float) and x != x:
            return "–"
        return format(x, spec)
    return str(x)


def _p(x: Any) -> str:
    if x is None:
        return "–"
    return "< 0.0001" if x < 1e-4 else format(x, ".4f")


def _get(d: Mapping[str, Any], dotted: str, default: Any = None) -> Any:
    cur: Any = d
    for k in dotted.split("."):
        if not isinstance(cur, Mapping) or k not in cur:
            return default
        cur = cur[k]
    return cur


# ------------------------------------------------------------------------------------- tables


def comparison_rows(a: Mapping[str, Any]) -> list[tuple[str, str, str]]:
    """(quantity, ours, paper) rows of the headline comparison."""
    rows = []
    for cond, label in (("free", "no obstacle"), ("obstacle", "obstacle")):
        m, sd = _get(a, f"lag.{cond}.mean"), _get(a, f"lag.{cond}.sd")
        pm, psd = PAPER[f"lag.{cond}"]
        rows.append(
            (
                f"gaze at target, % of arm movement time ({label})",
                f"{_num(m)} ± {_num(sd)}",
                f"{pm:.2f} ± {psd:.2f}",
            )
        )
    m, sd = _get(a, "lag.to_obstacle.mean"), _get(a, "lag.to_obstacle.sd")
    pm, psd = PAPER["lag.to_obstacle"]
    rows.append(
        (
            "gaze at obstacle, % of time to closest approach",
            f"{_num(m)} ± {_num(sd)}",
            f"{pm:.2f} ± {psd:.2f}",
        )
    )
    for cond, label in (("free", "no obstacle"), ("obstacle", "obstacle")):
        rows.append(
            (
                f"movement-time variability, sd % of mean ({label})",
                _num(_get(a, f"lag.{cond}.duration_cv_pct")),
                f"{PAPER['cv.' + cond]:.2f}",
            )
        )
    for eff in ("subject", "obstacle"):
        r = _get(a, f"anova.{eff}", {}) or {}
        pp = PAPER[f"anova.{eff}"]
        df_res = _get(a, "anova.residual.df")
        ours = (
            f"F({_num(r.get('df'), '.0f')}, {_num(df_res, '.0f')}) = {_num(r.get('F'))}, "
            f"p = {_p(r.get('p'))}"
        )
        paper = f"F({pp['df'][0]}, {pp['df'][1]}) = {pp['F']:.2f}" + (
            f", p = {pp['p']}" if pp["p"] is not None else ", n.s."
        )
        rows.append((f"ANOVA effect of {eff}", ours, paper))
    m, sd = _get(a, "d_safety.mean"), _get(a, "d_safety.sd")
    rows.append(
        (
            "d_safety, minimum hand-obstacle distance (m)",
            f"{_num(m, '.3f')} ± {_num(sd, '.3f')}",
            f"{PAPER['d_safety'][0]:.3f} ± {PAPER['d_safety'][1]:.3f}",
        )
    )
    rows.append(
        (
            "joints the obstacle changes (effort)",
            ", ".join(_get(a, "effort.joints_differ", []) or []) or "none",
            ", ".join(PAPER["joints_differ"]),
        )
    )
    return rows


def anova_rows(a: Mapping[str, Any]) -> list[list[str]]:
    """Rows of the ANOVA table: source, SS, df, F, p, partial eta squared."""
    rows = []
    for name in ("subject", "obstacle", "interaction", "residual"):
        r = _get(a, f"anova.{name}")
        if not r:
            continue
        rows.append(
            [
                name,
                _num(r.get("sum_sq"), ".2f"),
                _num(r.get("df"), ".0f"),
                _num(r.get("F")),
                _p(r.get("p")) if "p" in r else "",
                _num(r.get("partial_eta_sq"), ".3f") if "partial_eta_sq" in r else "",
            ]
        )
    return rows


def tukey_rows(a: Mapping[str, Any]) -> list[list[str]]:
    return [
        [
            pair,
            _num(v.get("meandiff")),
            f"[{_num(v.get('lower'))}, {_num(v.get('upper'))}]",
            _p(v.get("p_adj")),
            "yes" if v.get("reject") else "no",
        ]
        for pair, v in (_get(a, "anova.tukey", {}) or {}).items()
    ]


def effort_rows(a: Mapping[str, Any]) -> list[list[str]]:
    out = []
    for joint, r in (_get(a, "effort.joints", {}) or {}).items():
        out.append(
            [
                joint,
                f"{_num(r.get('free_mean'), '.3f')} ± {_num(r.get('free_sd'), '.3f')}",
                f"{_num(r.get('obstacle_mean'), '.3f')} ± {_num(r.get('obstacle_sd'), '.3f')}",
                _num(r.get("statistic")),
                _p(r.get("p")),
                _p(r.get("p_holm")),
                "yes" if r.get("differs") else "no",
            ]
        )
    return out


def truth_rows(a: Mapping[str, Any]) -> list[list[str]]:
    return [
        [
            subj,
            _num(v.get("estimated")),
            _num(v.get("true")),
            _num(v.get("error_pp"), "+.2f"),
            _num(v.get("n"), "d"),
        ]
        for subj, v in (_get(a, "truth.subjects", {}) or {}).items()
    ]


def truth_summary_rows(a: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for key, label, spec in (
        ("lag_target_pp", "target lag per trial (pp)", ".2f"),
        ("lag_obstacle_pp", "obstacle lag per trial (pp)", ".2f"),
        ("movement_time_ms", "arm movement time (ms)", ".1f"),
        ("d_safety_mm", "d_safety (mm)", ".2f"),
    ):
        r = _get(a, f"truth.{key}")
        if r:
            rows.append(
                [
                    label,
                    _num(r.get("bias"), "+" + spec),
                    _num(r.get("rmse"), spec),
                    _num(r.get("max_abs"), spec),
                    _num(r.get("n"), "d"),
                ]
            )
    return rows


def _html_table(
    header: list[str], rows: list[list[str]] | list[tuple[str, ...]], left: int = 1
) -> str:
    th = "".join(
        f'<th class="l">{_e(h)}</th>' if i < left else f"<th>{_e(h)}</th>"
        for i, h in enumerate(header)
    )
    body = "".join(
        "<tr>"
        + "".join(
            f'<td class="l">{_e(c)}</td>' if i < left else f"<td>{_e(c)}</td>"
            for i, c in enumerate(r)
        )
        + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def _md_table(header: list[str], rows: list[list[str]] | list[tuple[str, ...]]) -> str:
    def cell(x: Any) -> str:  # no raw HTML from the data in Markdown either
        return html.escape(str(x), quote=False).replace("|", "\\|").replace("\n", " ")

    lines = [
        "| " + " | ".join(cell(h) for h in header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
    ]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------- render

_SECTIONS = (
    ("comparison", ["quantity", "ours", "paper (Lukic et al.)"]),
    ("anova", ["source", "sum of squares", "df", "F", "p", "partial η²"]),
    ("tukey", ["subjects", "mean difference (pp)", "95% CI", "p (adjusted)", "differ"]),
    ("effort", ["joint", "free (rad)", "obstacle (rad)", "statistic", "p", "p (Holm)", "differs"]),
    ("truth", ["subject", "estimated mean lag (%)", "true mean lag (%)", "error (pp)", "n"]),
    ("truth_summary", ["quantity", "bias", "rmse", "max |error|", "n"]),
)


def _tables(a: Mapping[str, Any]) -> dict[str, list]:
    return {
        "comparison": comparison_rows(a),
        "anova": anova_rows(a),
        "tukey": tukey_rows(a),
        "effort": effort_rows(a),
        "truth": truth_rows(a),
        "truth_summary": truth_summary_rows(a),
    }


def _checks_text(a: Mapping[str, Any]) -> str:
    sh, lv = _get(a, "anova.shapiro", {}) or {}, _get(a, "anova.levene", {}) or {}
    return (
        f"Shapiro-Wilk on the residuals: W = {_num(sh.get('W'), '.3f')}, p = "
        f"{_p(sh.get('p'))}; Levene (median-centred) across the subject × obstacle cells: "
        f"W = {_num(lv.get('W'), '.3f')}, p = {_p(lv.get('p'))}."
    )


def _method_text(a: Mapping[str, Any]) -> str:
    prm = a.get("params", {}) or {}
    return (
        f"Two-way ANOVA, model {_get(a, 'anova.model', '')}, fitted by OLS (statsmodels) and "
        f"tested with Type {_get(a, 'anova.ss_type', 2)} sums of squares: each main effect is "
        "tested after the other main effect (the interaction is reported on its own row; with "
        "equal trials per cell Types I, II and III agree). Effect size: partial η² = SS / (SS + "
        f"SS_residual). n = {_get(a, 'anova.n', '')} trials. Lag: first entry of the retinal "
        f"error under {prm.get('fixation_threshold_px', '')} px for at least "
        f"{prm.get('min_dwell_s', '')} s, over the arm's movement time (arrival: "
        f"{prm.get('arm_method', '')} method)."
    )


def render_html(
    analysis: Mapping[str, Any],
    figures: Mapping[str, tuple[bytes, str]],
    title: str = "Eye-arm-hand coordination: statistical report",
) -> str:
    """The report page. ``figures``: name -> (PNG bytes, caption), in display order."""
    t = _tables(analysis)
    head = dict(_SECTIONS)
    n = analysis.get("n_trials", {}) or {}
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{_e(title)}</h1>",
        f'<p class="sub">{_e(n.get("analysed", "?"))} trials analysed of '
        f"{_e(n.get('total', '?'))} ({_e(n.get('rejected', 0))} rejected by preprocessing, "
        f"{_e(n.get('lag_undetected', 0))} without a detected gaze arrival).</p>",
        "<h2>Summary: ours beside the paper</h2>",
        _html_table(head["comparison"], t["comparison"]),
        "<h2>Eye and arm approaching the target and the obstacle (Fig. 2 a-c)</h2>",
        '<div class="figs">',
    ]
    for name, (png, caption) in figures.items():
        b64 = base64.b64encode(png).decode("ascii")
        parts.append(
            f'<figure id="fig-{_e(name)}"><img alt="{_e(caption)}" '
            f'src="data:image/png;base64,{b64}"><figcaption>{_e(caption)}'
            "</figcaption></figure>"
        )
    parts += [
        "</div>",
        "<h2>Two-way ANOVA of the lag (subject × obstacle)</h2>",
        f'<p class="note">{_e(_method_text(analysis))}</p>',
        _html_table(head["anova"], t["anova"]),
        f'<p class="note">{_e(_checks_text(analysis))}</p>',
        "<h3>Tukey HSD between subjects</h3>",
        _html_table(head["tukey"], t["tukey"]),
        "<h2>Joint effort (amplitude of joint motion)</h2>",
        f'<p class="note">{_e(_get(analysis, "effort.test", ""))} test of the obstacle effect '
        f"per joint, Holm correction at α = {_e(_get(analysis, 'effort.alpha', ''))}. Joints "
        "that differ (the robot's rest-posture joints): "
        f"<b>{_e(', '.join(_get(analysis, 'effort.joints_differ', []) or []) or 'none')}</b>."
        "</p>",
        _html_table(head["effort"], t["effort"]),
        "<h2>Safety distance</h2>",
        f"<p>d_safety = {_e(_num(_get(analysis, 'd_safety.mean'), '.3f'))} ± "
        f"{_e(_num(_get(analysis, 'd_safety.sd'), '.3f'))} m over "
        f"{_e(_get(analysis, 'd_safety.n', 0))} obstacle trials (minimum "
        f"{_e(_num(_get(analysis, 'd_safety.min'), '.3f'))} m); paper: "
        f"{PAPER['d_safety'][0]:.3f} ± {PAPER['d_safety'][1]:.3f} m.</p>",
    ]
    if t["truth"]:
        parts += [
            "<h2>Estimated against true values (synthetic cohort)</h2>",
            f"<p>Largest per-subject error of the mean lag: <b>"
            f"{_e(_num(_get(analysis, 'truth.lag_error_pp_max')))} pp</b> (per subject and "
            f"condition: {_e(_num(_get(analysis, 'truth.lag_error_pp_max_cell')))} pp).</p>",
            _html_table(head["truth"], t["truth"]),
            _html_table(head["truth_summary"], t["truth_summary"]),
        ]
    prm = analysis.get("params", {}) or {}
    parts += [
        "<h2>Parameters</h2>",
        _html_table(["parameter", "value"], [[k, v] for k, v in prm.items()]),
        "</body></html>",
    ]
    return "\n".join(parts) + "\n"


def render_markdown(
    analysis: Mapping[str, Any],
    figure_captions: list[str] | None = None,
    title: str = "Eye-arm-hand coordination: statistical report",
) -> str:
    """The report as Markdown tables (the figures are in ``report.html``)."""
    t = _tables(analysis)
    head = dict(_SECTIONS)
    n = analysis.get("n_trials", {}) or {}
    differ = _get(analysis, "effort.joints_differ", []) or []
    out = [
        f"# {title}",
        "",
        f"{n.get('analysed', '?')} trials analysed of {n.get('total', '?')} "
        f"({n.get('rejected', 0)} rejected by preprocessing).",
        "",
        "## Summary: ours beside the paper",
        "",
        _md_table(head["comparison"], t["comparison"]),
        "",
        "## Two-way ANOVA of the lag (subject × obstacle)",
        "",
        _method_text(analysis),
        "",
        _md_table(head["anova"], t["anova"]),
        "",
        _checks_text(analysis),
        "",
        "### Tukey HSD between subjects",
        "",
        _md_table(head["tukey"], t["tukey"]),
        "",
        "## Joint effort",
        "",
        f"Joints that differ: {', '.join(differ) or 'none'}.",
        "",
        _md_table(head["effort"], t["effort"]),
        "",
        "## Safety distance",
        "",
        f"d_safety = {_num(_get(analysis, 'd_safety.mean'), '.3f')} ± "
        f"{_num(_get(analysis, 'd_safety.sd'), '.3f')} m "
        f"(paper {PAPER['d_safety'][0]:.3f} ± {PAPER['d_safety'][1]:.3f} m).",
        "",
    ]
    if t["truth"]:
        out += [
            "## Estimated against true values (synthetic cohort)",
            "",
            f"Largest per-subject error of the mean lag: "
            f"{_num(_get(analysis, 'truth.lag_error_pp_max'))} pp.",
            "",
            _md_table(head["truth"], t["truth"]),
            "",
            _md_table(head["truth_summary"], t["truth_summary"]),
            "",
        ]
    if figure_captions:
        out += ["## Figures (in report.html)", ""] + [f"- {c}" for c in figure_captions] + [""]
    return "\n".join(out)
