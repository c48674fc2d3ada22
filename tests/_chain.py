"""The chain record -> preprocess -> analyze on a synthetic cohort, trial by trial, with the
``params.yaml`` settings and the margins (samples before the onset and after the grasp) that the
preprocess stage writes."""

from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd
from _params import config

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.lag import LagParams
from analysis.truth import read_truths
from preprocessing import PreprocessConfig
from preprocessing.cohort import margin_table, process_paths, tables
from sim.human import CohortConfig
from stages.record import record_cohort


class Chain(NamedTuple):
    cfg: PreprocessConfig
    results: list[Any]
    trials: pd.DataFrame
    res: dict[str, Any]
    lags: pd.DataFrame
    samples: pd.DataFrame
    raw: Path


def analyze_chain(c: Chain, **lag_overrides: Any) -> tuple[dict[str, Any], pd.DataFrame]:
    """(results, lags) of the analysis of ``c``'s tables with ``analysis.lag`` overridden."""
    lag = config("analysis.lag", LagParams, **lag_overrides)
    stats = config("analysis.stats", StatsConfig)
    margins = margin_table(c.results)
    return analyze(c.trials, c.samples, lag, stats, read_truths(c.trials, c.raw), margins=margins)


def record_and_analyze(cohort: CohortConfig, raw: Path) -> Chain:
    """Record ``cohort`` into ``raw``, preprocess each recording and analyze the tables."""
    paths = record_cohort(cohort, raw)
    cfg = config("preprocess", PreprocessConfig)
    results = process_paths(paths, cfg)
    trials, samples = tables(results, cfg)
    c = Chain(cfg, results, trials, {}, pd.DataFrame(), samples, raw)
    res, lags = analyze_chain(c)
    return c._replace(res=res, lags=lags)
