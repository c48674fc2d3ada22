"""Section: the learned models. Model selection (the chosen grid point per DS and the whole
cross-validation table), the evaluation of each DS, the couplings and the rest posture, the
learned fields and CDS rollouts (:mod:`analysis.report_sections.model_plots`), and the CDS lag
beside the human one; from ``selection.json``, ``evaluation.json`` and the model files."""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

from analysis import paper_values as pv
from analysis.figures import panels_png
from analysis.figures_models import plot_cv_curves
from analysis.report import Figure, Heading, Section, Text, missing, table
from analysis.report_inputs import MODEL_PARTS, ReportInputs
from analysis.report_sections._format import get, num, pm, scale
from analysis.report_sections.model_plots import UNITS, field_blocks, rollout_blocks

TITLE = "Learned models: selection, fields, rollouts and lag"


def _is_best(r: Mapping[str, Any], best: Mapping[str, Any]) -> bool:
    p = r.get("params", {}) or {}
    return bool(p) and all(best.get(k) == v for k, v in p.items())


def _rmse(r: Mapping[str, Any], f: float, unit: str) -> str:
    """Mean ± sd over the folds of the held-out trajectory RMSE, in display units."""
    return f"{pm(scale(r.get('mean_rmse'), f), scale(r.get('std_rmse'), f), '.3g')} {unit}"


def _grid_point(params: Mapping[str, Any]) -> list[str]:
    """The cells of a grid point: K, objective, max_iter."""
    return [
        num(params.get("n_components"), "d"),
        num(params.get("objective")),
        num(params.get("max_iter"), "d"),
    ]


