"""The ``pipeline`` command: one subcommand per stage, plus ``check`` and ``reproduce``.

The CLI only wires: it reads ``params.yaml``, builds the typed configs and the executor, calls the
stage functions and prints where the outputs went. Bad input ends with one clear line per
problem and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from pipeline.config import ConfigError, load_params, section
from pipeline.executors import make_executor

OUTPUTS = {
    "raw recordings": "data/raw/*.mcap",
    "record view": "out/rerun/record.rrd",
    "clean trials": "data/clean/trials.parquet, data/clean/samples.parquet",
    "preprocess quality": "out/metrics/preprocess.json, out/rerun/preprocess.rrd",
    "DMP + ECVD scene": "out/rerun/dmp.rrd",
    "trained models": "out/models/ (selection.json, *.npz), out/metrics/train.json",
    "train view": "out/rerun/train.rrd",
    "analysis": "out/report/analysis.json",
    "report": "out/report/report.html (and report.md)",
    "robot trials": "out/trials/cds.parquet, out/metrics/validate_cds.json",
    "robot view": "out/rerun/validate_cds.rrd",
}


def _executor(args: argparse.Namespace):
    return make_executor(args.executor, args.workers, getattr(args, "scheduler", None))


def _add_executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--executor",
        choices=["serial", "local", "dask"],
        default="local",
        help="where per-trial work runs (default: local processes)",
    )
    p.add_argument("--workers", type=int, default=None, help="number of workers (default: cores)")
    p.add_argument(
        "--scheduler", default=None, help="Dask scheduler address (with --executor dask)"
    )


def cmd_record(args: argparse.Namespace) -> int:
    from sim.human import CohortConfig
    from stages.ingest import read_recording
    from stages.record import record_cohort
    from stages.record_view import write_record_view

    params = load_params(args.params)
    raw = dict(section(params, "record", args.params))
    for key, value in (
        ("n_subjects", args.subjects),
        ("n_trials", args.trials),
        ("seed", args.seed),
    ):
        if value is not None:
            raw[key] = value
    try:
        cohort = CohortConfig.from_dict(raw)
    except ValueError as exc:
        raise ConfigError(f"{args.params}: {exc}") from None
    ex = _executor(args)
    paths = record_cohort(cohort, args.out, lambda f, xs: ex.map(f, xs, desc="record"))
    print(f"record: wrote {len(paths)} recordings to {args.out}/")
    if args.rerun:
        view = write_record_view(read_recording(paths[0]), args.rerun)
        print(f"record: raw streams of {paths[0].name} in {view}")
    return 0


def cmd_preprocess(args: argparse.Namespace) -> int:
    from stages.preprocess import run

    params = load_params(args.params)
    cfg = section(params, "preprocess", args.params)
    if not args.raw.is_dir():
        raise ConfigError(f"{args.raw}: no such folder of recordings")
    ex = _executor(args)
    try:
        m = run(
            args.raw,
            args.out,
            args.metrics,
            args.rerun,
            cfg,
            lambda f, xs: ex.map(f, xs, desc="preprocess"),
        )
    except ValueError as exc:
        raise ConfigError(f"{args.params}: preprocess: {exc}") from None
    print(f"preprocess: kept {m['n_kept']} of {m['n_trials']} trials -> {args.out}/")
    for key in (
        "clock_offset_error_ms",
        "spike_recall",
        "spike_false_positive_rate",
        "hand_rmse_ratio",
        "onset_error_ms",
        "grasp_error_ms",
    ):
        if m.get(key) is not None:
            print(f"  {key}: {m[key]:.4g}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from stages.train import TrainConfig, TrainConfigError, run

    params = load_params(args.params)
    try:
        cfg = TrainConfig.from_dict(section(params, "train", args.params))
    except TrainConfigError as exc:
        raise ConfigError(f"{args.params}: {exc}") from None
    ex = _executor(args)
    try:
        m = run(
            args.clean,
            args.models,
            args.metrics,
            args.rerun,
            cfg,
            lambda f, xs: ex.map(f, xs, desc="train"),
        )
    except FileNotFoundError as exc:
        raise ConfigError(str(exc)) from None
    lag = m["cds"]["lag"]
    print(
        f"train: models in {args.models}/; held-out CDS rollouts reach all attractors: "
        f"{m['cds']['held_out_rollouts']['all_reached']}; gaze-arm lag "
        f"{lag['rollout_held_out_conv_pct']:.1f} % (human {lag['human_conv_pct']:.1f} %)"
    )
    return 0


def cmd_validate(argv: Sequence[str]) -> int:
    """``pipeline validate [stage args] [--executor serial|local|dask --workers N]``."""
    from stages.validate import main as validate_main

    p = argparse.ArgumentParser(add_help=False)
    _add_executor_args(p)
    ex_args, rest = p.parse_known_args(list(argv))
    ex = _executor(ex_args)
    return validate_main(rest, map_fn=lambda f, xs: ex.map(f, xs, desc="validate"))


def cmd_check(args: argparse.Namespace) -> int:
    from stages.ingest import RecordingError, list_recordings, read_recording

    files = list_recordings(args.paths)
    if not files:
        print("check: no recordings given", file=sys.stderr)
        return 1
    bad = 0
    for path in files:
        try:
            rec = read_recording(path)
        except RecordingError as exc:
            bad += 1
            print(str(exc))
            continue
        if rec.partial:
            bad += 1
            for note in rec.notes:
                if note.startswith("truncated"):
                    print(f"{path}: -: truncated: {note} (partial trial)")
        elif args.verbose:
            print(
                f"{path}: ok ({rec.n_messages} messages{'; ' if rec.notes else ''}"
                f"{'; '.join(rec.notes)})"
            )
    print(f"check: {len(files) - bad} of {len(files)} recordings ok", file=sys.stderr)
    return 1 if bad else 0


def cmd_dmp(args: argparse.Namespace) -> int:
    from stages.dmp_demo import log_dmp_demo

    params = load_params(args.params)
    seed = args.seed if args.seed is not None else int(section(params, "dmp", args.params)["seed"])
    summary = log_dmp_demo(args.out, seed)
    if args.metrics:
        from stages.atomic import write_json

        write_json(args.metrics, summary)
    print(f"dmp: DMP reach with and without the ECVD detractor field in {args.out}")
    for k, v in summary.items():
        print(f"  {k}: {v:.4f}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    env = dict(os.environ)
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    env.setdefault("DVC_NO_ANALYTICS", "1")
    env.setdefault("RERUN_ANALYTICS", "0")
    dvc = shutil.which("dvc", path=env["PATH"]) or "dvc"
    cmd = [dvc, "repro", *args.targets]
    if args.force:
        cmd.append("--force")
    print("reproduce: " + " ".join(cmd), flush=True)
    rc = subprocess.call(cmd, env=env)
    if rc != 0:
        print(f"reproduce: dvc repro failed with exit code {rc}", file=sys.stderr)
        return rc
    print("\nreproduce: done. Outputs:")
    for what, where in OUTPUTS.items():
        print(f"  {what:<22} {where}")
    print("Open a .rrd file with `.venv/bin/rerun out/rerun/<stage>.rrd`.")
    return 0


FORWARDED = {
    "analyze": ("stages.analyze", "eye-arm lag, two-way ANOVA, joint effort, safety distance"),
    "report": ("stages.report", "the statistical report (HTML + Markdown)"),
}
"""Stages whose entry point parses its own arguments: ``pipeline NAME ARGS`` runs
``stages.NAME.main(ARGS)`` (``pipeline NAME --help`` lists them)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pipeline",
        description="Learning robot reach-and-grasp from human demonstration.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("record", help="generate a synthetic cohort as MCAP recordings")
    p.add_argument("--out", type=Path, default=Path("data/raw"), help="output folder")
    p.add_argument("--subjects", type=int, default=None, help="number of subjects")
    p.add_argument("--trials", type=int, default=None, help="trials per subject and condition")
    p.add_argument("--seed", type=int, default=None, help="cohort seed")
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    p.add_argument("--rerun", type=Path, default=None, help="write a .rrd view of the first trial")
    _add_executor_args(p)
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("preprocess", help="clean, synchronise, segment and resample trials")
    p.add_argument("--raw", type=Path, default=Path("data/raw"), help="folder of recordings")
    p.add_argument("--out", type=Path, default=Path("data/clean"), help="clean tables folder")
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/preprocess.json"))
    p.add_argument("--rerun", type=Path, default=None, help="write raw-vs-clean .rrd here")
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    _add_executor_args(p)
    p.set_defaults(func=cmd_preprocess)

    p = sub.add_parser("train", help="fit SEDS, the CDS, the rest-posture model; model selection")
    p.add_argument("--clean", type=Path, default=Path("data/clean"), help="clean tables folder")
    p.add_argument("--models", type=Path, default=Path("out/models"), help="model files folder")
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/train.json"))
    p.add_argument("--rerun", type=Path, default=None, help="write the models' .rrd view here")
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    _add_executor_args(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("check", help="validate recordings against the format")
    p.add_argument("paths", nargs="+", type=Path, help="MCAP files or folders of them")
    p.add_argument("-v", "--verbose", action="store_true", help="also list the good files")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("dmp", help="DMP + ECVD detractor-field demonstration scene (Rerun)")
    p.add_argument("--out", type=Path, default=Path("out/rerun/dmp.rrd"))
    p.add_argument("--metrics", type=Path, default=None, help="write clearances as JSON here")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    p.set_defaults(func=cmd_dmp)

    for name, (_, help_text) in FORWARDED.items():
        sub.add_parser(name, help=help_text, add_help=False)
    sub.add_parser(
        "validate", help="PyBullet trials of the CDS on the simulated iCub", add_help=False
    )

    p = sub.add_parser("reproduce", help="run the whole pipeline (dvc repro)")
    p.add_argument("targets", nargs="*", help="stages to reproduce (default: all)")
    p.add_argument("--force", action="store_true", help="rerun stages even if unchanged")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "validate":
        try:
            return int(cmd_validate(argv[1:]) or 0)
        except ConfigError as exc:
            print(f"pipeline: {exc}", file=sys.stderr)
            return 2
    if argv and argv[0] in FORWARDED:
        import importlib

        module = importlib.import_module(FORWARDED[argv[0]][0])
        try:
            return int(module.main(argv[1:]) or 0)
        except ConfigError as exc:
            print(f"pipeline: {exc}", file=sys.stderr)
            return 2
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"pipeline: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pipeline: interrupted", file=sys.stderr)
        return 130
