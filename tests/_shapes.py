"""Synthetic curved demonstrations (LASA-like 2D shapes, 3D curves) for the model tests.

Each shape is a path ``P(s)``, s in [0, 1], ending at the attractor at the origin, timed with an
ease-out profile ``s(tau) = 1 - (1 - tau)^3`` so that each demo ends at the attractor with zero
velocity. Demos vary in start angle, scale, shape parameter and duration. 2D shapes are in
LASA-like units (mm, r ~ 40), 3D shapes in metres (r ~ 0.3). The original five
(:data:`SHAPES_EUCLIDEAN`) have a radius that decreases monotonically (``||xi||^2`` is a Lyapunov
function of the demos, as the original SEDS requires); the others move away from the attractor
for a while (``n_shape``, ``hook``, ``arch``, ``swing``), wiggle (``worm``) or turn around it
(``loop``, ``corkscrew``), as many LASA shapes do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_DEMOS = 7
N_SAMPLES = 1000
N_TRAIN = 4


@dataclass(frozen=True)
class ShapeDemo:
    """One demonstration: pos (N, d), vel (N, d), dt (s)."""

    pos: np.ndarray
    vel: np.ndarray
    dt: float


def _polar_2d(name: str, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    th0 = rng.normal(0.0, 0.15)
    r0 = 40.0 * rng.uniform(0.85, 1.15)
    if name == "angle":  # inward, a sharp-ish turn half way, inward again
        r = r0 * (1.0 - s)
        th = th0 + 1.6 + rng.normal(0, 0.05) - 1.6 / (1.0 + np.exp(-(s - 0.45) / 0.06))
    elif name == "c_shape":  # half circle while shrinking
        r = r0 * (1.0 - s) ** 0.8
        th = th0 + np.pi / 2 + (np.pi + rng.normal(0, 0.08)) * s
    elif name == "s_shape":  # curvature changes sign
        r = r0 * (1.0 - s)
        th = th0 + 2.0 + 0.9 * np.sin(2.0 * np.pi * s + rng.normal(0, 0.05)) * (1.0 - s)
    elif name == "n_shape":  # first away from the attractor, then around and in
        r = r0 * (1.0 - s) * (1.0 + (1.4 + rng.normal(0, 0.08)) * s)
        th = th0 + 0.5 + (2.2 + rng.normal(0, 0.08)) * s
    elif name == "worm":  # three lateral wiggles of decaying amplitude
        r = r0 * (1.0 - s)
        th = th0 - 1.0 + 0.55 * np.sin(3.0 * np.pi * s + rng.normal(0, 0.05)) * (1.0 - s) ** 0.5
    elif name == "loop":  # one full turn, tightening
        r = r0 * (1.0 - s) ** 1.2
        th = th0 + (2.2 * np.pi + rng.normal(0, 0.1)) * s
    elif name == "hook":  # J: down past the attractor's level, then curls back up into it
        x0, y0 = r0 * np.array([0.25 + rng.normal(0, 0.04), 1.0])
        bend = 0.55 + rng.normal(0, 0.04)
        x = x0 * (1.0 - s) ** 2 - bend * r0 * np.sin(np.pi * s**0.8) * (1.0 - s) ** 0.5
        y = y0 * (1.0 - s) ** 2.5 - 0.8 * r0 * np.sin(np.pi * s**0.7) * (1.0 - s) ** 0.7
        return np.stack([x, y], axis=1)
    else:
        raise ValueError(name)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def _cyl_3d(name: str, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    th0 = rng.normal(0.0, 0.15)
    r0 = 0.3 * rng.uniform(0.85, 1.15)
    z0 = 0.25 * rng.uniform(0.85, 1.15)
    if name == "spiral":  # conical spiral, 1.25 turns
        r = r0 * (1.0 - s)
        th = th0 + (2.5 * np.pi + rng.normal(0, 0.1)) * s
        z = z0 * (1.0 - s) ** 1.3
    elif name == "bent":  # 3D arc: swings sideways while descending
        r = r0 * (1.0 - s) ** 0.9
        th = th0 + 1.5 * np.sin(np.pi * s) + 0.8 * s
        z = z0 * (1.0 - s) ** 2
    elif name == "arch":  # up over an obstacle first, then down onto the attractor
        r = r0 * (1.0 - s)
        th = th0 + 0.6 * s
        z = (1.0 - s) * (z0 + (0.5 + rng.normal(0, 0.03)) * np.sin(np.pi * s))
    elif name == "corkscrew":  # two turns of a helix of constant radius, then in
        r = r0 * (1.0 - s**2)
        th = th0 + (4.0 * np.pi + rng.normal(0, 0.1)) * s
        z = z0 * (1.0 - s)
    elif name == "swing":  # out sideways and up, then back in from the other side
        r = r0 * (1.0 - s) * (1.0 + (1.0 + rng.normal(0, 0.05)) * s)
        th = th0 + (1.8 + rng.normal(0, 0.05)) * s
        z = z0 * (1.0 - s) * (1.0 + 0.8 * np.sin(np.pi * s))
    else:
        raise ValueError(name)
    return np.stack([r * np.cos(th), r * np.sin(th), z], axis=1)


SHAPES_2D = ("angle", "c_shape", "s_shape", "n_shape", "worm", "loop", "hook")
SHAPES_3D = ("spiral", "bent", "arch", "corkscrew", "swing")
SHAPES = SHAPES_2D + SHAPES_3D
SHAPES_EUCLIDEAN = ("angle", "c_shape", "s_shape", "spiral", "bent")
"""The original shapes: radius monotone, so ``||xi||^2`` is a Lyapunov function of the demos."""

_SEED_ID = {name: i for i, name in enumerate(("angle", "c_shape", "s_shape", "spiral", "bent"))}
_SEED_ID.update({name: 5 + i for i, name in enumerate(SHAPES) if name not in _SEED_ID})


def make_demos(
    name: str, n_demos: int = N_DEMOS, n_samples: int = N_SAMPLES, seed: int = 0
) -> list[ShapeDemo]:
    """``n_demos`` demonstrations of shape ``name`` with ``n_samples`` samples each."""
    rng = np.random.default_rng([seed, _SEED_ID[name]])
    demos = []
    for _ in range(n_demos):
        duration = rng.uniform(2.5, 3.5)
        tau = np.linspace(0.0, 1.0, n_samples)
        s = 1.0 - (1.0 - tau) ** 3
        pos = _polar_2d(name, s, rng) if name in SHAPES_2D else _cyl_3d(name, s, rng)
        dt = duration / (n_samples - 1)
        vel = np.gradient(pos, dt, axis=0, edge_order=2)
        vel[-1] = 0.0
        demos.append(ShapeDemo(pos=pos, vel=vel, dt=dt))
    return demos


def split(demos: list[ShapeDemo]) -> tuple[list[ShapeDemo], list[ShapeDemo]]:
    """4 train / 3 test."""
    return demos[:N_TRAIN], demos[N_TRAIN:]


def stack(demos: list[ShapeDemo]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate positions and velocities of several demos."""
    return np.vstack([d.pos for d in demos]), np.vstack([d.vel for d in demos])


