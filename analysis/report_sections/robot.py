"""Section: the robot trials of every experiment (``out/trials/<experiment>.parquet``, one row
per trial, and ``<experiment>_summary.json``): outcomes per method and scenario with Wilson
intervals of the success rate, clearances, re-plan latency, the gaze-arm lag, the failures."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from analysis.figures import panels_png
from analysis.figures_robot import plot_distribution, plot_outcomes
from analysis.report import Figure, Heading, Section, Text, table
from analysis.report_inputs import Experiment
from analysis.report_sections._format import get, interval, num, pm

TITLE = "Robot trials"


def wilson_interval(k: int, n: int, level: float) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n at confidence ``level``."""
    if n <= 0:
        return float("nan"), float("nan")
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def _col(g: pd.DataFrame, name: str) -> pd.Series:
    """A numeric column (all NaN when the table lacks it)."""
    if name not in g.columns:
        return pd.Series(np.nan, index=g.index)
    return pd.to_numeric(g[name], errors="coerce")


def _stat(s: pd.Series, fn: str, factor: float = 1.0) -> float | None:
    s = s.dropna()
    return float(getattr(s, fn)()) * factor if len(s) else None


def _groups(t: pd.DataFrame) -> list[tuple[str, str, pd.DataFrame]]:
    t = t.assign(method=t.get("method", "?"), scenario=t.get("scenario", "?"))
    return [(str(m), str(s), g) for (m, s), g in t.groupby(["method", "scenario"], sort=False)]


def _failures(g: pd.DataFrame) -> pd.Series:
    if "failure" not in g.columns:
        return pd.Series(dtype=str)
    f = g["failure"].dropna().astype(str)
    return f[f != ""]


def outcome_rows(t: pd.DataFrame, level: float) -> list[list[str]]:
    """Per method and scenario: n, successes with the rate and its Wilson interval, failure
    counts per class, clearance, re-plan latency, gaze-arm lag, completion time, and in how many
    trials the robot touched the table before the grasp ("–" when not recorded)."""
    rows = []
    for method, scenario, g in _groups(t):
        n = len(g)
        k = int(g["success"].astype(bool).sum()) if "success" in g.columns else 0
        lo, hi = wilson_interval(k, n, level)
        fails = _failures(g).value_counts()
        clear = _col(g, "min_obstacle_clearance_m")
        lat = _col(g, "replan_latency_steps")
        lag = _col(g, "gaze_arm_lag_pct")
        rows.append(
            [
                method,
                scenario,
                num(n, "d"),
                f"{k}/{n} = {100 * k / n:.0f}% {interval(100 * lo, 100 * hi, '.0f')}",
                ", ".join(f"{c}: {v}" for c, v in fails.items()) or "none",
                f"{num(_stat(clear, 'mean', 1e3), '.1f')} / {num(_stat(clear, 'min', 1e3), '.1f')}",
                f"{num(_stat(lat, 'mean'), '.2f')} / {num(_stat(lat, 'max'), '.0f')}",
                pm(_stat(lag, "mean"), _stat(lag, "std"), ".1f"),
                num(_stat(_col(g, "completion_time_s"), "mean"), ".2f"),
                _table_contacts(g),
            ]
        )
    return rows


def _table_contacts(g: pd.DataFrame) -> str:
    s = _col(g, "table_contact_s")
    if not len(s.dropna()):
        return "–"
    return f"{int((s > 0).sum())} (max {s.max():.2f} s)"


def _short(label: str, n: int = 32) -> str:
    """A figure label of at most ``n`` characters (the tables carry the full names)."""
    return label if len(label) <= n else label[: n - 1] + "…"


def _figure(exp: Experiment) -> Figure | None:
    t = exp.table
    groups = _groups(t)
    if not groups:
        return None
    labels = [_short(f"{m} / {s}") for m, s, _ in groups]
    classes = sorted({c for _, _, g in groups for c in _failures(g).unique()})
    draws = [
        partial(
            plot_outcomes,
            labels=labels,
            success=[
                int(g["success"].astype(bool).sum()) if "success" in g else 0 for *_, g in groups
            ],
            failures={c: [int((_failures(g) == c).sum()) for *_, g in groups] for c in classes},
        )
    ]
    what = ["outcomes"]
    clear = [
        (lab, 1e3 * _col(g, "min_obstacle_clearance_m"))
        for lab, (*_, g) in zip(labels, groups, strict=True)
    ]
    clear = [(lab, v.dropna().to_numpy()) for lab, v in clear if v.notna().any()]
    if clear:
        lines = {"contact (0 mm)": 0.0}
        d = get(exp.summary, "d_safety_m")
        if isinstance(d, int | float):
            lines[f"via-point distance d_safety {1e3 * d:.0f} mm"] = 1e3 * d
        draws.append(
            partial(
                plot_distribution,
                groups=clear,
                title="Closest approach to the obstacle",
                xlabel="minimum hand-obstacle clearance (mm)",
                lines=lines,
            )
        )
        what.append("clearances")
    lat = [
        (lab, _col(g, "replan_latency_steps")) for lab, (*_, g) in zip(labels, groups, strict=True)
    ]
    lat = [(lab, v.dropna().to_numpy()) for lab, v in lat if v.notna().any()]
    if lat:
        draws.append(
            partial(
                plot_distribution,
                groups=lat,
                title="Re-plan latency after a perturbation",
                xlabel="control steps from the change to the new plan",
                lines={"one step": 1.0},
            )
        )
        what.append("re-plan latency")
    return Figure(
        f"robot-{exp.name}",
        panels_png(draws, size=(5.2 * len(draws), 0.9 + 0.45 * len(labels) + 1.6)),
        f"Experiment {exp.name}: " + ", ".join(what) + " per method and scenario (dots: trials; "
        "bar: median).",
    )


