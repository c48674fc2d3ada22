"""Rerun recording of a DMP reach with and without the ECVD detractor field (Kroemer 2.2-2.3).

``log_dmp_demo`` (stage ``dmp``) builds a small scene (a target object and a cluttering box,
both as ECVDs), imitates a reach in the supervisory task frame, rolls it out with and without the
hand detractor and writes ``out/rerun/dmp.rrd``: trajectories (``LineStrips3D``), descriptors as
line segments, and the detractor field on a grid in the movement plane (``Arrows3D``).
"""

import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from artifacts import rerun_file
from models.dmp import SupervisedReach, TaskFrames
from models.ecvd import ECVDs, HandDetractor, StrengthProfile, box_descriptors

TARGET, CLUTTER = 0, 1


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def build_scene(seed: int) -> dict:
    """Start, goal, approach (world, m), descriptors, the fitted reach and both rollouts."""
    rng = np.random.default_rng(seed)
    start = np.array([0.0, 0.0, 0.10])
    goal = np.array([0.45, 0.05, 0.10]) + rng.normal(0.0, 0.01, 3)
    approach = np.array([1.0, 0.0, 0.0])
    target = box_descriptors(goal + np.array([0.04, 0.0, 0.0]), [0.05, 0.05, 0.12], 0.01, TARGET)
    frames = TaskFrames.from_motion(start, goal, approach)
    T = np.linspace(0.0, 1.0, 201)
    g_task = frames.to_task(goal[None, None])[0, 0]
    demo = np.stack([g_task[0] * _min_jerk(T), g_task[1] * _min_jerk(T / 0.7), 0.0 * T], axis=1)
    reach = SupervisedReach(n_weights_per_dim=30, regression="least_squares").fit_task(T, demo)
    t, plain, _ = reach.rollout(start, goal, approach, dt=0.01, run_time=2.0)

    # a cluttering box whose side face lies 5 mm beside the plain path, halfway to the goal
    plain_task = frames.to_task(plain)[0]
    k = int(np.argmin(np.abs(plain_task[:, 0] - 0.5 * g_task[0])))
    side = rng.choice([-1.0, 1.0])
    centre_task = plain_task[k] + np.array([0.0, side * 0.02, 0.0])
    clutter_centre = frames.to_world(centre_task[None, None])[0, 0]
    clutter = box_descriptors(clutter_centre, [0.03, 0.03, 0.15], 0.01, CLUTTER)
    jitter = rng.normal(0.0, 0.002, clutter.positions.shape)
    clutter = ECVDs(clutter.positions + jitter, clutter.directions, clutter.labels)
    descriptors = ECVDs.concatenate([target, clutter])

    field = HandDetractor(
        descriptors.select(CLUTTER),
        strength=StrengthProfile.window(0.0, 0.7, 1.0),
        rho=5.0,
        sigma_d=0.03,
    )
    _, curved, _ = reach.rollout(start, goal, approach, dt=0.01, run_time=2.0, coupling=field)
    return {
        "start": start,
        "goal": goal,
        "approach": approach,
        "descriptors": descriptors,
        "frames": frames,
        "field": field,
        "t": t,
        "plain": plain[0],
        "curved": curved[0],
    }


def field_arrows(scene: dict, phase: float, n: int = 15) -> tuple[np.ndarray, np.ndarray]:
    """Grid origins (world) and detractor push ``-u`` (world) at a phase, in the task plane."""
    fr: TaskFrames = scene["frames"]
    R, o = fr.rotation[0], fr.origin[0]
    local = HandDetractor(
        scene["field"].descriptors.transformed(R, o),
        strength=scene["field"].strength,
        rho=scene["field"].rho,
        sigma_d=scene["field"].sigma_d,
        h=scene["field"].h,
        axis=scene["field"].axis,
    )
    gx, gy = np.meshgrid(np.linspace(-0.40, -0.05, n), np.linspace(-0.08, 0.10, n))
    grid = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    push = local.force(grid, phase)
    return grid @ R + o, push @ R


def clearance(traj: np.ndarray, descriptors: ECVDs) -> float:
    """Smallest distance (m) from a trajectory (n_steps, 3) to any descriptor position."""
    d = np.linalg.norm(traj[:, None, :] - descriptors.positions[None], axis=-1)
    return float(d.min())


def log_dmp_demo(path: Path, seed: int) -> dict:
    """Write the recording to ``path`` and return summary figures (clearances in m)."""
    scene = build_scene(seed)
    with rerun_file(path, "dmp_demo", str(uuid.UUID(int=seed))) as rec:
        _log_scene(rec, scene)
    clutter = scene["descriptors"].select(CLUTTER)
    return {
        "clearance_plain_m": clearance(scene["plain"], clutter),
        "clearance_detractor_m": clearance(scene["curved"], clutter),
        "goal_error_m": float(np.linalg.norm(scene["curved"][-1] - scene["goal"])),
    }


def _log_scene(rec: rr.RecordingStream, scene: dict) -> None:
    desc: ECVDs = scene["descriptors"]
    for label, name, colour in (
        (TARGET, "target", [40, 200, 60]),
        (CLUTTER, "clutter", [220, 60, 40]),
    ):
        d = desc.select(label)
        rec.log(
            f"world/descriptors/{name}",
            rr.LineStrips3D(d.segments(0.005), colors=colour, radii=0.001),
            static=True,
        )
    rec.log(
        "world/trajectory/plain",
        rr.LineStrips3D([scene["plain"]], colors=[120, 120, 255], radii=0.002),
        static=True,
    )
    rec.log(
        "world/trajectory/detractor",
        rr.LineStrips3D([scene["curved"]], colors=[255, 0, 255], radii=0.002),
        static=True,
    )
    rec.log(
        "world/approach",
        rr.Arrows3D(
            origins=[scene["goal"] - 0.1 * scene["approach"]], vectors=[0.1 * scene["approach"]]
        ),
        static=True,
    )
    alpha_x = -np.log(0.01)
    for k in range(0, len(scene["t"]), 5):
        t = float(scene["t"][k])
        rec.set_time("time", duration=t)
        origins, vectors = field_arrows(scene, float(np.exp(-alpha_x * t)))
        rec.log("world/field", rr.Arrows3D(origins=origins, vectors=0.002 * vectors))
        rec.log("world/hand/plain", rr.Points3D([scene["plain"][k]], radii=0.006))
        rec.log("world/hand/detractor", rr.Points3D([scene["curved"][k]], radii=0.006))
