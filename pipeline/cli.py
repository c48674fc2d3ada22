"""The ``pipeline`` command: one subcommand per stage, plus ``check``, ``params`` and ``reproduce``.

The CLI only wires. Every stage is entered the same way (see :mod:`stages`): its parser gets the
stage's own arguments plus ``--params`` (and the executor options when it maps over items), the
configs it declares are loaded from ``params.yaml`` by :mod:`pipeline.config`, and its ``main``
runs with them and a ``map_fn``. Bad input ends with one clear line and exit code 2, never a
traceback.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from pipeline.config import DEFAULT_PARAMS, ConfigError, Params, load_params
from pipeline.executors import ItemsFailed, make_executor, stage_map

STAGES: tuple[str, ...] = (
    "record",
    "preprocess",
    "analyze",
    "report",
    "train",
    "validate",
    "train_dmp",
    "validate_dmp",
)
"""The stage modules (``stages.<name>``), in pipeline order; ``dvc.yaml`` has a stage of each."""

OUTPUTS = {
    "raw recordings": "data/raw/*.mcap",
    "record view": "out/rerun/record.rrd",
    "clean trials": "data/clean/trials.parquet, data/clean/samples.parquet",
    "preprocess quality": "out/metrics/preprocess.json, out/rerun/preprocess.rrd",
    "trained models": "out/models/ (selection.json, *.npz), out/metrics/train.json",
    "train view": "out/rerun/train.rrd",
    "analysis": "out/report/analysis.json, out/report/d_safety.json",
    "report": "out/report/report.html (and report.md)",
    "robot trials": "out/trials/cds.parquet, out/metrics/validate_cds.json",
    "robot view": "out/rerun/validate_cds.rrd",
    "grasping DMPs": "out/models/dmp_standard.npz, out/models/dmp_ecvd.npz",
    "grasping in clutter": "out/trials/dmp.parquet, out/metrics/validate_dmp.json",
    "clutter view": "out/rerun/validate_dmp.rrd",
}


def stage_module(name: str) -> ModuleType:
    return importlib.import_module(f"stages.{name}")


def stage_configs(
    name: str, params: Params, args: argparse.Namespace | None = None
) -> dict[str, Any]:
    """The configs stage ``name`` declares, from ``params`` (with its command-line overrides)."""
    mod = stage_module(name)
    overrides = getattr(mod, "OVERRIDES", {})
    out = {}
    for arg, (key, cls) in mod.PARAMS.items():
        flags = overrides.get(arg, {})
        given = {k: getattr(args, opt, None) for k, opt in flags.items()} if args else {}
        out[arg] = params.section(key, cls, stage=name, overrides=given)
    return out


def _serial_map(f: Callable, xs: Sequence, **_: Any) -> list:
    return [f(x) for x in xs]


def _map_fn(args: argparse.Namespace, desc: str) -> Callable[..., list]:
    """``map_fn(fn, items, *, keys=None, on_failure=None)`` of the stage: in process for a
    stage without executor options, else :func:`pipeline.executors.stage_map` (failures become
    the stage's rows through ``on_failure``, or raise after every item ran)."""
    if getattr(args, "executor", None) is None:
        return _serial_map
    return stage_map(make_executor(args.executor, args.workers, args.scheduler), desc)


def run_stage(name: str, args: argparse.Namespace) -> int:
    """Load the stage's configs, build its ``map_fn`` and run its ``main``."""
    configs = stage_configs(name, load_params(args.params), args)
    return int(stage_module(name).main(args, _map_fn(args, name), **configs) or 0)


def _add_executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--executor",
        choices=["serial", "local", "dask"],
        default="local",
        help="where per-item work runs (default: local processes)",
    )
    p.add_argument("--workers", type=int, default=None, help="number of workers (default: cores)")
    p.add_argument(
        "--scheduler", default=None, help="Dask scheduler address (with --executor dask)"
    )


def cmd_check(args: argparse.Namespace) -> int:
    from recording.check import check_recordings

    report = check_recordings(args.paths, args.verbose)
    if report.n_files == 0:
        print("check: no recordings given", file=sys.stderr)
        return 1
    for line in report.lines:
        print(line)
    print(
        f"check: {report.n_files - report.n_bad} of {report.n_files} recordings ok", file=sys.stderr
    )
    return 0 if report.ok else 1


def cmd_params(args: argparse.Namespace) -> int:
    from pipeline.params_check import check_params

    lines, problems = check_params(args.params, args.dvc, STAGES, stage_configs)
    for line in lines:
        print(line)
    for p in problems:
        print(f"params: {p}", file=sys.stderr)
    if args.check:
        print(f"params: {len(problems)} problem(s)", file=sys.stderr)
        return 1 if problems else 0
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pipeline", description="Learning robot reach-and-grasp from human demonstration."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in STAGES:
        mod = stage_module(name)
        p = sub.add_parser(name, help=mod.HELP, description=(mod.__doc__ or "").split("\n\n")[0])
        mod.add_arguments(p)
        p.add_argument("--params", type=Path, default=DEFAULT_PARAMS, help="params file")
        if mod.USES_EXECUTOR:
            _add_executor_args(p)
        p.set_defaults(func=functools.partial(run_stage, name))

    p = sub.add_parser("check", help="validate recordings against the format")
    p.add_argument("paths", nargs="+", type=Path, help="MCAP files or folders of them")
    p.add_argument("-v", "--verbose", action="store_true", help="also list the good files")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("params", help="every params.yaml leaf and the stages that read it")
    p.add_argument("--params", type=Path, default=DEFAULT_PARAMS, help="params file")
    p.add_argument("--dvc", type=Path, default=Path("dvc.yaml"), help="the pipeline graph")
    p.add_argument(
        "--check",
        action="store_true",
        help="exit 1 if a leaf is read by no stage or a stage reads a key dvc.yaml does not "
        "declare for it",
    )
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("reproduce", help="run the whole pipeline (dvc repro)")
    p.add_argument("targets", nargs="*", help="stages to reproduce (default: all)")
    p.add_argument("--force", action="store_true", help="rerun stages even if unchanged")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from stages import StageError

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    args = build_parser().parse_args(None if argv is None else list(argv))
    try:
        return int(args.func(args) or 0)
    except (ConfigError, StageError, FileNotFoundError) as exc:
        print(f"pipeline {args.command}: {exc}", file=sys.stderr)
        return 2
    except ItemsFailed as exc:
        print(f"pipeline {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pipeline: interrupted", file=sys.stderr)
        return 130
