"""The learned fields as streamlines and the CDS rollouts against demonstrations, for the
models section: figures (:mod:`analysis.figures_models`) and their tables."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np

from analysis.figures import panels_png
from analysis.figures_models import (
    extent_of,
    field_slice,
    plane_basis,
    plot_field,
    plot_rollout_norms,
    plot_rollout_paths,
)
from analysis.report import Figure, Heading, Text, missing, table
from analysis.report_sections._format import num
from models.selection import trajectory_rmse

STATES = {"eye": "xi_e", "arm": "xi_a", "hand": "xi_h"}
"""Each DS's state, by the names of DESIGN.md (the keys of a demonstration and of a rollout)."""
UNITS = {"eye": ("px", 1.0), "arm": ("mm", 1e3), "hand": ("rad", 1.0)}
"""Display unit and factor from the stored unit (px, m, rad) of each DS's state."""


def _projected_field(model: Any, paths: Sequence[np.ndarray], n_grid: int, f: float):
    """(field on the plane, projected paths, fraction of the paths' squared norm in the plane),
    in display units (``f`` x the stored unit)."""
    att = np.asarray(model.attractor_, float)
    basis = plane_basis(np.vstack(paths), att)
    rel = [np.asarray(p, float) - att for p in paths]
    proj = [r @ basis.T for r in rel]
    kept = sum(float(np.sum(p**2)) for p in proj) / max(
        sum(float(np.sum(r**2)) for r in rel), 1e-300
    )
    fld = field_slice(model.predict, att, basis, extent_of(proj), n_grid)
    shown = {k: fld[k] * f for k in ("u", "v", "du", "dv")}
    return {**shown, "speed": fld["speed"]}, [p * f for p in proj], kept


def field_blocks(
    fields: Mapping[str, Any],
    demos: Sequence[Mapping[str, Any]] | None,
    n_grid: int,
    files: Mapping[str, tuple[object, str]],
) -> list:
    """One figure of the three learned fields (a panel each) and a table of the fields."""
    blocks: list = [Heading("Learned fields (SEDS), with the demonstrations")]
    if not demos:
        return [
            *blocks,
            missing("demonstrations to draw the fields over", "data/clean", "preprocess"),
        ]
    draws, rows = [], []
    for part, state in STATES.items():
        model = fields.get(part)
        if model is None or not hasattr(model, "predict"):
            blocks.append(missing(f"{part} field", files[part][0], "train"))
            continue
        unit, f = UNITS[part]
        fld, paths, kept = _projected_field(model, [d[state] for d in demos], n_grid, f)
        dim = len(np.asarray(model.attractor_))
        title = f"{part} ({state}, {dim}-D" + (", projected)" if dim > 2 else ")")
        axes = (
            (f"{state}_u ({unit})", f"{state}_v ({unit})")
            if dim == 2
            else (f"principal axis 1 ({unit})", f"principal axis 2 ({unit})")
        )
        draws.append(partial(plot_field, field=fld, paths=paths, title=title, axes=axes))
        rows.append(
            [
                part,
                num(dim, "d"),
                num(getattr(model, "n_components_", None), "d"),
                num(model.is_stable() if hasattr(model, "is_stable") else None),
                num(model.stable_dt() if hasattr(model, "stable_dt") else None, ".3g"),
                f"{100 * kept:.1f}%",
            ]
        )
    if draws:
        blocks.append(
            Figure(
                "fields",
                panels_png(draws, size=(4.2 * len(draws), 3.8)),
                "Learned SEDS fields: streamlines coloured by log speed, the demonstrations "
                "(grey, dots at their starts) and the attractor (star). The arm and hand fields "
                "are drawn on the plane through the attractor spanned by the demonstrations' "
                "first two principal directions, with the velocities projected onto it.",
            )
        )
        blocks.append(
            table(
                [
                    "DS",
                    "dimensions",
                    "K",
                    "stable",
                    "largest stable Euler step (s)",
                    "demos' squared distance in the drawn plane",
                ],
                rows,
            )
        )
    return blocks


def _pick(demos: Sequence[Mapping[str, Any]], n: int) -> list[Mapping[str, Any]]:
    """``n`` demos evenly spread over the list (all when there are fewer)."""
    if len(demos) <= n:
        return list(demos)
    return [demos[i] for i in np.linspace(0, len(demos) - 1, n).round().astype(int)]


