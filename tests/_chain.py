"""The chain record -> preprocess -> analyze on a synthetic cohort, trial by trial, with the
``params.yaml`` settings, the margins (samples before the onset and after the grasp) and the gaze
at the tracker's samples that the preprocess stage writes."""

from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd
from _params import config

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.lag import LagParams
from analysis.truth import read_truths
from preprocessing import PreprocessConfig
from preprocessing.cohort import gaze_table, margin_table, process_paths, tables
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
    margins, gaze = margin_table(c.results), gaze_table(c.results)
    truths = read_truths(c.trials, c.raw)
    return analyze(c.trials, c.samples, lag, stats, truths, margins=margins, gaze=gaze)


def record_and_analyze(cohort: CohortConfig, raw: Path) -> Chain:
    """Record ``cohort`` into ``raw``, preprocess each recording and analyze the tables."""
    paths = record_cohort(cohort, raw)
    cfg = config("preprocess", PreprocessConfig)
    results = process_paths(paths, cfg)
    trials, samples = tables(results, cfg)
    c = Chain(cfg, results, trials, {}, pd.DataFrame(), samples, raw)
    res, lags = analyze_chain(c)
    return c._replace(res=res, lags=lags)