def _parts(sel: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """The DS of a selection in the order eye, arm, hand (then any other)."""
    given = sel.get("parts") or {}
    order = [p for p in MODEL_PARTS if p in given] + [p for p in given if p not in MODEL_PARTS]
    return [(p, given[p]) for p in order]


def chosen_rows(sel: Mapping[str, Any]) -> list[list[str]]:
    """Per DS: the chosen grid point and its held-out scores."""
    rows = []
    for part, s in _parts(sel):
        unit, f = UNITS.get(part, ("", 1.0))
        best = s.get("best_params", {}) or {}
        r = next((r for r in s.get("results", []) if _is_best(r, best)), {})
        rows.append(
            [
                part,
                *_grid_point(best),
                _rmse(r, f, unit),
                num(r.get("test_direction_error"), ".3f"),
                num(r.get("all_stable")),
            ]
        )
    return rows


def cv_rows(sel: Mapping[str, Any]) -> list[list[str]]:
    """Every grid point of every DS (the cross-validation table)."""
    rows = []
    for part, s in _parts(sel):
        unit, f = UNITS.get(part, ("", 1.0))
        best = s.get("best_params", {}) or {}
        for r in s.get("results", []):
            p = r.get("params", {}) or {}
            rows.append(
                [
                    part,
                    *_grid_point(p),
                    _rmse(r, f, unit),
                    num(r.get("test_velocity_rmse"), ".3g"),
                    num(r.get("test_direction_error"), ".3f"),
                    num(r.get("all_stable")),
                    "chosen" if _is_best(r, best) else "",
                ]
            )
    return rows


def evaluation_rows(ev: Mapping[str, Any]) -> list[list[str]]:
    """Per DS: K, objective, stability, and velocity / trajectory errors (train, held-out)."""
    rows = []
    for part in MODEL_PARTS:
        m = get(ev, f"models.{part}")
        if not m:
            continue
        unit, f = UNITS[part]
        rows.append(
            [
                f"{part} ({m.get('state', '')})",
                num(m.get("K"), "d"),
                num(m.get("objective")),
                f"{num(m.get('stable'))} ({num(m.get('max_eig_sym_A'), '.3g')})",
                num(get(m, "train.velocity_rmse"), ".3g"),
                num(get(m, "held_out.velocity_rmse"), ".3g"),
                num(get(m, "held_out.direction_error"), ".3f"),
                f"{num(scale(get(m, 'train.trajectory_rmse'), f), '.3g')} {unit}",
                f"{num(scale(get(m, 'held_out.trajectory_rmse'), f), '.3g')} {unit}",
            ]
        )
    return rows


def other_model_rows(ev: Mapping[str, Any]) -> list[list[str]]:
    rows = []
    for name, label in (("coupling_ea", "eye-arm coupling"), ("coupling_ah", "arm-hand coupling")):
        m = get(ev, f"models.{name}")
        if m:
            rows.append(
                [
                    label,
                    num(m.get("K"), "d"),
                    num(get(m, "train.rmse"), ".4f"),
                    num(get(m, "held_out.rmse"), ".4f"),
                ]
            )
    rp = get(ev, "models.rest_posture")
    if rp:
        rows.append(
            [
                f"rest posture P(q | x), frame {rp.get('frame', '')} (rad)",
                num(rp.get("K"), "d"),
                num(get(rp, "train.rmse_rad"), ".4f"),
                num(get(rp, "held_out.rmse_rad"), ".4f"),
            ]
        )
    return rows


def rollout_summary_rows(ev: Mapping[str, Any]) -> list[list[str]]:
    """Cross-validated (held-out) CDS rollouts beside the rollouts from the training demos."""
    held, train = (
        get(ev, "cds.held_out_rollouts", {}) or {},
        get(ev, "cds.train_rollouts", {}) or {},
    )

    def both(key: str, spec: str = ".3g", f: float = 1.0) -> list[str]:
        return [num(scale(get(held, key), f), spec), num(scale(get(train, key), f), spec)]

    rows = [["rollouts", *both("n", "d")], ["all attractors reached", *both("all_reached")]]
    for part in MODEL_PARTS:
        unit, f = UNITS[part]
        rows.append([f"{part} attractor reached", *both(f"reached_{part}", "d")])
        rows.append([f"{part} trajectory RMSE ({unit})", *both(f"trajectory_rmse.{part}", f=f)])
    rows += [
        ["gaze-arm lag, convergence (%)", *both("lag_conv_pct_mean", ".1f")],
        ["gaze-arm lag, analysis definition (%)", *both("lag_analysis_pct_mean", ".1f")],
        ["arm convergence time (s)", *both("t_arm_s_mean", ".2f")],
    ]
    return rows


def lag_rows(ev: Mapping[str, Any], analysis: Mapping[str, Any] | None) -> list[list[str]]:
    """The CDS lag (held-out rollouts) beside the humans' (their demos, the analysis, paper)."""
    lag = get(ev, "cds.lag", {}) or {}
    human_free = get(analysis, "lag.free.mean") if analysis else None
    return [
        [
            "convergence (norms under a fraction of their start)",
            num(lag.get("rollout_held_out_conv_pct"), ".1f"),
            num(lag.get("human_conv_pct"), ".1f"),
            "",
            "",
        ],
        [
            "analysis definition (fixation entry / arm arrival)",
            num(lag.get("rollout_held_out_analysis_pct"), ".1f"),
            num(lag.get("human_analysis_pct"), ".1f"),
            num(human_free, ".1f"),
            num(pv.LAG_FREE.mean, ".2f"),
        ],
    ]


def _cv_figure(sel: Mapping[str, Any]) -> Figure | None:
    parts = {k: s for k, s in _parts(sel) if s.get("results")}
    if not parts:
        return None
    draws = [
        partial(
            plot_cv_curves,
            results=s["results"],
            best=s.get("best_params", {}) or {},
            title=part,
        )
        for part, s in parts.items()
    ]
    return Figure(
        "cv-curves",
        panels_png(draws, size=(4.2 * len(draws), 3.4)),
        "Held-out trajectory RMSE (mean ± sd over the folds) against the number of Gaussians, "
        "per objective; the chosen grid point circled. Units as stored: px (eye), m (arm), rad "
        "(hand).",
    )


def _selection_blocks(sel: Mapping[str, Any] | None, path: object) -> list:
    if sel is None:
        return [Heading("Model selection"), missing("model selection", path, "train")]
    grid = ", ".join(f"{k} {v}" for k, v in (sel.get("grid") or {}).items())
    return [
        Heading("Model selection (SEDS per DS, cross-validated)"),
        Text(
            f"{sel.get('n_folds', '?')}-fold cross-validation over the demonstrations, metric "
            f"{sel.get('metric', '?')} (held-out rollout against the held-out demonstration); "
            f"grid: {grid}. The grid point of least mean held-out RMSE is chosen.",
            "note",
        ),
        table(
            ["DS", "K", "objective", "max_iter", "held-out RMSE", "direction error", "stable"],
            chosen_rows(sel),
        ),
        *([fig] if (fig := _cv_figure(sel)) is not None else []),
        Heading("Cross-validation table"),
        table(
            [
                "DS",
                "K",
                "objective",
                "max_iter",
                "held-out RMSE",
                "velocity RMSE",
                "direction error",
                "stable",
                "",
            ],
            cv_rows(sel),
            left=1,
        ),
    ]


def _evaluation_blocks(ev: Mapping[str, Any] | None, analysis, path: object) -> list:
    if ev is None:
        return [Heading("Evaluation"), missing("model evaluation", path, "train")]
    n = ev.get("n_trials", {}) or {}
    return [
        Heading("Evaluation of each DS (full train evaluation)"),
        Text(
            f"CDS trained on {n.get('cds', '?')} demonstrations (conditions "
            f"{', '.join(ev.get('cds_conditions', []) or [])}); rest posture on "
            f"{n.get('rest_posture', '?')}. Velocity RMSE in the state's unit per s; direction "
            "error = mean |1 − cos| between predicted and demonstrated velocities; stable: "
            "largest eigenvalue of the symmetric part of every A_k (negative = stable). The two "
            "trajectory RMSEs measure different rollouts (evaluation.json models.<ds>.train and "
            ".held_out): the coupled CDS from the training demos' starts, and each DS alone, "
            "rolled out by the model selection from the held-out demos' starts.",
            "note",
        ),
        table(
            [
                "DS",
                "K",
                "objective",
                "stable (max eig)",
                "train velocity RMSE",
                "held-out velocity RMSE",
                "held-out direction error",
                "trajectory RMSE, final CDS on its training demos",
                "trajectory RMSE, SEDS alone on held-out demos (CV)",
            ],
            evaluation_rows(ev),
        ),
        table(["model", "K", "train RMSE", "held-out RMSE"], other_model_rows(ev)),
        Heading("CDS rollouts: cross-validated (held out) and on the training demos"),
        table(["quantity", "held-out (CV folds)", "training demos"], rollout_summary_rows(ev)),
        Heading("Gaze-arm lag: the CDS beside the humans"),
        Text(str(get(ev, "cds.lag.definition", "")), "note"),
        table(
            [
                "lag definition",
                "CDS, held-out rollouts (%)",
                "human demos (%)",
                "human analysis, free (%)",
                "paper, free (%)",
            ],
            lag_rows(ev, analysis),
        ),
    ]


def models_section(inp: ReportInputs, field_grid_points: int, rollout_demos: int, factor: float):
    """The learned models, each part degrading to a note when its file is absent."""
    files = inp.paths.files()
    blocks: list = _selection_blocks(inp.selection, files["selection"][0])
    blocks += _evaluation_blocks(inp.evaluation, inp.analysis, files["evaluation"][0])
    blocks += field_blocks(inp.fields, inp.demos, field_grid_points, files)
    blocks += rollout_blocks(inp.cds, inp.demos, inp.evaluation, rollout_demos, factor, files)
    return Section("models", TITLE, tuple(blocks))
