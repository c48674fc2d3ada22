"""SEDS on the generated shapes (issue 13, item 3): ours beside today's SEDS and a plain GMR.

Every shape of ``tests/_shapes.py`` (7 demos: 4 train / 3 test, every 2nd sample) is fitted by

* ``ours``: :class:`models.seds.SEDS` with its defaults (K = 6, and ``n_components="auto"``);
* ``main``: the SEDS of main before issue 13 (commit 86b8e0b, K = 6 and "auto", 500 iterations):
  "today". Its figures are recorded in ``benchmarks/baselines/seds_shapes_main.json`` (no copy of
  the old code is kept); ``--record-baseline DIR`` measures them again from ``DIR/models``, an
  export of that commit's package (``git archive 86b8e0b models | tar -x -C DIR``);
* ``gmr``: an unconstrained GMR of ``xi_dot`` on ``xi`` (K = 6; not stable, the ceiling).

Figures per model, on the 3 test demos of every shape: velocity RMSE (in units of the shape's
mean test speed, so that 2-D mm and 3-D m shapes average), direction error mean ``|1 - cos|``
(all samples with non-zero velocity), and the distance to the attractor after 3 demonstration
durations of a rollout from each test start, in % of the workspace size (diagonal of the demos'
bounding box). Also: K chosen by "auto", iterations, whether the fit stopped on its tolerance,
fit time (one core; ratios are main / ours). Printed, and written to ``out/bench/seds_shapes.json``
(rows of the DESIGN.md format; per-shape rows under ``out/bench/seds_shapes_per_shape.json``).

Run: ``.venv/bin/python benchmarks/bench_seds_shapes.py [--quick]`` (``--quick``: K = 6 only).
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# --record-baseline DIR: the old commit's ``models`` package shadows ours (``tests`` stays ours)
sys.path.insert(
    0,
    str(Path(sys.argv[sys.argv.index("--record-baseline") + 1]).resolve())
    if "--record-baseline" in sys.argv
    else str(Path(__file__).resolve().parents[1]),
)

import numpy as np
from _common import OUT, row, write
from threadpoolctl import threadpool_limits

from models.gmr import GMR
from models.seds import SEDS
from models.selection import velocity_metrics
from tests._shapes import SHAPES, ShapeDemo, make_demos, split, stack

BASELINE = Path(__file__).resolve().parent / "baselines" / "seds_shapes_main.json"
BASELINE_COMMIT = "86b8e0b"
PEER = f"seds@{BASELINE_COMMIT} (recorded)"
_RECORD = "--record-baseline" in sys.argv


class _GMRField:
    """Unconstrained GMR of xi_dot on xi with the SEDS fit/predict/rollout interface."""

    def __init__(self, n_components: int = 6) -> None:
        self.n_components = n_components

    def fit(self, X, V):
        d = X.shape[1]
        self.gmr_ = GMR(self.n_components, random_state=0).fit(np.hstack([X, V]))
        self.gmr_.precompute(list(range(d)), list(range(d, 2 * d)))
        self.n_components_ = self.n_components
        return self

    def predict(self, X):
        return self.gmr_.predict(X)

    def rollout(self, x0, dt, n):
        out = [np.asarray(x0, float)]
        for _ in range(n):
            out.append(out[-1] + dt * self.gmr_.predict_one(out[-1]))
        return np.asarray(out)


def shape_split(name: str) -> tuple[list[ShapeDemo], list[ShapeDemo]]:
    """4 train / 3 test demos of a shape, every 2nd sample."""
    train, test = split(make_demos(name))

    def sub(ds):
        return [ShapeDemo(pos=d.pos[::2], vel=d.vel[::2], dt=2 * d.dt) for d in ds]

    return sub(train), sub(test)


def evaluate(make, name: str) -> dict:
    """Fit one model on a shape's train demos; test figures and rollouts from the test starts."""
    train, test = shape_split(name)
    X, V = stack(train)
    Xt, Vt = stack(test)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        model = make().fit(X, V)
        fit_s = time.perf_counter() - t0
        m = velocity_metrics(model.predict(Xt), Vt)
        pts = np.vstack([X, Xt])
        size = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
        ends = []
        for d in test:
            dt = d.dt
            if hasattr(model, "stable_dt"):
                dt = min(dt, model.stable_dt())
            n = math.ceil(3.0 * len(d.pos) * d.dt / dt)
            end = model.rollout(d.pos[0], dt, n)[-1]
            ends.append(
                100.0 * float(np.linalg.norm(end)) / size if np.all(np.isfinite(end)) else math.inf
            )
    speed = float(np.mean(np.linalg.norm(Vt, axis=1)))
    return {
        "shape": name,
        "rel_rmse": m["velocity_rmse"] / speed,
        "rmse": m["velocity_rmse"],
        "direction_error": m["direction_error"],
        "end_pct": max(ends),
        "K": int(getattr(model, "n_components_", 0)),
        "n_iter": getattr(model, "n_iter_", None),
        "converged": getattr(model, "converged_", None),
        "fit_s": fit_s,
        "warnings": sorted({f"{w.category.__name__}: {str(w.message)[:60]}" for w in caught}),
    }


