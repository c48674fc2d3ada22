"""Stage ``dmp``: the DMP + ECVD detractor-field scene of Kroemer et al. as a Rerun recording.

A reach imitated in the supervisory task frame, rolled out with and without the hand detractor
field of a cluttering box (:func:`views.dmp.log_dmp_demo`); the clearances go to the metrics.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from artifacts import write_json


@dataclass(frozen=True)
class DmpDemoConfig:
    """``seed``: the scene's goal jitter and the side of the cluttering box."""

    seed: int


HELP = "DMP + ECVD detractor-field demonstration scene (Rerun)"
PARAMS = {"cfg": ("dmp", DmpDemoConfig)}
OVERRIDES = {"cfg": {"seed": "seed"}}
USES_EXECUTOR = False


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("out/rerun/dmp.rrd"))
    p.add_argument("--metrics", type=Path, default=None, help="write clearances as JSON here")
    p.add_argument("--seed", type=int, default=None)


def main(
    args: argparse.Namespace, map_fn: Callable[[Callable, Sequence], list], cfg: DmpDemoConfig
) -> int:
    from views.dmp import log_dmp_demo

    summary = log_dmp_demo(args.out, cfg.seed)
    if args.metrics:
        write_json(args.metrics, summary)
    print(f"dmp: DMP reach with and without the ECVD detractor field in {args.out}")
    for k, v in summary.items():
        print(f"  {k}: {v:.4f}")
    return 0
