"""The DVC graph itself: a stage reruns when, and only when, something it reads changed.

A copy of the repository (its git files) runs the whole graph (``dvc repro``) on a tiny
configuration, then two experiments (``dvc exp run -S``):

* a preprocessing parameter: every stage below ``preprocess`` reruns, ``record`` does not;
* a statistics parameter of the analysis: ``analyze`` and ``report`` rerun, the robot trials
  (``validate``, which reads only the analysis' ``d_safety.json`` and ``human_lag.json``) and the
  training do not.

Which stages ran is read from DVC's own output (``Running stage 'x'`` / ``Stage 'x' didn't
change, skipping``); ``dvc status`` must then be clean. The same run checks that
``dvc metrics show`` stays a readable table (at most 200 columns), and a second copy run from
scratch on one worker (the first ran on two) computes the same bytes in ``data/raw``,
``data/clean``, ``out/models`` and ``out/trials`` (timings go to ``out/timing``). The tiny
configuration keeps the lists that shape the metrics (validate scenarios, clutter methods and
ablations) and cuts only counts and durations.
"""

from __future__ import annotations

import ast
import hashlib
import json
from pathlib import Path

import pytest
import yaml
from dvc_repo import (
    BELOW_RECORD,
    ROOT,
    TIMINGS,
    TINY,
    commit,
    copy_repo,
    init_git,
    run,
    set_params,
    stages_of,
)

from pipeline.config import get_dotted

pytestmark = pytest.mark.slow

PREPROCESS_CHANGE = ("preprocess.outliers.threshold", 3.3)
ANALYSIS_CHANGE = ("analysis.stats.alpha", 0.1)

RECORD = "record@synthetic"
BELOW_PREPROCESS = BELOW_RECORD
ALL_STAGES = {RECORD} | BELOW_PREPROCESS
MAX_METRIC_COLUMNS = 200


def _digests(repo: Path) -> dict[str, str]:
    """md5 of every output and metrics file of the graph (``dvc.lock``'s view of the run)."""
    lock = yaml.safe_load((repo / "dvc.lock").read_text())["stages"]
    out: dict[str, str] = {}
    for stage in lock.values():
        for entry in stage.get("outs", []):
            p = repo / entry["path"]
            files = sorted(p.rglob("*")) if p.is_dir() else [p]
            h = hashlib.md5()
            for f in files:
                if f.is_file():
                    h.update(f.relative_to(repo).as_posix().encode() + f.read_bytes())
            out[entry["path"]] = h.hexdigest()
    return out


def _experiment(repo: Path, key: str, value) -> dict:
    before = _digests(repo)
    raw_mtimes = {p: p.stat().st_mtime_ns for p in (repo / "data" / "raw").iterdir()}
    output = run(repo, "dvc", "exp", "run", "-S", f"{key}={value}")
    ran, skipped = stages_of(output)
    status = run(repo, "dvc", "status", "--json", stdout_only=True)
    commit(repo, f"{key}={value}")
    after = _digests(repo)
    return {
        "output": output,
        "ran": ran,
        "skipped": skipped,
        "status": json.loads(status),
        "changed": {p for p in after if before.get(p) != after[p]},
        "raw_untouched": raw_mtimes
        == {p: p.stat().st_mtime_ns for p in (repo / "data" / "raw").iterdir()},
        "params": yaml.safe_load((repo / "params.yaml").read_text()),
    }


RESULTS = ("data/raw", "data/clean", "out/models", "out/trials")
"""What a run computes (its timings go to out/timing): byte-identical between runs."""


def _result_hashes(repo: Path) -> dict[str, str]:
    """sha256 of every file under :data:`RESULTS`, by path."""
    return {
        f.relative_to(repo).as_posix(): hashlib.sha256(f.read_bytes()).hexdigest()
        for d in RESULTS
        for f in sorted((repo / d).rglob("*"))
        if f.is_file()
    }


def _fresh_copy(tmp_path_factory, name: str) -> Path:
    repo = copy_repo(tmp_path_factory.mktemp(name) / "repo")
    set_params(repo, TINY)
    init_git(repo, "tiny configuration")
    return repo


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    repo = _fresh_copy(tmp_path_factory, "graph")
    first, _ = stages_of(run(repo, "dvc", "repro", workers=2))
    hashes = _result_hashes(repo)
    lock = (repo / "dvc.lock").read_text()
    metrics = json.loads(run(repo, "dvc", "metrics", "show", "--json", stdout_only=True))
    commit(repo, "tiny run")
    return {
        "repo": repo,
        "first": first,
        "hashes": hashes,
        "lock": lock,
        "metrics": metrics,
        "preprocess": _experiment(repo, *PREPROCESS_CHANGE),
        "analysis": _experiment(repo, *ANALYSIS_CHANGE),
    }


def test_the_whole_graph_runs_on_the_tiny_configuration(graph):
    for cmd, wall, cpu in TIMINGS:
        print(f"{wall:7.1f} s wall {cpu:7.1f} s CPU  {cmd}")
    print(
        f"{sum(t[1] for t in TIMINGS):7.1f} s wall {sum(t[2] for t in TIMINGS):7.1f} s CPU  in all"
    )
    assert graph["first"] == ALL_STAGES