def _failed_rows(t: pd.DataFrame, limit: int) -> list[list[str]]:
    if "success" not in t.columns:
        return []
    bad = t[~t["success"].astype(bool)]
    cols = ["method", "scenario", "seed", "failure", "cause"]
    return [[str(r.get(c, "")) for c in cols] for _, r in bad.head(limit).iterrows()]


def _lag_rows(summary: Mapping[str, Any] | None) -> list[list[str]]:
    """Per scenario: the robot's gaze-arm lag (the humans' definition, mean ± sd and n), the
    humans' of the same condition, and the robot's convergence lag."""
    per = (get(summary, "gaze_arm_lag_pct") or {}).get("per_scenario") or {}
    return [
        [
            scenario,
            pm(v.get("mean"), v.get("sd"), ".1f"),
            f"{v.get('n', 0)} of {v.get('n_trials', 0)}",
            pm(v.get("human_mean"), v.get("human_sd"), ".1f"),
            num(v.get("conv_mean"), ".1f"),
        ]
        for scenario, v in per.items()
    ]


def _d_safety_text(summary: Mapping[str, Any] | None) -> str:
    d, src = get(summary, "d_safety_m"), get(summary, "d_safety_source")
    if d is None:
        return ""
    return f" Via-point distance d_safety = {num(d, '.3f')} m" + (f" ({src})." if src else ".")


def experiment_blocks(exp: Experiment, level: float, max_failures: int) -> list:
    t = exp.table
    methods = sorted(t["method"].astype(str).unique()) if "method" in t.columns else []
    scenarios = list(dict.fromkeys(t["scenario"].astype(str))) if "scenario" in t.columns else []
    blocks: list = [
        Heading(f"Experiment {exp.name}"),
        Text(
            f"{len(t)} trials from {exp.path}: methods {', '.join(methods) or '?'}; scenarios "
            f"{', '.join(scenarios) or '?'}." + _d_safety_text(exp.summary)
        ),
    ]
    if not len(t):
        return [*blocks, Text("The table has no trials.", "missing")]
    blocks.append(
        table(
            [
                "method",
                "scenario",
                "trials",
                f"success [{100 * level:g}% Wilson]",
                "failures",
                "clearance mean / min (mm)",
                "re-plan latency mean / max (steps)",
                "gaze-arm lag (%)",
                "completion (s)",
                "on the table before the grasp (trials)",
            ],
            outcome_rows(t, level),
            left=2,
        )
    )
    fig = _figure(exp)
    if fig is not None:
        blocks.append(fig)
    done = get(exp.summary, "done") or {}
    if done and "cds" in methods:  # the summary's criteria are those of the CDS validation
        rows = [[k.replace("_", " "), num(bool(v))] for k, v in done.items()]
        blocks.append(table(["done criterion of the CDS validation (method cds)", "met"], rows))
    lag = _lag_rows(exp.summary)
    if lag:
        head = ["scenario", "robot lag (%)", "defined", "humans (%)", "robot, convergence (%)"]
        cap = (
            "Gaze-arm lag: the gaze's entry on the target in % of the arm's movement time "
            "(analysis.lag, the humans' definition), beside the humans' of the same condition"
        )
        blocks.append(table(head, lag, caption=cap))
    failed = _failed_rows(t, max_failures)
    if failed:
        n_bad = int((~t["success"].astype(bool)).sum())
        cap = f"failed trials ({len(failed)} of {n_bad} listed)"
        blocks.append(
            table(["method", "scenario", "seed", "failure", "cause"], failed, left=5, caption=cap)
        )
    return blocks


def robot_section(
    experiments: Mapping[str, Experiment], trials_dir: object, level: float, max_failures: int
) -> Section:
    if not experiments:
        return Section(
            "robot",
            TITLE,
            (
                Text(
                    f"No robot trials: {trials_dir} holds no <experiment>.parquet (run the "
                    "validate stage, or the dmp experiment).",
                    "missing",
                ),
            ),
        )
    blocks: list = [
        Text(
            f"Experiments found: {', '.join(experiments)}. Success rates with {100 * level:g}% "
            "Wilson score intervals (trials are independent seeds). Clearance: the smallest "
            "hand-obstacle distance of a trial; re-plan latency: control steps between an object "
            "moving and the new plan.",
            "note",
        )
    ]
    for exp in experiments.values():
        blocks += experiment_blocks(exp, level, max_failures)
    return Section("robot", TITLE, tuple(blocks))