def summary(rows: list[dict]) -> dict:
    return {
        "direction_error": float(np.mean([r["direction_error"] for r in rows])),
        "rel_rmse": float(np.mean([r["rel_rmse"] for r in rows])),
        "worst_end_pct": float(max(r["end_pct"] for r in rows)),
        "fit_s": float(sum(r["fit_s"] for r in rows)),
        "converged": float(np.mean([bool(r["converged"]) for r in rows])),
        "K": [r["K"] for r in rows],
        "warnings": sorted({w for r in rows for w in r["warnings"]}),
    }


def run_models(models: dict) -> dict[str, list[dict]]:
    """Every model on every shape, one core; per-shape rows by model key."""
    per_shape: dict[str, list[dict]] = {}
    with threadpool_limits(limits=1):
        for key, make in models.items():
            per_shape[key] = []
            for name in SHAPES:
                r = evaluate(make, name)
                per_shape[key].append(r)
                print(
                    f"  {key:10s} {name:10s} rel rmse {r['rel_rmse']:.4f} dir "
                    f"{r['direction_error']:.4f} end {r['end_pct']:.3g} % K {r['K']} it "
                    f"{r['n_iter']} conv {r['converged']} {r['fit_s']:.1f} s",
                    flush=True,
                )
    return per_shape


def record_baseline() -> None:
    """Measure the SEDS of ``--record-baseline DIR`` (main before issue 13) into BASELINE."""
    per_shape = run_models(
        {
            "main_k6": lambda: SEDS(n_components=6, max_iter=500),
            "main_auto": lambda: SEDS(n_components="auto", max_iter=500),
        }
    )
    BASELINE.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "commit": BASELINE_COMMIT,
        "models": "models/seds.py of that commit, SEDS(n_components=6 | 'auto', max_iter=500)",
        "measured": time.strftime("%Y-%m-%d"),
        "summary": {k: summary(v) for k, v in per_shape.items()},
        "per_shape": per_shape,
    }
    BASELINE.write_text(json.dumps(record, indent=1, default=str) + "\n")
    print(f"-> {BASELINE}")


def main() -> None:
    if _RECORD:
        record_baseline()
        return
    quick = "--quick" in sys.argv
    models = {"ours_k6": lambda: SEDS(n_components=6), "gmr_k6": lambda: _GMRField(6)}
    if not quick:
        models["ours_auto"] = lambda: SEDS(n_components="auto")
    if not BASELINE.is_file():
        raise SystemExit(
            f"{BASELINE}: missing; record main's figures first: git archive {BASELINE_COMMIT} "
            "models | tar -x -C /tmp/base && python benchmarks/bench_seds_shapes.py "
            "--record-baseline /tmp/base"
        )
    per_shape = run_models(models)
    base = json.loads(BASELINE.read_text())
    for key in ("main_k6",) if quick else ("main_k6", "main_auto"):
        per_shape[key] = base["per_shape"][key]
    S = {k: summary(v) for k, v in per_shape.items()}
    for k, s in S.items():
        print(
            f"{k:10s} mean dir {s['direction_error']:.4f}  rel rmse {s['rel_rmse']:.4f}  worst "
            f"end {s['worst_end_pct']:.3g} %  converged {s['converged']:.2f}  fit "
            f"{s['fit_s']:.0f} s  K {s['K']}  warnings {s['warnings']}"
        )
    rows = []
    for variant in ("k6", "auto") if not quick else ("k6",):
        o, p = S[f"ours_{variant}"], S[f"main_{variant}"]
        rows += [
            row(f"seds_{variant}_test_direction_error", "1-cos", o["direction_error"],
                p["direction_error"], PEER, higher_is_better=False),
            row(f"seds_{variant}_test_rel_velocity_rmse", "1/speed", o["rel_rmse"], p["rel_rmse"],
                PEER, higher_is_better=False),
            row(f"seds_{variant}_worst_end_after_3_durations", "% workspace",
                o["worst_end_pct"], p["worst_end_pct"], PEER, higher_is_better=False),
            row(f"seds_{variant}_fit_time_all_shapes", "s", o["fit_s"], p["fit_s"],
                PEER, higher_is_better=False),
            row(f"seds_{variant}_converged_fraction", "1", o["converged"], p["converged"],
                PEER),
        ]  # fmt: skip
    g = S["gmr_k6"]
    rows += [
        row("seds_k6_direction_error_vs_gmr_ceiling", "1-cos", S["ours_k6"]["direction_error"],
            g["direction_error"], "unconstrained GMR", higher_is_better=False),
        row("seds_k6_rel_rmse_vs_gmr_ceiling", "1/speed", S["ours_k6"]["rel_rmse"],
            g["rel_rmse"], "unconstrained GMR", higher_is_better=False),
    ]  # fmt: skip
    if not quick:
        top = max(SEDS().max_auto_components, 1)
        rows.append(row("seds_auto_picks_top_of_range", "shapes",
                        sum(k == top for k in S["ours_auto"]["K"]),
                        sum(k == top for k in S["main_auto"]["K"]), PEER,
                        higher_is_better=False))  # fmt: skip
    write("seds_shapes", rows)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "seds_shapes_per_shape.json").write_text(
        json.dumps({"summary": S, "per_shape": per_shape}, indent=1, default=str)
    )


if __name__ == "__main__":
    main()
