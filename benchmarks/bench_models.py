"""GMR query speed beside the ``gmr`` package; SEDS fit time per shape; one CDS control step.

GMR: a 6-D joint GMM (K = 6) fitted once, conditioned on 3 dims and predicting the other 3; both
libraries get the same mixture parameters. Single-query latency uses our precomputed fast path
(``predict_one``) against ``gmr.GMM.predict`` on one row; batch throughput uses 10 000 queries.
SEDS: K = 6, MSE objective, 500 L-BFGS-B iterations, 4 x 1000 samples (subsampled to 2000) of the
test shapes, one core. CDS: one Algorithm-1 step on the synthetic eye/arm/hand model.
Ratios: peer/ours for times (> 1: ours faster), ours/peer for rates.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from _common import best_of, row, write
from gmr import GMM as PeerGMM
from threadpoolctl import threadpool_limits

from models.cds import CDS, HUMAN_TIMING, CDSConfig
from models.gmr import GMR
from models.seds import SEDS
from tests._shapes import SHAPES, make_cds_demos, make_demos, split, stack

PEER = "gmr"


def _per_call(fn, n: int) -> float:
    """Best-of-3 mean seconds per call over n calls."""

    def loop():
        for _ in range(n):
            fn()

    return best_of(loop, repeat=3) / n


def bench_gmr() -> list[dict]:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(5000, 6))
    X[:, 3:] = np.tanh(X[:, :3] @ rng.normal(size=(3, 3))) + 0.05 * rng.normal(size=(5000, 3))
    ours = GMR(n_components=6, random_state=0).fit(X).precompute([0, 1, 2], [3, 4, 5])
    peer = PeerGMM(6, priors=ours.priors_, means=ours.means_, covariances=ours.covariances_)
    idx = np.array([0, 1, 2])
    q = X[0, :3].copy()
    Q = rng.normal(size=(10_000, 3))
    assert np.allclose(ours.predict(Q[:100]), peer.predict(idx, Q[:100]), atol=1e-9)
    t_ours = _per_call(lambda: ours.predict_one(q), 20_000)
    t_peer = _per_call(lambda: peer.predict(idx, q[None]), 500)
    b_ours = best_of(lambda: ours.predict(Q), repeat=5)
    b_peer = best_of(lambda: peer.predict(idx, Q), repeat=3)
    return [
        row(
            "gmr_single_query_latency",
            "us",
            t_ours * 1e6,
            t_peer * 1e6,
            PEER,
            higher_is_better=False,
        ),
        row("gmr_batch_throughput_10k", "queries/s", len(Q) / b_ours, len(Q) / b_peer, PEER),
    ]


def bench_seds() -> list[dict]:
    rows = []
    for name in SHAPES:
        X, V = stack(split(make_demos(name))[0])
        t = best_of(lambda X=X, V=V: SEDS(n_components=6, max_iter=500).fit(X, V), repeat=1)
        rows.append(row(f"seds_fit_{name}_{X.shape[1]}d_4x1000", "s", t, higher_is_better=False))
    m = SEDS(n_components=6, max_iter=200).fit(X, V)
    rows.append(
        row(
            "seds_predict_one_latency",
            "us",
            _per_call(lambda: m.predict_one(X[0]), 20_000) * 1e6,
            higher_is_better=False,
        )
    )
    return rows


def bench_cds() -> list[dict]:
    demos = make_cds_demos()
    t0 = time.perf_counter()
    model = CDS().fit(demos)
    fit_s = time.perf_counter() - t0
    d = demos[0]
    state = (d["xi_e"][0].copy(), d["xi_a"][0].copy(), d["xi_h"][0].copy())
    step = _per_call(lambda: model.step(state, 0.01), 5000)
    gated = CDS(CDSConfig(**HUMAN_TIMING)).fit(make_cds_demos(saccade_s=0.06))
    step_g = _per_call(lambda: gated.step((*state, 0.3), 0.01), 5000)
    return [
        row("cds_step_latency", "us", step * 1e6, higher_is_better=False),
        row("cds_gated_step_latency", "us", step_g * 1e6, higher_is_better=False),
        row("cds_fit_10_demos", "s", fit_s, higher_is_better=False),
    ]


def main() -> None:
    with threadpool_limits(limits=1):  # one core, as the issue asks; same for both libraries
        write("models", bench_gmr() + bench_seds() + bench_cds())


if __name__ == "__main__":
    main()
