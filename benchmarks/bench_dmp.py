"""DMP fit and rollout speed (and reproduction error) beside movement_primitives.

Same demonstration (3-D, 1 s, 1001 samples), same number of basis functions (M = 50), same
step (dt = 0.01 s, RK4; movement_primitives uses its compiled ``rk4-cython`` step when built).
Ratios are peer/ours for times and errors (> 1: ours faster / more accurate), ours/peer for
rates.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import best_of, row, write
from movement_primitives.dmp import DMP as PeerDMP

from models.dmp import DMP

PEER = "movement_primitives"
M, DT = 50, 0.01


def demonstration() -> tuple[np.ndarray, np.ndarray]:
    T = np.linspace(0.0, 1.0, 1001)
    s = 10 * T**3 - 15 * T**4 + 6 * T**5
    Y = np.stack(
        [0.5 * s + 0.2 * np.sin(np.pi * s) ** 2, 0.3 * s**2, 0.2 * s - 0.1 * np.sin(2 * np.pi * s)],
        axis=1,
    )
    return T, Y


def peer_fit(T, Y) -> PeerDMP:
    p = PeerDMP(n_dims=3, execution_time=1.0, dt=DT, n_weights_per_dim=M)
    p.imitate(T, Y)
    p.configure(start_y=Y[0], goal_y=Y[-1])
    return p


def main() -> None:
    T, Y = demonstration()
    rows = []
    peer = peer_fit(T, Y)
    t_peer_fit = best_of(lambda: peer_fit(T, Y), 5)
    for reg in ("least_squares", "lwr"):
        ours = DMP(n_weights_per_dim=M, regression=reg)
        t = best_of(lambda ours=ours: ours.fit(T, Y), 5)
        rows.append(row(f"fit time ({reg})", "s", t, t_peer_fit, PEER, higher_is_better=False))

    ours = DMP(n_weights_per_dim=M, regression="least_squares").fit(T, Y)
    grid = np.arange(101) * DT
    _, theirs = peer.open_loop()
    rms_ours = float(np.sqrt(np.mean((ours.predict(grid) - Y[::10]) ** 2)))
    rms_lwr = float(
        np.sqrt(np.mean((DMP(n_weights_per_dim=M).fit(T, Y).predict(grid) - Y[::10]) ** 2))
    )
    rms_peer = float(np.sqrt(np.mean((theirs[:101] - Y[::10]) ** 2)))
    rows.append(row("reproduction RMS (least_squares)", "m", rms_ours, rms_peer, PEER, False))
    rows.append(row("reproduction RMS (lwr)", "m", rms_lwr, rms_peer, PEER, False))

    t_ours = best_of(lambda: ours.rollout(dt=DT), 5)
    t_peer = best_of(lambda: peer.open_loop(), 5)
    rows.append(row("single rollout time (1 s, dt 0.01)", "s", t_ours, t_peer, PEER, False))

    rng = np.random.default_rng(0)
    n = 1000
    y0, g = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    t_batch = best_of(lambda: ours.rollout(y0, g, dt=DT), 3)

    def peer_batch(k: int = 100) -> None:
        for i in range(k):
            peer.configure(start_y=y0[i], goal_y=g[i])
            peer.open_loop()

    t_peer_batch = best_of(peer_batch, 1) * n / 100  # peer loops; 100 timed, scaled to n
    rows.append(
        row(
            f"batch rollouts ({n} start/goal pairs)",
            "rollouts/s",
            n / t_batch,
            n / t_peer_batch,
            PEER,
            higher_is_better=True,
        )
    )
    write("dmp", rows)


if __name__ == "__main__":
    main()
