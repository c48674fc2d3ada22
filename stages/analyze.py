"""Stage ``analyze``: clean trials -> eye-arm lag, two-way ANOVA, joint effort, safety distance.

Reads ``data/clean/trials.parquet`` and ``data/clean/samples.parquet`` (stage ``preprocess``) and,
for synthetic cohorts, the generator's ground truth from the raw MCAP files' metadata (only the
metadata records are read). Writes ``out/report/analysis.json`` (nested objects, so DVC metrics
show dotted keys such as ``lag.free.mean`` or ``anova.subject.p``) and
``out/report/lags.parquet`` (one row per analysed trial, with the true values beside the
estimates when known). All outputs are written to a temporary name and renamed.

Usage: ``python -m stages.analyze --clean data/clean --raw data/raw --out out/report
[--params params.yaml]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.anova import two_way_anova
from analysis.effort import EFFORT_TESTS, effort_table
from analysis.lag import LagParams, summarise_lags, trial_lags
from analysis.safety import min_obstacle_distance, safety_summary
from analysis.truth import compare_with_truth, truth_table
from stages import recording_format as fmt
from stages.atomic import write_json, write_parquet


class AnalysisConfigError(ValueError):
    """An ``analysis:`` parameter is unknown, of the wrong type or out of range."""


@dataclass(frozen=True)
class AnalysisConfig:
    """The ``analysis:`` section of ``params.yaml``.

    Lag detection (see :class:`analysis.lag.LagParams`): ``fixation_threshold_px`` (px),
    ``min_dwell_s`` (s), ``arm_method``, ``arm_tail_fraction``, ``arm_speed_fraction``,
    ``onset_method``, ``gaze_crossing``. Statistics: ``alpha`` (significance level of the ANOVA
    decisions, the effort tests after Holm correction and Tukey HSD), ``effort_test`` (one of
    ``analysis.effort.EFFORT_TESTS``). Figures: ``profile_points`` (s grid of Fig. 2).
    """

    fixation_threshold_px: float = 25.0
    min_dwell_s: float = 0.08
    arm_method: str = "tail"
    arm_tail_fraction: float = 0.4
    arm_speed_fraction: float = 0.05
    onset_method: str = "clean"
    gaze_crossing: str = "linear"
    alpha: float = 0.05
    effort_test: str = "welch"
    profile_points: int = 101

    def __post_init__(self) -> None:
        try:
            self.lag_params()
        except ValueError as exc:
            raise AnalysisConfigError(f"analysis: {exc}") from None
        if not 0 < self.alpha < 0.5:
            raise AnalysisConfigError(f"analysis.alpha: must be in (0, 0.5), got {self.alpha}")
        if self.effort_test not in EFFORT_TESTS:
            raise AnalysisConfigError(
                f"analysis.effort_test: must be one of {list(EFFORT_TESTS)}, got "
                f"{self.effort_test!r}"
            )
        if not 11 <= self.profile_points <= 2001:
            raise AnalysisConfigError(
                f"analysis.profile_points: must be in [11, 2001], got {self.profile_points}"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> AnalysisConfig:
        """Build from the ``analysis:`` mapping; missing keys take defaults, unknown keys fail."""
        data = dict(data or {})
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise AnalysisConfigError(
                f"analysis: unknown key(s) {unknown}; known: {sorted(fields)}"
            )
        kwargs = {}
        for k, v in data.items():
            tp = type(getattr(cls(), k))
            if tp is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if not isinstance(v, tp) or isinstance(v, bool):
                raise AnalysisConfigError(f"analysis.{k}: must be of type {tp.__name__}, got {v!r}")
            kwargs[k] = v
        return cls(**kwargs)

    def lag_params(self) -> LagParams:
        return LagParams(
            fixation_threshold_px=self.fixation_threshold_px,
            min_dwell_s=self.min_dwell_s,
            arm_method=self.arm_method,
            arm_tail_fraction=self.arm_tail_fraction,
            arm_speed_fraction=self.arm_speed_fraction,
            onset_method=self.onset_method,
            gaze_crossing=self.gaze_crossing,
        )


def _anova_section(res: Mapping[str, Any], alpha: float) -> dict[str, Any]:
    out: dict[str, Any] = {
        "ss_type": res["ss_type"],
        "model": res["model"],
        "n": res["n"],
    }
    for name, row in res["table"].items():
        out[name] = dict(row)
        if "p" in row:
            out[name]["significant"] = bool(row["p"] < alpha)
    out["shapiro"] = res["shapiro"]
    out["levene"] = res["levene"]
    out["tukey"] = {
        f"{p['group1']}-{p['group2']}": {k: p[k] for k in p if k not in ("group1", "group2")}
        for p in res["tukey"]
    }
    return out


def analyze(
    trials: pd.DataFrame,
    samples: pd.DataFrame,
    cfg: AnalysisConfig = AnalysisConfig(),
    truths: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[dict[str, Any], pd.DataFrame]:
    """The whole analysis of one cohort: ``(analysis dict, per-trial table)``.

    ``truths``: the rig's truth dict per trial_id (synthetic cohorts) or None.
    """
    lags = trial_lags(samples, trials, cfg.lag_params())
    if lags.empty:
        raise ValueError("no kept trial with samples to analyse")
    safety = min_obstacle_distance(samples)
    lags = lags.merge(
        safety[["trial_id", "d_min"]].rename(columns={"d_min": "d_safety"}),
        on="trial_id",
        how="left",
    )
    kept_samples = samples[samples["trial_id"].isin(lags["trial_id"])]
    lag_summary = summarise_lags(lags)
    result: dict[str, Any] = {
        "n_trials": {
            "total": len(trials),
            "rejected": int(trials["rejected"].astype(bool).sum()),
            "analysed": len(lags),
            "lag_undetected": int(lags["lag_target"].isna().sum()),
        },
        "lag": lag_summary,
    }
    with_lag = lags.dropna(subset=["lag_target"]).assign(obstacle=lambda d: d["condition"])
    result["anova"] = _anova_section(two_way_anova(with_lag, value="lag_target"), cfg.alpha)
    joints = [j for j in fmt.IMU_JOINTS if j in samples.columns]
    result["effort"] = effort_table(kept_samples, joints, test=cfg.effort_test, alpha=cfg.alpha)
    result["d_safety"] = safety_summary(safety[safety["trial_id"].isin(lags["trial_id"])])
    if truths:
        tt = truth_table(truths)
        comp = compare_with_truth(lags, tt, safety)
        if comp.get("available"):
            result["truth"] = comp
            lags = lags.merge(tt, on="trial_id", how="left")
    result["params"] = dataclasses.asdict(cfg)
    return result, lags


# ----------------------------------------------------------------------------------------- I/O


def _recording_path(raw_dir: Path, file: str, trial_id: str) -> Path | None:
    for p in (Path(file), raw_dir / Path(file).name, raw_dir / f"{trial_id}.mcap"):
        if str(p) and p.is_file():
            return p
    return None


def read_truth(path: Path) -> dict[str, Any] | None:
    """The generator's ground truth stored in an MCAP file's metadata, or None.

    Reads the metadata records only (through the summary section); falls back to the full,
    validated reader (``stages.ingest.read_recording``) for files without a usable summary.
    """
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as fh:
            for meta in make_reader(fh).iter_metadata():
                if meta.name == fmt.METADATA_TRUTH:
                    return json.loads(meta.metadata["json"])
        return None
    except Exception:  # truncated or summary-less file: use the robust reader
        from stages.ingest import RecordingError, read_recording

        try:
            return read_recording(path).truth
        except RecordingError:
            return None


def read_truths(trials: pd.DataFrame, raw_dir: Path | str | None) -> dict[str, dict[str, Any]]:
    """Truth per trial_id for the kept trials whose raw file holds a ground truth."""
    if raw_dir is None:
        return {}
    raw_dir = Path(raw_dir)
    out = {}
    for rec in trials[~trials["rejected"].astype(bool)].itertuples(index=False):
        path = _recording_path(raw_dir, str(getattr(rec, "file", "")), rec.trial_id)
        tr = read_truth(path) if path is not None else None
        if tr:
            out[str(rec.trial_id)] = tr
    return out


def json_ready(x: Any) -> Any:
    """Plain JSON data: numpy scalars to Python, NaN and inf to None."""
    if isinstance(x, Mapping):
        return {str(k): json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_ready(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def run(
    clean_dir: Path | str,
    out_dir: Path | str,
    cfg: AnalysisConfig = AnalysisConfig(),
    raw_dir: Path | str | None = None,
) -> dict[str, Any]:
    """Read the clean tables (and truth), analyse, write ``analysis.json`` and ``lags.parquet``."""
    clean_dir, out_dir = Path(clean_dir), Path(out_dir)
    for name in ("trials.parquet", "samples.parquet"):
        if not (clean_dir / name).is_file():
            raise FileNotFoundError(f"{clean_dir / name}: missing (run the preprocess stage)")
    trials = pd.read_parquet(clean_dir / "trials.parquet")
    samples = pd.read_parquet(clean_dir / "samples.parquet")
    result, lags = analyze(trials, samples, cfg, read_truths(trials, raw_dir))
    result = json_ready(result)
    write_json(out_dir / "analysis.json", result, sort_keys=False)
    write_parquet(lags, out_dir / "lags.parquet")
    return result


def load_config(params: Path | str | None) -> AnalysisConfig:
    """The ``analysis:`` section of a params file (defaults when the file or section is absent)."""
    import yaml

    if params is None or not Path(params).is_file():
        return AnalysisConfig()
    data = yaml.safe_load(Path(params).read_text()) or {}
    return AnalysisConfig.from_dict(data.get("analysis"))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="analyze", description=__doc__.splitlines()[0])
    p.add_argument("--clean", type=Path, default=Path("data/clean"), help="clean tables folder")
    p.add_argument(
        "--raw",
        type=Path,
        default=None,
        help="raw MCAP folder (ground truth of synthetic cohorts; optional)",
    )
    p.add_argument("--out", type=Path, default=Path("out/report"), help="output folder")
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    return p


def summary_lines(result: Mapping[str, Any]) -> list[str]:
    """Short human-readable summary of an analysis (for the CLI)."""
    lag, an = result["lag"], result["anova"]

    def f(x: Any, spec: str = ".2f") -> str:
        return "n/a" if x is None else format(x, spec)

    lines = [
        f"lag free {f(lag.get('free', {}).get('mean'))} +- {f(lag.get('free', {}).get('sd'))} %,"
        f" obstacle {f(lag.get('obstacle', {}).get('mean'))} +- "
        f"{f(lag.get('obstacle', {}).get('sd'))} %, to obstacle "
        f"{f(lag['to_obstacle'].get('mean'))} %",
        f"ANOVA subject F={f(an['subject']['F'])} p={f(an['subject']['p'], '.4f')}; obstacle "
        f"F={f(an['obstacle']['F'])} p={f(an['obstacle']['p'], '.4f')}",
        f"d_safety {f(result['d_safety']['mean'], '.3f')} +- "
        f"{f(result['d_safety']['sd'], '.3f')} m; joints that differ: "
        + (", ".join(result["effort"]["joints_differ"]) or "none"),
    ]
    if "truth" in result:
        lines.append(
            f"truth: largest per-subject lag error {f(result['truth']['lag_error_pp_max'])} pp"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = load_config(args.params)
        result = run(args.clean, args.out, cfg, args.raw)
    except (AnalysisConfigError, FileNotFoundError, ValueError) as exc:
        print(f"analyze: {exc}", file=sys.stderr)
        return 2
    for line in summary_lines(result):
        print(f"analyze: {line}")
    print(f"analyze: wrote {Path(args.out) / 'analysis.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
