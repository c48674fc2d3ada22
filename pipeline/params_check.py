"""``pipeline params``: which stage reads which leaf of ``params.yaml``, and ``--check``.

The information comes from the loader itself: every stage's configs are built from the file with
:class:`pipeline.config.Params`, which records each leaf it hands to a config object. A leaf that
no stage was handed does nothing; a leaf a stage reads must be declared in that stage's
``params:`` of ``dvc.yaml`` (otherwise DVC would not rerun the stage when it changes), and a
declared key that the stage does not read would rerun it for nothing.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from pipeline.config import ConfigError, Params, get_dotted, load_params


def dvc_params(dvc_path: Path | str) -> dict[str, list[str]]:
    """The ``params:`` keys each stage of ``dvc.yaml`` declares, per CLI stage name, as DVC
    resolves them (``foreach`` stages such as ``record@synthetic`` count for ``record``)."""
    from dvc.repo import Repo

    out: dict[str, list[str]] = {}
    with Repo(str(Path(dvc_path).resolve().parent)) as repo:
        for stage in repo.index.stages:
            name = stage.name.split("@")[0]
            keys = out.setdefault(name, [])
            for dep in stage.deps:
                if type(dep).__name__ == "ParamsDependency":
                    keys.extend(dep.params or [])
    return out


def templated_keys(dvc_path: Path | str, data: Mapping[str, Any]) -> set[str]:
    """Params keys that ``dvc.yaml`` interpolates (``${source.raw}``): read by the graph."""
    text = Path(dvc_path).read_text()
    found = set()
    for key in re.findall(r"\$\{\s*([A-Za-z_][\w.]*)\s*\}", text):
        try:
            get_dotted(data, key)
        except KeyError:
            continue  # a foreach variable (item, key)
        found.add(key)
    return found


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
    declared = None
    if not Path(dvc_path).is_file():
        problems.append(f"{dvc_path}: not found; cannot check the declared params")
    else:
        try:
            declared = dvc_params(dvc_path)
        except Exception as exc:  # DVC's own errors (not a repository, a bad dvc.yaml)
            problems.append(f"{dvc_path}: DVC cannot read the pipeline: {exc}")
    if declared is not None:
        for key in templated_keys(dvc_path, params.data):
            for leaf in params.leaves():
                if _covered(leaf, [key]):
                    params.reads.setdefault(leaf, set()).add("dvc.yaml")
    lines = []
    for leaf in params.leaves():
        readers = sorted(params.reads.get(leaf, ()))
        value = get_dotted(params.data, leaf)
        lines.append(f"{leaf} = {value!r}  <- {', '.join(readers) or 'NO STAGE'}")
        if not readers:
            problems.append(f"{params.path}: {leaf}: read by no stage")
        for stage in readers if declared is not None else ():
            if stage != "dvc.yaml" and not _covered(leaf, declared.get(stage, [])):
                problems.append(f"dvc.yaml: stage {stage} reads {leaf} but does not declare it")
    for stage, keys in (declared or {}).items():
        read = {leaf for leaf, who in params.reads.items() if stage in who}
        for key in keys:
            if not any(leaf == key or leaf.startswith(key + ".") for leaf in read):
                problems.append(f"dvc.yaml: stage {stage} declares {key} but reads none of it")
    return lines, problems