def make_cds_demos(
    n_demos: int = 10,
    dt: float = 0.01,
    gaze_fraction: float = 0.45,
    seed: int = 0,
    saccade_s: float | None = None,
) -> list[dict]:
    """Synthetic eye/arm/hand reaches in the target frame (attractors at 0).

    The gaze (retinal error, px) converges at ``gaze_fraction`` of the reach duration: with
    ``saccade_s=None`` along an eased approach from the start, else it holds still and then jumps
    in a minimum-jerk saccade of ``saccade_s`` seconds (human-like fixation, then saccade). The
    arm (palm - target, m) follows a curved path, the hand (9 joints - grasp, rad) closes as a
    function of the arm's distance with a small pre-shape opening. All end at rest at zero.
    """
    rng = np.random.default_rng([seed, 99])
    demos = []
    for _ in range(n_demos):
        duration = rng.uniform(1.2, 1.8)
        n = round(duration / dt) + 1
        tau = np.linspace(0.0, 1.0, n)
        if saccade_s is None:  # gaze: eased saccade-like approach, done at gaze_fraction
            tau_e = np.minimum(tau / gaze_fraction, 1.0)
            s_e = 1.0 - (1.0 - tau_e) ** 3
        else:  # hold, then a minimum-jerk saccade that ends at gaze_fraction
            u = np.clip((tau * duration - (gaze_fraction * duration - saccade_s)) / saccade_s, 0, 1)
            s_e = 10 * u**3 - 15 * u**4 + 6 * u**5
        ang = rng.uniform(0, 2 * np.pi)
        e0 = rng.uniform(120.0, 180.0) * np.array([np.cos(ang), np.sin(ang)])
        bend = 0.3 * np.sin(np.pi * s_e) * rng.choice([-1.0, 1.0])
        c, s = np.cos(bend), np.sin(bend)
        xi_e = (1.0 - s_e)[:, None] * np.stack([c * e0[0] - s * e0[1], s * e0[0] + c * e0[1]], 1)
        # arm: curved approach
        s_a = 1.0 - (1.0 - tau) ** 3
        a0 = np.array([0.30, -0.12, 0.15]) + rng.normal(0, 0.03, 3)
        perp = np.cross(a0, [0.0, 0.0, 1.0])
        perp /= np.linalg.norm(perp)
        xi_a = (1.0 - s_a)[:, None] * a0 + (0.12 * s_a * (1.0 - s_a))[:, None] * perp
        # hand: closes with the arm's distance, pre-shape opening on the way
        r = np.linalg.norm(xi_a, axis=1) / np.linalg.norm(xi_a[0])
        h0 = rng.normal(0.6, 0.08, 9)
        pre = rng.normal(0.15, 0.03, 9)
        xi_h = r[:, None] ** 0.8 * h0 + (pre * 0.0)[None] + (np.sin(np.pi * r) * r)[:, None] * pre
        for arr in (xi_e, xi_a, xi_h):
            arr[-1] = 0.0
        demos.append({"xi_e": xi_e, "xi_a": xi_a, "xi_h": xi_h, "dt": dt})
    return demos
