"""Linear mixed model of the eye-arm lag: condition as a fixed effect, subject as a random one.

Model (Laird-Ware, one random intercept per subject)::

    lag_ij = b0 + b1 [condition_ij = c] + u_i + e_ij,   u_i ~ N(0, s_u^2),  e_ij ~ N(0, s_e^2)

written ``lag ~ condition + (1 | subject)``, fitted by REML with :class:`statsmodels.regression.
mixed_linear_model.MixedLM`. Beside the paper's fixed-effects ANOVA (:mod:`analysis.anova`, which
treats the three subjects as the only subjects of interest) this model treats them as a sample
of a population of subjects: the condition effect is tested within subjects, and the subjects'
spread becomes a variance component (``s_u``) with the intra-class correlation
``ICC = s_u^2 / (s_u^2 + s_e^2)``.

Tests: Wald z of each fixed effect (REML fit) with its ``ci_level`` interval, and a likelihood
ratio test of the condition effect between two maximum-likelihood fits (REML likelihoods of
models with different fixed effects are not comparable). With few subjects the Wald interval of
the intercept is too narrow (the between-subject variance is estimated from a handful of
means); the within-subject condition effect is much less affected.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

MODEL = "lag ~ condition + (1 | subject)"


def _data(lags: pd.DataFrame, value: str, reference: str) -> pd.DataFrame:
    data = pd.DataFrame(
        {
            "lag": pd.to_numeric(lags[value], errors="coerce").to_numpy(float),
            "subject": lags["subject"].astype(str).to_numpy(),
            "condition": lags["condition"].astype(str).to_numpy(),
        }
    ).dropna()
    n_subj, levels = data["subject"].nunique(), sorted(data["condition"].unique())
    if n_subj < 2 or len(levels) < 2:
        raise ValueError(
            f"mixed model needs at least 2 subjects and 2 conditions; got {n_subj} subject(s) "
            f"and condition(s) {levels}"
        )
    if reference not in levels:
        raise ValueError(f"mixed model: reference condition {reference!r} not in {levels}")
    return data


def _fit(data: pd.DataFrame, formula: str, reml: bool) -> tuple[Any, list[str]]:
    import statsmodels.formula.api as smf

    model = smf.mixedlm(formula, data, groups=data["subject"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = model.fit(reml=reml)
    msgs = sorted({str(w.message).splitlines()[0] for w in caught})
    return res, msgs


def _term_name(term: str) -> str:
    """``C(condition, ...)[T.obstacle]`` -> ``obstacle``; ``Intercept`` -> ``intercept``."""
    if term == "Intercept":
        return "intercept"
    return term.rsplit("[T.", 1)[-1].rstrip("]") if "[T." in term else term


def mixed_model(
    lags: pd.DataFrame, value: str = "lag_target", reference: str = "free", ci_level: float = 0.95
) -> dict[str, Any]:
    """Fit ``lag ~ condition + (1 | subject)`` to one row per trial (columns ``subject``,
    ``condition`` and ``value``).

    Returns ``model``, ``method`` ("REML"), ``n``, ``n_groups``, ``reference``, ``ci_level``;
    ``fixed``: per term (``intercept`` = mean lag of the reference condition, then one entry per
    other condition = its difference from the reference) ``estimate``, ``se``, ``z``, ``p``,
    ``ci_low``, ``ci_high``; ``random``: ``subject_var``, ``subject_sd``, ``residual_var``,
    ``residual_sd``, ``icc``; ``lrt_condition``: ``chi2``, ``df``, ``p`` (ML fits);
    ``converged``, ``boundary`` (subject variance estimated at zero) and ``warnings``.
    """
    if not 0 < ci_level < 1:
        raise ValueError(f"ci_level: must be in (0, 1), got {ci_level}")
    data = _data(lags, value, reference)
    fixed = f"C(condition, Treatment(reference={reference!r}))"
    try:
        res, msgs = _fit(data, f"lag ~ {fixed}", reml=True)
        full_ml, msgs_full = _fit(data, f"lag ~ {fixed}", reml=False)
        null_ml, msgs_null = _fit(data, "lag ~ 1", reml=False)
    except (np.linalg.LinAlgError, ValueError) as exc:  # a singular fit: say so, do not crash
        raise ValueError(f"mixed model {MODEL}: the fit failed ({exc})") from None
    z_crit = float(stats.norm.ppf(0.5 + ci_level / 2))
    terms: dict[str, dict[str, float]] = {}
    for term in res.fe_params.index:
        est, se = float(res.fe_params[term]), float(res.bse_fe[term])
        z = est / se if se > 0 else float("nan")
        terms[_term_name(term)] = {
            "estimate": est,
            "se": se,
            "z": z,
            "p": float(2 * stats.norm.sf(abs(z))) if np.isfinite(z) else float("nan"),
            "ci_low": est - z_crit * se,
            "ci_high": est + z_crit * se,
        }
    var_u, var_e = float(np.asarray(res.cov_re)[0, 0]), float(res.scale)
    chi2 = max(0.0, 2.0 * float(full_ml.llf - null_ml.llf))
    df = data["condition"].nunique() - 1
    return {
        "model": MODEL,
        "method": "REML",
        "n": len(data),
        "n_groups": int(data["subject"].nunique()),
        "reference": reference,
        "ci_level": ci_level,
        "fixed": terms,
        "random": {
            "subject_var": var_u,
            "subject_sd": float(np.sqrt(max(var_u, 0.0))),
            "residual_var": var_e,
            "residual_sd": float(np.sqrt(var_e)),
            "icc": var_u / (var_u + var_e) if var_u + var_e > 0 else float("nan"),
        },
        "lrt_condition": {"chi2": chi2, "df": df, "p": float(stats.chi2.sf(chi2, df))},
        "converged": bool(res.converged and full_ml.converged and null_ml.converged),
        "boundary": bool(var_u <= 1e-8 * max(var_e, 1e-300)),
        "warnings": sorted(set(msgs) | set(msgs_full) | set(msgs_null)),
    }
