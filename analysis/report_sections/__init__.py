"""The sections of the report, one module each, assembled by :func:`build_report`.

Every builder takes plain data (from :class:`analysis.report_inputs.ReportInputs`) and returns
an :class:`analysis.report.Section` of plain blocks; an absent input becomes a note in its
section that names the file and the stage that writes it. Order of the page: provenance (when
synthetic), cohort and data quality, the human analysis of the paper, the mixed model and
bootstrap, the learned models, the robot trials, the benchmarks, the inputs read.
"""

from __future__ import annotations

from dataclasses import dataclass

from analysis.report import Section, Text, table
from analysis.report_inputs import ReportInputs
from analysis.report_sections.banner import banner, provenance_section
from analysis.report_sections.bench import bench_section
from analysis.report_sections.cohort import cohort_section
from analysis.report_sections.human import human_section
from analysis.report_sections.human_stats import human_stats_section
from analysis.report_sections.models import models_section
from analysis.report_sections.robot import robot_section
from artifacts.checks import check_fields


@dataclass(frozen=True)
class ReportConfig:
    """``params.yaml`` ``report:``. ``profile_points``: samples of the s grid of the Fig. 2
    profiles; ``field_grid_points``: grid points per axis of the learned-field streamlines;
    ``rollout_demos``: demonstrations per group (held out, training) whose CDS rollout is
    drawn; ``rollout_duration_factor``: rollouts run this many times the demo's duration;
    ``success_ci_level``: level of the Wilson intervals of the robot success rates;
    ``max_listed_failures``: failed robot trials listed per experiment."""

    profile_points: int
    field_grid_points: int
    rollout_demos: int
    rollout_duration_factor: float
    success_ci_level: float
    max_listed_failures: int

    def __post_init__(self) -> None:
        checks = (
            (11 <= self.profile_points <= 2001, "profile_points", "must be in [11, 2001]"),
            (5 <= self.field_grid_points <= 200, "field_grid_points", "must be in [5, 200]"),
            (0 <= self.rollout_demos <= 50, "rollout_demos", "must be in [0, 50]"),
            (
                0.1 <= self.rollout_duration_factor <= 100,
                "rollout_duration_factor",
                "must be in [0.1, 100]",
            ),
            (0.5 <= self.success_ci_level < 1, "success_ci_level", "must be in [0.5, 1)"),
            (self.max_listed_failures >= 0, "max_listed_failures", "must be >= 0"),
        )
        check_fields(self, checks)


def inputs_section(inp: ReportInputs) -> Section:
    """Every input file: read, missing (and which stage writes it) or unreadable (why)."""
    rows = []
    for label, (path, stage) in inp.paths.files().items():
        status = "read" if path.is_file() else f"missing (stage {stage})"
        rows.append([label, str(path), inp.problems.get(str(path), status)])
    for exp in inp.experiments.values():
        rows.append([f"robot trials: {exp.name}", str(exp.path), "read"])
    bench = inp.paths.bench
    rows.append(
        [
            "benchmarks",
            str(bench) if bench else "–",
            "not requested" if bench is None else f"{len(inp.bench or {})} file(s)",
        ]
    )
    for path, why in inp.problems.items():
        if not any(r[1] == path for r in rows):
            rows.append(["", path, why])
    return Section(
        "inputs",
        "Inputs of this report",
        (
            Text("The files this page was built from; a missing one leaves a note in its section."),
            table(["input", "path", "status"], rows, left=3),
        ),
    )


def build_report(inp: ReportInputs, cfg: ReportConfig) -> tuple[list[Text], list[Section]]:
    """(banner lines, sections in page order)."""
    files = inp.paths.files()
    sections = [
        provenance_section(inp.analysis, inp.cohort),
        cohort_section(inp.trials, inp.preprocess, files["trials"][0], files["preprocess"][0]),
        human_section(
            inp.analysis, inp.samples, inp.lags, cfg.profile_points, files["analysis"][0]
        ),
        human_stats_section(inp.analysis, inp.lags, files["analysis"][0]),
        models_section(inp, cfg.field_grid_points, cfg.rollout_demos, cfg.rollout_duration_factor),
        robot_section(
            inp.experiments, inp.paths.trials, cfg.success_ci_level, cfg.max_listed_failures
        ),
        bench_section(inp.bench),
        inputs_section(inp),
    ]
    return banner(inp.analysis, inp.cohort), [s for s in sections if s is not None]
