"""Head-mounted scene camera and the gaze path: fixations joined by minimum-jerk saccades.

Image coordinates: px, u right, v down, origin at the top-left pixel. The camera is fixed on the
head, which is taken as still during a trial (the paper's subjects kept the trunk nearly still;
the head is not modelled as moving).

A saccade from p_a to p_b starting at t_s with duration D follows
p(t) = p_a + (p_b - p_a) h((t - t_s) / D) with h the minimum-jerk profile, so the distance to
p_b, |p_b - p_a| (1 - h), decreases monotonically; the *landing time* is the instant it first
falls under the fixation radius R, which is solved for exactly: h(u*) = 1 - R / |p_b - p_a|,
t_land = t_s + u* D. Duration follows the main sequence, D = D0 + k * amplitude (deg).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from models.min_jerk import min_jerk

from .config import BlinkConfig, CameraConfig


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with a fixed pose in the table frame."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    R_cw: np.ndarray  # (3, 3) table -> camera rotation
    position: np.ndarray  # (3,) camera centre, table frame (m)

    @classmethod
    def from_config(cls, cfg: CameraConfig) -> Camera:
        pos = np.asarray(cfg.position, float)
        z = np.asarray(cfg.look_at, float) - pos
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return cls(cfg.fx, cfg.fy, cfg.cx, cfg.cy, cfg.width, cfg.height, np.stack([x, y, z]), pos)

    def project(self, X: np.ndarray) -> np.ndarray:
        """Image positions (n, 2) px of table-frame points X (n, 3) m."""
        Xc = (np.atleast_2d(X) - self.position) @ self.R_cw.T
        return np.stack(
            [self.fx * Xc[:, 0] / Xc[:, 2] + self.cx, self.fy * Xc[:, 1] / Xc[:, 2] + self.cy],
            axis=1,
        )

    def intrinsics(self) -> dict[str, float]:
        return {
            "fx": float(self.fx),
            "fy": float(self.fy),
            "cx": float(self.cx),
            "cy": float(self.cy),
            "width": int(self.width),
            "height": int(self.height),
        }


@dataclass(frozen=True)
class Saccade:
    """One saccade: from ``p_from`` to ``p_to`` (px), start ``t_start`` and duration (master s)."""

    p_from: np.ndarray
    p_to: np.ndarray
    t_start: float
    duration: float


def saccade_duration(amplitude_px: float, f_px: float, base_s: float, per_deg_s: float) -> float:
    """Main-sequence duration (s) of a saccade of the given image amplitude."""
    return base_s + per_deg_s * np.degrees(amplitude_px / f_px)


def saccade_landing(
    p_from: np.ndarray, p_to: np.ndarray, t_land: float, duration: float, radius_px: float
) -> Saccade:
    """The saccade whose distance to ``p_to`` first falls under ``radius_px`` at ``t_land``."""
    amp = float(np.linalg.norm(p_to - p_from))
    if amp <= radius_px:
        raise ValueError(
            f"saccade amplitude {amp:.1f} px is within the fixation radius {radius_px} px; "
            "move the markers apart or reduce record.gaze.fixation_radius_px"
        )
    u = brentq(
        lambda s: float(min_jerk(np.array(s))) - (1.0 - radius_px / amp), 0.0, 1.0, xtol=1e-14
    )
    return Saccade(p_from, p_to, t_land - u * duration, duration)


def gaze_path(t: np.ndarray, p_initial: np.ndarray, saccades: list[Saccade]) -> np.ndarray:
    """Noise-free gaze (n, 2) px at master times t: initial fixation, then the saccades in turn."""
    t = np.asarray(t, float)
    g = np.broadcast_to(p_initial, (t.shape[0], 2)).copy()
    for sac in saccades:
        h = min_jerk((t - sac.t_start) / sac.duration)[:, None]
        moving = (t >= sac.t_start)[:, None]
        g = np.where(moving, sac.p_from + (sac.p_to - sac.p_from) * h, g)
    return g


def draw_blinks(
    rng: np.random.Generator,
    cfg: BlinkConfig,
    window: tuple[float, float],
    protected: list[tuple[float, float]],
) -> list[tuple[float, float]]:
    """Blink intervals (master s): Poisson(``cfg.rate``) of them (at most ``cfg.max``), inside
    ``window``, not overlapping each other nor the ``protected`` intervals (saccade landings)."""
    n = min(int(rng.poisson(cfg.rate)), cfg.max)
    blinks: list[tuple[float, float]] = []
    for _ in range(n):
        for _attempt in range(50):
            d = rng.uniform(*cfg.duration_s)
            t0 = rng.uniform(window[0], window[1] - d)
            iv = (t0, t0 + d)
            if all(iv[1] < a or iv[0] > b for a, b in protected + blinks):
                blinks.append(iv)
                break
    return sorted(blinks)
