"""One thin module per pipeline stage (the DVC stages of ``dvc.yaml``).

Every stage module has the same shape, so that the CLI enters each one the same way:

* ``HELP``: one line for ``pipeline --help``;
* ``PARAMS``: ``{argument: (params key, config dataclass)}``, the sections of ``params.yaml`` it
  reads (the CLI loads them with :mod:`pipeline.config` and ``dvc.yaml`` declares them);
* ``OVERRIDES`` (optional): ``{argument: {config key: command-line option}}``;
* ``USES_EXECUTOR``: whether per-item work runs through a ``map_fn``;
* ``add_arguments(parser)``: its paths, matching the ``deps`` and ``outs`` of ``dvc.yaml``;
* ``main(args, map_fn, **configs) -> int``: reads, calls library code, writes its outputs
  through :mod:`artifacts`, prints a summary.

A stage raises :class:`StageError` for inputs it cannot use (a missing file, too few trials);
the CLI prints the message and exits with 2.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

#: the path options that several stages share: name -> (default, help); the default layout of
#: ``dvc.yaml``'s deps and outs
PATHS: dict[str, tuple[Path | None, str]] = {
    "raw": (Path("data/raw"), "folder of recordings"),
    "clean": (Path("data/clean"), "clean tables folder"),
    "models": (Path("out/models"), "model files folder"),
    "trials": (Path("out/trials"), "robot trials folder"),
    "plots": (None, "folder of the plot tables"),
    "timing": (Path("out/timing"), "folder of the wall-clock timings"),
}


def add_paths(p: argparse.ArgumentParser, *names: str) -> None:
    """Add the shared path options ``names`` of :data:`PATHS` (``--clean``, ``--models``, ...)."""
    for name in names:
        default, help_ = PATHS[name]
        p.add_argument(f"--{name}", type=Path, default=default, help=help_)


def add_trial_outputs(p: argparse.ArgumentParser, metrics: str) -> None:
    """The outputs of a robot-trials stage: ``--out`` (the trials tables' folder), ``--metrics``
    (its DVC metrics, default ``metrics``) and ``--rerun`` (its recording; none by default)."""
    p.add_argument("--out", type=Path, default=PATHS["trials"][0], help="trials table folder")
    p.add_argument("--metrics", type=Path, default=Path(metrics), help="DVC metrics JSON")
    p.add_argument("--rerun", type=Path, default=None, help="Rerun recording (.rrd) to write")


@dataclass(frozen=True)
class SideOutputs:
    """What a stage writes beside its main outputs: its DVC ``metrics`` JSON, its Rerun
    recording (``rerun``; None: none), the folder of its plot tables (``plots``; None: none) and
    that of its wall-clock timings (``timing``; None: ``timing/`` beside the main outputs,
    :meth:`timing_dir`)."""

    metrics: Path | str
    rerun: Path | str | None = None
    plots: Path | str | None = None
    timing: Path | str | None = None

    @classmethod
    def of(cls, args: argparse.Namespace) -> SideOutputs:
        """The side outputs named on a stage's command line (None where it has no such option)."""
        return cls(*(getattr(args, k, None) for k in ("metrics", "rerun", "plots", "timing")))

    def timing_dir(self, beside: Path | str) -> Path:
        """The folder of the wall-clock timings: ``timing``, else ``<beside>/timing``."""
        return Path(beside) / "timing" if self.timing is None else Path(self.timing)


class StageError(Exception):
    """Inputs a stage cannot use; the message says what and what to run first."""
