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
from pipeline.executors import (
    CheckpointStore,
    FaultPolicy,
    ItemsFailed,
    digest,
    fingerprint,
    make_executor,
    stage_map,
)

WORKERS_ENV = "PIPELINE_WORKERS"
"""Environment variable with the default ``--workers`` (e.g. for ``dvc repro``, whose commands
are fixed in ``dvc.yaml``)."""
CHECKPOINTS = Path(".cache/pipeline")
"""Finished items of an interrupted stage, per stage (a private cache, never a DVC output)."""
SOURCES = ("pipeline", "stages", "analysis", "models", "sim", "recording", "preprocessing",
           "learning", "artifacts", "views")  # fmt: skip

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
    "clean trials": "data/clean/{trials,samples,margins}.parquet",
    "preprocess quality": "out/metrics/preprocess.json, out/rerun/preprocess.rrd",
    "trained models": "out/models/ (selection.json, *.npz), out/metrics/train.json",
    "train view": "out/rerun/train.rrd",
    "analysis": "out/report/analysis.json, out/report/d_safety.json, out/report/human_lag.json",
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


def _serial_map(fn: Callable, items: Sequence, **_: Any) -> list:
    return [fn(x) for x in items]


def _checkpoint(name: str, args: argparse.Namespace, configs: dict[str, Any]) -> CheckpointStore:
    """The stage's store of finished items. Its salt covers what item digests cannot see: the
    configs, the files the stage reads (``INPUTS`` of the stage module) and the source code."""
    mod = stage_module(name)
    inputs = [getattr(args, a) for a in getattr(mod, "INPUTS", ()) if getattr(args, a, None)]
    here = Path(__file__).resolve().parents[1]
    code = [here / pkg for pkg in SOURCES if (here / pkg).is_dir()]
    salt = digest((configs, fingerprint(inputs), fingerprint(code)))
    return CheckpointStore(args.checkpoint or CHECKPOINTS / name, salt=salt)


def run_stage(name: str, args: argparse.Namespace) -> int:
    """Load the stage's configs, build its ``map_fn`` and run its ``main``.

    Mapping stages run on the chosen executor with the wall-clock limit and retries of the
    command line; finished items go to a checkpoint, so an interrupted run resumes where it
    stopped, and the checkpoint is removed once the stage has written its outputs."""
    mod = stage_module(name)
    configs = stage_configs(name, load_params(args.params), args)
    if not mod.USES_EXECUTOR:
        return int(mod.main(args, _serial_map, **configs) or 0)
    store = _checkpoint(name, args, configs) if getattr(mod, "INPUTS", None) else None
    if store is not None and args.fresh:
        store.clear()
    policy = FaultPolicy(timeout_s=args.timeout, retries=args.retries)
    with make_executor(args.executor, args.workers, args.scheduler) as ex:
        rc = int(
            mod.main(args, stage_map(ex, name, policy=policy, checkpoint=store), **configs) or 0
        )
    if store is not None and rc == 0:
        store.clear()
    return rc


def _add_executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--executor",
        choices=["serial", "local", "dask"],
        default="local",
        help="where per-item work runs (default: local processes)",
    )
    env = os.environ.get(WORKERS_ENV)
    p.add_argument(
        "--workers",
        type=int,
        default=env or None,  # argparse converts (and rejects) a string default with `type`
        help=f"number of workers (default: ${WORKERS_ENV}, else the cores)",
    )
    p.add_argument(
        "--scheduler", default=None, help="Dask scheduler address (with --executor dask)"
    )
    p.add_argument(
        "--timeout", type=float, default=None, help="wall-clock limit per item, s (default: none)"
    )
    p.add_argument(
        "--retries", type=int, default=1, help="retries of an item whose worker died (default 1)"
    )
    p.add_argument(
        "--checkpoint", type=Path, default=None,
        help=f"folder of finished items, for resuming (default: {CHECKPOINTS}/<stage>)",
    )  # fmt: skip
    p.add_argument("--fresh", action="store_true", help="ignore finished items of an earlier run")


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


def cmd_import(args: argparse.Namespace) -> int:
    from recording.csv_import import cmd_import as run_import

    return run_import(args)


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


def cmd_status(args: argparse.Namespace) -> int:
    from pipeline.status import status_lines

    lines, rc = status_lines()
    for line in lines:
        print(line)
    return rc


def cmd_inspect(args: argparse.Namespace) -> int:
    from pipeline.status import has_display, open_command, recording_for

    path = recording_for(args.target, args.raw, args.out)
    cmd = open_command(path)
    if args.print or not has_display():
        print(" ".join(cmd))
        return 0
    return subprocess.call(cmd)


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


COMMANDS = ("check", "import", "params", "status", "inspect", "reproduce")
"""The subcommands that are not stages."""


def build_parser(stages: Sequence[str] = STAGES) -> argparse.ArgumentParser:
    """The CLI with the subcommands of ``stages`` and every other command. A stage module
    imports its whole stack, so ``main`` builds only the stage it runs."""
    parser = argparse.ArgumentParser(
        prog="pipeline", description="Learning robot reach-and-grasp from human demonstration."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in stages:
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

    p = sub.add_parser("import", help="convert CSV recordings (one folder per trial) to MCAP")
    p.add_argument("src", nargs="+", type=Path, help="trial folders, or folders of them")
    p.add_argument("--out", type=Path, required=True, help="output folder (e.g. source.raw)")
    p.set_defaults(func=cmd_import)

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

    p = sub.add_parser("status", help="what is stale in the pipeline, and why (dvc status)")
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("inspect", help="open a stage's or a trial's Rerun recording")
    p.add_argument("target", help="a stage (train, validate, ...) or a trial id (S01_T03_free)")
    p.add_argument("--raw", type=Path, default=Path("data/raw"), help="folder of recordings")
    p.add_argument("--out", type=Path, default=Path("out/rerun/inspect"), help="trial views")
    p.add_argument("--print", action="store_true", help="print the viewer command only")
    p.set_defaults(func=cmd_inspect)

    p = sub.add_parser("reproduce", help="run the whole pipeline (dvc repro)")
    p.add_argument("targets", nargs="*", help="stages to reproduce (default: all)")
    p.add_argument("--force", action="store_true", help="rerun stages even if unchanged")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from stages import StageError

    os.environ.setdefault("RERUN_ANALYTICS", "0")
    argv = sys.argv[1:] if argv is None else list(argv)
    first = argv[0] if argv else None
    stages = (first,) if first in STAGES else () if first in COMMANDS else STAGES
    args = build_parser(stages).parse_args(argv)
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
