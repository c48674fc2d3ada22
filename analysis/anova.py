"""Two-way ANOVA of the eye-arm lag: factors subject and obstacle presence (section III.B).

Model: ``lag ~ C(subject) * C(obstacle)`` fitted by ordinary least squares (statsmodels), tested
with ``anova_lm(typ=2)``: **Type II sums of squares**. Each main effect is tested after the other
main effect and ignoring the interaction (SS(A | B)), which is the most powerful test of the main
effects when there is no interaction (the hypothesis of the paper); the interaction row
SS(AB | A, B) is reported so that this assumption can be checked. For a balanced design
(equal trials per cell, as in the paper) Types I, II and III coincide; with rejected trials the
design becomes unbalanced and Type II keeps the main-effect tests independent of the order of
the factors. The error term is the residual of the full (interaction) model.

Effect size: partial eta squared, ``SS_effect / (SS_effect + SS_residual)``. Assumption checks:
Shapiro-Wilk on the model residuals (normality) and Levene (median-centred, Brown-Forsythe) across
the subject x obstacle cells (equal variances). Post hoc: Tukey HSD between subjects.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats


def _fit(data: pd.DataFrame, value: str):
    import statsmodels.formula.api as smf

    interaction = data.groupby(["subject", "obstacle"]).ngroups == (
        data["subject"].nunique() * data["obstacle"].nunique()
    )
    formula = (
        f"{value} ~ C(subject) * C(obstacle)"
        if interaction
        else (f"{value} ~ C(subject) + C(obstacle)")
    )
    return smf.ols(formula, data=data).fit(), interaction


def two_way_anova(
    df: pd.DataFrame, value: str = "lag", subject: str = "subject", factor: str = "obstacle"
) -> dict[str, Any]:
    """Two-way ANOVA of ``value`` on ``subject`` x ``factor`` (Type II SS), with checks.

    ``df`` has one row per trial. ``factor`` is the obstacle presence (bool or two labels).
    Returns a dict: ``table`` (rows ``subject``, ``obstacle``, ``interaction``, ``residual`` with
    ``sum_sq``, ``df``, ``F``, ``p``, ``partial_eta_sq``), ``ss_type`` (2), ``shapiro`` (W, p),
    ``levene`` (W, p), ``tukey`` (subject pairs: mean difference, adjusted p, reject), ``n``.
    """
    from statsmodels.stats.anova import anova_lm
    from statsmodels.stats.multicomp import pairwise_tukeyhsd

    data = pd.DataFrame(
        {
            "lag": df[value].to_numpy(float),
            "subject": df[subject].astype(str).to_numpy(),
            "obstacle": df[factor].astype(str).to_numpy(),
        }
    ).dropna()
    if data["subject"].nunique() < 2 or data["obstacle"].nunique() < 2:
        raise ValueError(
            "two-way ANOVA needs at least 2 subjects and both conditions; got "
            f"{data['subject'].nunique()} subject(s) and {data['obstacle'].nunique()} condition(s)"
        )
    model, has_interaction = _fit(data, "lag")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        aov = anova_lm(model, typ=2)
    names = {
        "C(subject)": "subject",
        "C(obstacle)": "obstacle",
        "C(subject):C(obstacle)": "interaction",
        "Residual": "residual",
    }
    ss_res = float(aov.loc["Residual", "sum_sq"])
    table: dict[str, dict[str, float]] = {}
    for row, name in names.items():
        if row not in aov.index:
            continue
        r = aov.loc[row]
        entry = {"sum_sq": float(r["sum_sq"]), "df": float(r["df"])}
        if name != "residual":
            entry["F"] = float(r["F"])
            entry["p"] = float(r["PR(>F)"])
            entry["partial_eta_sq"] = float(r["sum_sq"] / (r["sum_sq"] + ss_res))
        table[name] = entry

    resid = np.asarray(model.resid, dtype=float)
    shapiro = stats.shapiro(resid) if len(resid) >= 3 else (np.nan, np.nan)
    cells = [g["lag"].to_numpy() for _, g in data.groupby(["subject", "obstacle"])]
    cells = [c for c in cells if len(c) >= 2]
    levene = stats.levene(*cells, center="median") if len(cells) >= 2 else (np.nan, np.nan)

    tk = pairwise_tukeyhsd(data["lag"].to_numpy(), data["subject"].to_numpy(), alpha=0.05)
    groups = list(tk.groupsunique)
    pairs = []
    k = 0
    for i in range(len(groups)):
        for j in range(i + 1, len(groups)):
            pairs.append(
                {
                    "group1": str(groups[i]),
                    "group2": str(groups[j]),
                    "meandiff": float(tk.meandiffs[k]),
                    "p_adj": float(tk.pvalues[k]),
                    "lower": float(tk.confint[k][0]),
                    "upper": float(tk.confint[k][1]),
                    "reject": bool(tk.reject[k]),
                }
            )
            k += 1
    return {
        "ss_type": 2,
        "model": "lag ~ C(subject) * C(obstacle)"
        if has_interaction
        else ("lag ~ C(subject) + C(obstacle)"),
        "n": len(data),
        "table": table,
        "shapiro": {"W": float(shapiro[0]), "p": float(shapiro[1])},
        "levene": {"W": float(levene[0]), "p": float(levene[1])},
        "tukey": pairs,
    }


def balanced_two_way_ss(y: np.ndarray) -> dict[str, float]:
    """Sums of squares of a balanced two-way design from cell data ``y`` (a, b, n), by definition.

    SS_A = b n sum_i (ybar_i.. - ybar)^2, SS_B = a n sum_j (ybar_.j. - ybar)^2,
    SS_AB = n sum_ij (ybar_ij. - ybar_i.. - ybar_.j. + ybar)^2, SS_E = sum (y_ijk - ybar_ij.)^2.
    An independent check of :func:`two_way_anova` (all SS types agree when balanced).
    """
    y = np.asarray(y, dtype=float)
    a, b, n = y.shape
    grand = y.mean()
    ma = y.mean(axis=(1, 2))
    mb = y.mean(axis=(0, 2))
    mab = y.mean(axis=2)
    return {
        "A": float(b * n * np.sum((ma - grand) ** 2)),
        "B": float(a * n * np.sum((mb - grand) ** 2)),
        "AB": float(n * np.sum((mab - ma[:, None] - mb[None, :] + grand) ** 2)),
        "E": float(np.sum((y - mab[:, :, None]) ** 2)),
        "df_A": float(a - 1),
        "df_B": float(b - 1),
        "df_AB": float((a - 1) * (b - 1)),
        "df_E": float(a * b * (n - 1)),
    }
