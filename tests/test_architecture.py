"""The layout is the architecture: imports point down the layer list, stages stay thin.

The layers, top to bottom, as the README's Layout section gives them. A module may import its
own package and any package below it, never one above; ``models`` imports nothing of the project.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = (
    "pipeline",
    "stages",
    "views",
    "learning",
    "preprocessing",
    "analysis",
    "sim",
    "models",
    "recording",
    "artifacts",
)
LEVEL = {name: i for i, name in enumerate(LAYERS)}


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def _project_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names & set(LAYERS)


@pytest.mark.parametrize("package", LAYERS)
def test_imports_point_down_the_layers(package):
    wrong = {
        str(p.relative_to(ROOT)): sorted(
            n for n in _project_imports(p) if LEVEL[n] < LEVEL[package]
        )
        for p in _modules(package)
    }
    wrong = {k: v for k, v in wrong.items() if v}
    assert not wrong, f"{package} imports a layer above it: {wrong}"


def test_models_is_a_standalone_library():
    for p in _modules("models"):
        assert _project_imports(p) <= {"models"}, p


def test_stage_modules_are_thin():
    for p in sorted((ROOT / "stages").glob("*.py")):
        n = len(p.read_text().splitlines())
        assert n <= 350, f"{p.name} has {n} lines"


def test_no_function_longer_than_100_lines():
    long = []
    for package in LAYERS:
        for p in _modules(package):
            for node in ast.walk(ast.parse(p.read_text())):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = node.end_lineno - node.lineno + 1
                    if n > 100:
                        long.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({n})")
    assert not long, long


def test_every_stage_has_the_same_shape_and_a_dvc_stage():
    import importlib

    import yaml

    from pipeline.cli import STAGES

    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    for name in STAGES:
        mod = importlib.import_module(f"stages.{name}")
        for attr in ("HELP", "PARAMS", "USES_EXECUTOR", "add_arguments", "main"):
            assert hasattr(mod, attr), (name, attr)
        assert name in dvc, name
        stage = dvc[name].get("do", dvc[name])  # foreach stages keep the stage under "do"
        assert f"pipeline {name} " in stage["cmd"], name
