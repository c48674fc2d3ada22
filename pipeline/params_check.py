"""``pipeline params``: which stage reads which leaf of ``params.yaml``, and ``--check``.

The information comes from the loader itself: every stage's configs are built from the file with
:class:`pipeline.config.Params`, which records each leaf it hands to a config object. A leaf that
no stage was handed does nothing; a leaf a stage reads must be declared in that stage's
``params:`` of ``dvc.yaml`` (otherwise DVC would not rerun the stage when it changes), and a
declared key that the stage does not read would rerun it for nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from pipeline.config import ConfigError, Params, get_dotted, load_params


def dvc_params(dvc_path: Path | str) -> dict[str, list[str]]:
    """The ``params:`` keys each stage of ``dvc.yaml`` declares (of the default params file)."""
    data = yaml.safe_load(Path(dvc_path).read_text()) or {}
    out: dict[str, list[str]] = {}
    for name, stage in (data.get("stages") or {}).items():
        keys: list[str] = []
        for entry in stage.get("params") or []:
            if isinstance(entry, str):
                keys.append(entry)
            elif isinstance(entry, Mapping):  # {file: [keys]}
                for file_keys in entry.values():
                    keys.extend(file_keys or [])
        out[name] = keys
    return out


def _covered(leaf: str, declared: Iterable[str]) -> bool:
    return any(leaf == k or leaf.startswith(k + ".") for k in declared)


def check_params(
    params_path: Path | str,
    dvc_path: Path | str,
    stages: Iterable[str],
    stage_configs: Callable[[str, Params], Any],
) -> tuple[list[str], list[str]]:
    """(one line per leaf with the stages that read it, the problems found)."""
    params = load_params(params_path)
    problems: list[str] = []
    for name in stages:
        try:
            stage_configs(name, params)
        except ConfigError as exc:
            problems.append(f"stage {name}: {exc}")
    declared = dvc_params(dvc_path) if Path(dvc_path).is_file() else None
    if declared is None:
        problems.append(f"{dvc_path}: not found; cannot check the declared params")
    lines = []
    for leaf in params.leaves():
        readers = sorted(params.reads.get(leaf, ()))
        value = get_dotted(params.data, leaf)
        lines.append(f"{leaf} = {value!r}  <- {', '.join(readers) or 'NO STAGE'}")
        if not readers:
            problems.append(f"{params.path}: {leaf}: read by no stage")
        for stage in readers if declared is not None else ():
            if not _covered(leaf, declared.get(stage, [])):
                problems.append(f"dvc.yaml: stage {stage} reads {leaf} but does not declare it")
    for stage, keys in (declared or {}).items():
        read = {leaf for leaf, who in params.reads.items() if stage in who}
        for key in keys:
            if not any(leaf == key or leaf.startswith(key + ".") for leaf in read):
                problems.append(f"dvc.yaml: stage {stage} declares {key} but reads none of it")
    return lines, problems