def test_the_whole_graph_is_deterministic_with_one_worker_or_two(graph, tmp_path_factory):
    """A second copy of the repository, run from scratch on one worker, computes the same bytes
    in data/raw, data/clean, out/models and out/trials as the first on two."""
    repo = _fresh_copy(tmp_path_factory, "graph_again")
    # a fresh clone of a repository whose dvc.lock is up to date: no output exists, the lock
    # matches code and params; every stage must run, the report's too
    (repo / "dvc.lock").write_text(graph["lock"])
    ran, _ = stages_of(run(repo, "dvc", "repro", workers=1))
    assert ran == ALL_STAGES
    assert (repo / "out/report/report.html").is_file() and (repo / "out/report/report.md").is_file()
    again = _result_hashes(repo)
    first = graph["hashes"]
    assert {p.split("/")[0] + "/" + p.split("/")[1] for p in first} >= set(RESULTS)
    assert sorted(again) == sorted(first)
    assert {p for p in first if first[p] != again[p]} == set()
    # what DVC hashes is results only: a fresh run leaves a committed dvc.lock as it was, so
    # `git status` is clean after `make reproduce`
    lock = (repo / "dvc.lock").read_text()
    assert lock == graph["lock"], _lock_changes(graph["lock"], lock)


def _lock_changes(before: str, after: str) -> list[str]:
    """The dvc.lock paths whose md5 differs between two runs (the failure message)."""

    def md5s(text: str) -> dict[str, str]:
        stages = yaml.safe_load(text)["stages"].values()
        return {e["path"]: e.get("md5") for st in stages for k in ("deps", "outs")
                for e in st.get(k, [])}  # fmt: skip

    a, b = md5s(before), md5s(after)
    return sorted(p for p in a.keys() | b.keys() if a.get(p) != b.get(p))


def test_a_preprocessing_parameter_reruns_exactly_the_stages_below_preprocess(graph):
    exp = graph["preprocess"]
    key, value = PREPROCESS_CHANGE
    assert get_dotted(exp["params"], key) == value  # dvc exp run applied it to the workspace
    assert "data/clean/samples.parquet" in exp["changed"], "the change must reach the clean data"
    assert "data/raw" not in exp["changed"] and exp["raw_untouched"]
    assert RECORD in exp["skipped"] and RECORD not in exp["ran"]
    # validate reads the CDS, the rest posture and d_safety.json: it reruns if one changed
    validate_inputs = {"out/models/cds.npz", "out/models/rest_posture.npz",
                       "out/report/d_safety.json", "out/report/human_lag.json"}  # fmt: skip
    expected = BELOW_PREPROCESS - (set() if exp["changed"] & validate_inputs else {"validate"})
    assert exp["ran"] == expected, exp["output"][-3000:]
    assert exp["status"] == {}


def test_an_analysis_parameter_reruns_analyze_and_report_not_the_robot(graph):
    exp = graph["analysis"]
    key, value = ANALYSIS_CHANGE
    assert get_dotted(exp["params"], key) == value
    for robot_input in ("out/report/d_safety.json", "out/report/human_lag.json"):
        assert robot_input not in exp["changed"]  # alpha decides tests, not d_safety or lags
    assert "out/report/analysis.json" in exp["changed"]
    assert exp["ran"] == {"analyze", "report"}, exp["output"][-3000:]
    assert ALL_STAGES - exp["ran"] <= exp["skipped"]
    assert exp["status"] == {}


def _flatten(data, prefix: str = "") -> list[str]:
    if isinstance(data, dict):
        return [k for key, v in data.items() for k in _flatten(v, f"{prefix}{key}.")]
    return [prefix.rstrip(".")]


def test_dvc_metrics_show_is_a_readable_table(graph):
    """``dvc metrics show`` has a column per metric key (keys shared by files share one):
    every stage's metrics file holds its headline figures only."""
    files = graph["metrics"][""]["data"]
    assert {Path(f).name for f in files} == {
        "preprocess.json", "analyze.json", "train.json", "validate_cds.json", "train_dmp.json",
        "validate_dmp.json",
    }  # fmt: skip
    per_file = {f: _flatten(d["data"]) for f, d in files.items()}
    assert all(per_file.values()), per_file
    n_keys = sum(len(k) for k in per_file.values())
    columns = {k for keys in per_file.values() for k in keys}
    assert len(columns) + 1 <= n_keys + 1 <= MAX_METRIC_COLUMNS, {
        f: len(k) for f, k in per_file.items()
    }


# ------------------------------------------------------------------- code dependencies
PACKAGES = ("pipeline", "stages", "views", "learning", "preprocessing", "analysis", "sim",
            "models", "recording", "artifacts")  # fmt: skip


def _module_file(name: str) -> Path | None:
    base = ROOT.joinpath(*name.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _imported(path: Path) -> set[str]:
    """The project modules ``path`` imports anywhere (lazy imports in functions too)."""
    package = path.relative_to(ROOT).parent.parts
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package[: len(package) - node.level + 1]
                base = ".".join([*up, *([node.module] if node.module else [])])
            names.add(base)
            names |= {f"{base}.{a.name}" for a in node.names}
    return {n for n in names if n.split(".")[0] in PACKAGES}


def _code_read_by(stage: str) -> set[str]:
    """Every project file the stage's module runs: its imports, transitively, with the
    ``__init__`` of every package on the way."""
    seen: set[Path] = set()
    todo = [f"stages.{stage}"]
    while todo:
        name = todo.pop()
        path = _module_file(name)
        if path is None or path in seen:
            continue
        seen.add(path)
        parts = name.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]
        todo += sorted(_imported(path))
    return {p.relative_to(ROOT).as_posix() for p in seen}


def test_every_module_a_stage_runs_is_one_of_its_dependencies():
    """The other half of 'reruns when, and only when, something it reads changed': a change
    of any code a stage runs reruns it (``dvc.yaml`` deps name the file or its folder)."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    missing = {}
    for name, stage in stages.items():
        deps = stage.get("do", stage)["deps"]
        code = _code_read_by(name)
        assert f"stages/{name}.py" in code
        uncovered = sorted(
            f for f in code if not any(f == d or f.startswith(d.rstrip("/") + "/") for d in deps)
        )
        if uncovered:
            missing[name] = uncovered
    assert not missing, missing