def _rollout(cds: Any, demo: Mapping[str, Any], factor: float) -> tuple[Any, dict[str, float]]:
    n = math.ceil(factor * (len(demo["xi_e"]) - 1))
    r = cds.rollout(demo["xi_e"][0], demo["xi_a"][0], demo["xi_h"][0], demo["dt"], n)
    m = min(len(demo["xi_a"]) - 1, n) + 1
    errs = {}
    for part, state in STATES.items():
        errs[part] = UNITS[part][1] * trajectory_rmse(getattr(r, state)[:m], demo[state][:m])
    errs["end_arm"] = 1e3 * float(np.linalg.norm(r.xi_a[-1]))
    return r, errs


def _groups(demos, evaluation) -> dict[str, list]:
    trained = (evaluation or {}).get("cds_conditions")
    if not trained:
        return {"demos": list(demos)}
    return {
        "held out": [d for d in demos if d["condition"] not in trained],
        "training": [d for d in demos if d["condition"] in trained],
    }


def rollout_blocks(
    cds: Any,
    demos: Sequence[Mapping[str, Any]] | None,
    evaluation: Mapping[str, Any] | None,
    n_demos: int,
    factor: float,
    files: Mapping[str, tuple[object, str]],
) -> list:
    """CDS rollouts from the starts of demonstrations, drawn against them, with their errors."""
    blocks: list = [Heading("CDS rollouts from the demonstrations' starts")]
    if cds is None or not hasattr(cds, "rollout"):
        return [*blocks, missing("CDS rollouts", files["cds"][0], "train")]
    if not demos:
        return [*blocks, missing("demonstrations", "data/clean", "preprocess")]
    picked = [(g, d) for g, ds in _groups(demos, evaluation).items() for d in _pick(ds, n_demos)]
    rolls = [(g, d, *_rollout(cds, d, factor)) for g, d in picked]
    trained = ", ".join((evaluation or {}).get("cds_conditions", []) or []) or "unknown"
    blocks.append(
        Text(
            f"The final CDS (trained on the {trained} demonstrations) rolled out for {factor:g} "
            "times each demonstration's duration from its first state. 'held out': "
            "demonstrations of conditions the CDS was not trained on (an obstacle reach, which "
            "the CDS alone does not avoid: the robot adds via-points); the cross-validated "
            "rollouts of held-out folds are summarised in the table above.",
            "note",
        )
    )
    groups = [g for g, *_ in rolls]
    basis = plane_basis(np.vstack([d["xi_a"] for d in demos]), np.zeros(3))
    paths = partial(
        plot_rollout_paths,
        demos=[1e3 * d["xi_a"] @ basis.T for _, d, _, _ in rolls],
        rollouts=[1e3 * r.xi_a @ basis.T for _, _, r, _ in rolls],
        groups=groups,
        title="arm: rollouts (solid), demos (dashed)",
        axes=("principal axis 1 (mm)", "principal axis 2 (mm)"),
    )
    norms = [
        partial(
            plot_rollout_norms,
            demo_t=[d["t"] - d["t"][0] for _, d, _, _ in rolls],
            demo_norm=[np.linalg.norm(d[state], axis=1) for _, d, _, _ in rolls],
            roll_t=[r.t for _, _, r, _ in rolls],
            roll_norm=[np.linalg.norm(getattr(r, state), axis=1) for _, _, r, _ in rolls],
            groups=groups,
            title=f"{part}: distance to the attractor",
        )
        for part, state in STATES.items()
    ]
    blocks.append(
        Figure(
            "rollouts",
            panels_png([paths, *norms], size=(16.0, 3.8)),
            "CDS rollouts from the demonstrations' starts (orange: demos of a condition the CDS "
            "was not trained on; green: training demos): the arm path on the plane of the "
            "field figure's arm panel, and the normalised distance to each attractor over time "
            "(rollouts solid, demos dashed).",
        )
    )
    rows = [
        [
            d["trial_id"],
            d["condition"],
            g,
            num(e["eye"], ".1f"),
            num(e["arm"], ".1f"),
            num(e["hand"], ".3f"),
            num(e["end_arm"], ".2f"),
        ]
        for g, d, _, e in rolls
    ]
    blocks.append(
        table(
            [
                "demonstration",
                "condition",
                "group",
                "eye RMSE (px)",
                "arm RMSE (mm)",
                "hand RMSE (rad)",
                "final ‖ξ_a‖ (mm)",
            ],
            rows,
        )
    )
    return blocks
