"""Scenes of the grasping-in-clutter experiment (Kroemer et al., section 3.1): pure geometry.

Each of the ``n_scenes`` (45) scenes has a target cylinder standing on a stand, on the table,
among two to four obstacles (glasses, boxes, bottles of seeded sizes), and one side grasp of the
target. The grasps vary the approach direction (``approach_yaw``, the palm-normal yaw of
:meth:`sim.robot.world.World.grasp_rotation`: the hand comes from the ``-n`` side and moves along
``n = (cos yaw, sin yaw, 0)``) and the location on the object (the palm height above the target
centre), on a ``n_approach_yaws x n_heights`` grid with seeded jitter.

Obstacle rule (it consults no method, only the grasp): the *approach corridor* is the
horizontal segment along the approach direction through the grasp point ``g``, ``P(s) = g -
s n`` for ``s`` in ``[-extension, length]`` (from past the grasp point, where the fingers
close around the target, back to where the approach starts), with half-width ``half_width`` (the
open hand; :class:`Corridor`). Each obstacle stands beside it, on a seeded side, its
footprint circle a seeded ``clearance`` in ``clearance_range`` outside the corridor; along it,
the first obstacle on a side at a seeded ``s`` in ``along_range`` and each next one a seeded
``along_gap`` behind its neighbour. So a hand that keeps to the approach direction passes; one
that sweeps in from elsewhere meets them.
Obstacles never overlap the target, the stand or each other (footprint gap >= ``min_gap``),
stand on the table (``table_margin`` from its edge) and keep out of the arm: out of its start
posture (``start_keepout``, a capsule seen from above) and out of the band its forearm sweeps
during the approach (``forearm_keepout``: with the side grasp's fingers on the ``-lateral``
side, the wrist and forearm lie on the ``+lateral`` side, behind the hand; the segment from
wrist to elbow, given in the grasp's frame, swept along the corridor, and
``forearm_keepout_radius`` around it). Placement is by seeded rejection.

Frames and units: world frame of :mod:`sim.robot.world` (m, rad, z up). Scene ``i`` of seed
``seed`` draws from its own generator (``SeedSequence(seed).spawn``), so it is the same whatever
the number of scenes drawn or workers; nothing here touches PyBullet
(:mod:`sim.robot.clutter_world` builds the scenes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sim.robot.world import WorldConfig
from sim.shapes import Body, Part, bottle_parts, horizontal_gap

#: ECVD labels: the target, its stand, the table; obstacle ``k`` has ``FIRST_OBSTACLE_LABEL + k``.
TARGET_LABEL, STAND_LABEL, TABLE_LABEL, FIRST_OBSTACLE_LABEL = 0, 1, 2, 3
OBSTACLE_KINDS: tuple[str, ...] = ("glass", "box", "bottle")

#: obstacle colours (RGBA), well apart from the red target, the grey stand and the brown table
PALETTE: tuple[tuple[float, float, float, float], ...] = (
    (0.15, 0.35, 0.85, 1.0),
    (0.20, 0.65, 0.30, 1.0),
    (0.90, 0.80, 0.20, 1.0),
    (0.55, 0.30, 0.75, 1.0),
    (0.20, 0.75, 0.80, 1.0),
    (0.90, 0.90, 0.90, 1.0),
)


@dataclass(frozen=True)
class KindSizes:
    """Seeded size ranges (m, uniform) of one obstacle kind and its mass (kg): ``footprint``
    is the radius of a glass or a bottle, the side of a box."""

    footprint: tuple[float, float]
    height: tuple[float, float]
    mass: float


@dataclass(frozen=True)
class ObstacleSizes:
    """Sizes and masses of the obstacle kinds; a bottle's body height is ``bottle_body_fraction``
    of its total (the neck is the rest), its neck radius ``bottle_neck_fraction`` of its radius."""

    glass: KindSizes
    bottle: KindSizes
    box: KindSizes
    bottle_body_fraction: float
    bottle_neck_fraction: float


@dataclass(frozen=True)
class Corridor:
    """The approach corridor of a grasp (m): it runs ``extension`` past the grasp point (the
    fingers around the target) and ``length`` back from it, ``half_width`` to either side."""

    length: float
    extension: float
    half_width: float

    def axis(self, grasp: GraspSpec) -> NDArray[np.float64]:
        """Axis (2, 3) of the corridor of ``grasp`` (world, m)."""
        return grasp.corridor(self.length, self.extension)

    def distance(self, xy: NDArray, grasp: GraspSpec) -> NDArray[np.float64]:
        """Horizontal distance (m) of points ``xy`` (..., 2) from the corridor axis of ``grasp``."""
        return corridor_distance(xy, grasp, self.length, self.extension)


@dataclass(frozen=True)
class ClutterConfig:
    """Everything tunable about the clutter scenes (m, rad)."""

    n_scenes: int
    n_approach_yaws: int
    n_heights: int
    #: palm-normal yaws (rad) spanned by the grasps: 0 = from the robot's side, pi/2 = from its
    #: right (the right hand's reachable half-plane)
    approach_yaw_range: tuple[float, float]
    #: uniform jitter (rad) of each grasp's yaw about its grid value
    approach_yaw_jitter: float
    #: palm centre heights above the target centre (m) spanned by the grasps, and their jitter
    height_range: tuple[float, float]
    height_jitter: float
    #: nominal target centre (x, y, world m) and its uniform jitter (m)
    target_xy: tuple[float, float]
    target_xy_jitter: float
    #: stand under the target (box full extents, m)
    stand_size: tuple[float, float, float]
    stand_rgba: tuple[float, float, float, float]
    n_obstacles: tuple[int, int]
    obstacle_kinds: tuple[str, ...]
    sizes: ObstacleSizes
    corridor: Corridor
    #: seeded distance (m) of an obstacle's footprint outside the corridor
    clearance_range: tuple[float, float]
    #: seeded position of the first obstacle on a side along the corridor, from the grasp
    #: point back (m; negative: beside the target)
    along_range: tuple[float, float]
    #: seeded free gap (m) along the corridor between neighbouring obstacles beyond contact
    along_gap: tuple[float, float]
    min_gap: float
    table_margin: float
    #: where the arm rests at the start (forearm and hand at the world's home posture), seen
    #: from above: a capsule (segment ends (x0, y0, x1, y1) in m, and radius m) no obstacle
    #: may enter
    start_keepout: tuple[float, float, float, float]
    start_keepout_radius: float
    #: the forearm at the grasp, wrist to elbow, as (back along the approach, to the +lateral
    #: side) pairs in m: (wrist back, wrist lateral, elbow back, elbow lateral); swept back
    #: along the corridor, it is the band the forearm passes through on the approach
    forearm_keepout: tuple[float, float, float, float]
    forearm_keepout_radius: float
    max_tries: int

    def __post_init__(self) -> None:
        if self.n_scenes > self.n_approach_yaws * self.n_heights:
            raise ValueError(
                f"n_scenes={self.n_scenes} exceeds the grasp grid "
                f"{self.n_approach_yaws} x {self.n_heights}: raise n_approach_yaws or n_heights"
            )
        lo, hi = self.n_obstacles
        if not 0 <= lo <= hi:
            raise ValueError(f"n_obstacles must be (min, max) with 0 <= min <= max, got {lo, hi}")
        lo, hi = -self.corridor.extension, self.corridor.length
        if not lo <= self.along_range[0] <= self.along_range[1] <= hi:
            raise ValueError("along_range must lie within [-corridor.extension, corridor.length]")
        if self.clearance_range[0] < 0.0 or self.clearance_range[0] > self.clearance_range[1]:
            raise ValueError("clearance_range must be (min, max) with 0 <= min <= max")
        unknown = set(self.obstacle_kinds) - set(OBSTACLE_KINDS)
        if unknown:
            raise ValueError(f"unknown obstacle kinds {sorted(unknown)}; use {OBSTACLE_KINDS}")


@dataclass(frozen=True)
class GraspSpec:
    """One side grasp of the target: palm-normal ``approach_yaw`` (rad), palm ``height`` above
    the target centre (m) and the palm-centre goal ``point`` (world, m), as
    :meth:`sim.robot.world.World.grasp_point` computes it."""

    approach_yaw: float
    height: float
    point: tuple[float, float, float]

    @property
    def approach(self) -> NDArray[np.float64]:
        """Unit approach direction ``n`` (3,): the hand moves along it into the grasp."""
        return np.array([np.cos(self.approach_yaw), np.sin(self.approach_yaw), 0.0])

    @property
    def lateral(self) -> NDArray[np.float64]:
        """Unit horizontal normal (3,) of the approach direction (its left, seen from above)."""
        return np.array([-np.sin(self.approach_yaw), np.cos(self.approach_yaw), 0.0])

    def corridor(self, length: float, extension: float = 0.0) -> NDArray[np.float64]:
        """Axis of the approach corridor (2, 3): from ``extension`` (m) past the grasp point
        (where the fingers reach around the target) to ``length`` (m) back from it."""
        g = np.asarray(self.point, dtype=float)
        return np.stack([g + extension * self.approach, g - length * self.approach])


@dataclass(frozen=True)
class ClutterScene:
    """One scene: its ``index`` and ``seed``, the grasp, and the bodies (target, stand, table,
    then the obstacles; each body's ``label`` is its ECVD label) with the corridor it obeys."""

    index: int
    seed: int
    grasp: GraspSpec
    bodies: tuple[Body, ...]
    corridor: Corridor

    def corridor_axis(self) -> NDArray[np.float64]:
        """Axis (2, 3) of this scene's approach corridor (world, m)."""
        return self.corridor.axis(self.grasp)

    def corridor_distance(self, xy: NDArray) -> NDArray[np.float64]:
        """Horizontal distance (m) of points ``xy`` (..., 2) from the corridor axis."""
        return self.corridor.distance(xy, self.grasp)

    def body(self, name: str) -> Body:
        """The body called ``name``."""
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"scene {self.index} has no body {name!r}: {[b.name for b in self.bodies]}")

    @property
    def target(self) -> Body:
        return self.body("target")

    @property
    def stand(self) -> Body:
        return self.body("stand")

    @property
    def table(self) -> Body:
        return self.body("table")

    @property
    def obstacles(self) -> tuple[Body, ...]:
        return tuple(b for b in self.bodies if b.label >= FIRST_OBSTACLE_LABEL)


def table_body(world: WorldConfig, top: float | None = None) -> Body:
    """The table of a :class:`~sim.robot.world.WorldConfig` as a static box body (top at
    ``top`` m, default ``table_height``)."""
    wc = world
    size = tuple(float(s) for s in wc.table_size)
    z_top = wc.table_height if top is None else float(top)
    centre = (*(float(c) for c in wc.table_center_xy), z_top - 0.5 * size[2])
    return Body("table", "table", TABLE_LABEL, (Part("box", centre, size),), (0.6, 0.45, 0.3, 1.0))


def corridor_distance(
    xy: NDArray, grasp: GraspSpec, length: float, extension: float = 0.0
) -> NDArray[np.float64]:
    """Horizontal distance (m) of points ``xy`` (..., 2) from the corridor axis segment."""
    a, b = grasp.corridor(length, extension)[:, :2]
    ab = b - a
    t = np.clip(np.sum((np.asarray(xy, dtype=float) - a) * ab, axis=-1) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(np.asarray(xy, dtype=float) - (a + t[..., None] * ab), axis=-1)


def draw_grasp(
    index: int,
    rng: np.random.Generator,
    config: ClutterConfig,
    target_xyz: NDArray,
    world: WorldConfig,
) -> GraspSpec:
    """Grasp ``index`` of the ``n_approach_yaws x n_heights`` grid (row-major: yaw, height),
    jittered by ``rng``; the grasp point as :meth:`sim.robot.world.World.grasp_point` (target
    radius and ``grasp_gap`` of ``world``)."""
    cfg = config
    i_yaw, i_h = divmod(index, cfg.n_heights)
    yaws = np.linspace(*cfg.approach_yaw_range, cfg.n_approach_yaws)
    heights = np.linspace(*cfg.height_range, cfg.n_heights)
    yaw = yaws[i_yaw] + rng.uniform(-cfg.approach_yaw_jitter, cfg.approach_yaw_jitter)
    h = heights[i_h] + rng.uniform(-cfg.height_jitter, cfg.height_jitter)
    n = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    g = target_xyz - n * (world.target.radius + world.grasp_gap) + np.array([0.0, 0.0, h])
    return GraspSpec(float(yaw), float(h), tuple(float(v) for v in g))


def draw_obstacle_shape(
    kind: str, rng: np.random.Generator, sizes: ObstacleSizes, xy: NDArray, z0: float, yaw: float
) -> tuple[tuple[Part, ...], float]:
    """Parts of an obstacle of ``kind`` standing at ``xy`` on the surface at height ``z0`` (m),
    and its mass (kg). Sizes are drawn from ``rng``."""
    x, y = (float(v) for v in xy)
    if kind == "glass":
        r, h = rng.uniform(*sizes.glass.footprint), rng.uniform(*sizes.glass.height)
        return (Part("cylinder", (x, y, z0 + h / 2), (r, r, h)),), sizes.glass.mass
    if kind == "bottle":
        r, h = rng.uniform(*sizes.bottle.footprint), rng.uniform(*sizes.bottle.height)
        hb = sizes.bottle_body_fraction * h
        rn = sizes.bottle_neck_fraction * r
        return bottle_parts((x, y, z0), r, hb, rn, h - hb), sizes.bottle.mass
    if kind == "box":
        sx, sy = rng.uniform(*sizes.box.footprint, size=2)
        h = rng.uniform(*sizes.box.height)
        return (Part("box", (x, y, z0 + h / 2), (sx, sy, h), yaw),), sizes.box.mass
    raise ValueError(f"unknown obstacle kind {kind!r}; use {OBSTACLE_KINDS}")


def keepout_distance(xy: NDArray, config: ClutterConfig) -> NDArray[np.float64]:
    """Horizontal distance (m) of points ``xy`` (..., 2) from the start keep-out capsule's
    axis (subtract ``start_keepout_radius`` for the distance from the capsule)."""
    a, b = np.asarray(config.start_keepout, dtype=float).reshape(2, 2)
    ab = b - a
    p = np.asarray(xy, dtype=float)
    t = np.clip(np.sum((p - a) * ab, axis=-1) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def forearm_keepout_distance(
    xy: NDArray, grasp: GraspSpec, config: ClutterConfig
) -> NDArray[np.float64]:
    """Horizontal distance (m) of points ``xy`` (..., 2) from the band the forearm sweeps on
    the approach (module docstring; 0 inside it): the parallelogram of the wrist-elbow segment
    at the grasp and the same segment ``corridor.length`` further back along the corridor."""
    wb, wl, eb, el = config.forearm_keepout
    g = np.asarray(grasp.point, dtype=float)[:2]
    n, lat = grasp.approach[:2], grasp.lateral[:2]
    w, e = g - wb * n + wl * lat, g - eb * n + el * lat
    back = -config.corridor.length * n
    corners = np.stack([w, e, e + back, w + back])
    p = np.asarray(xy, dtype=float)
    edges = [(corners[k], corners[(k + 1) % 4]) for k in range(4)]
    d = np.min([_segment_distance(p, a, b) for a, b in edges], axis=0)
    # inside: the same side of every edge (the parallelogram is convex)
    cross = [
        (b[0] - a[0]) * (p[..., 1] - a[1]) - (b[1] - a[1]) * (p[..., 0] - a[0]) for a, b in edges
    ]
    inside = np.all(np.stack(cross) >= 0.0, axis=0) | np.all(np.stack(cross) <= 0.0, axis=0)
    return np.where(inside, 0.0, d)


def _segment_distance(p: NDArray, a: NDArray, b: NDArray) -> NDArray[np.float64]:
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=-1) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def _on_table(body: Body, table: Body, margin: float) -> bool:
    t = table.parts[0]
    half = 0.5 * np.asarray(t.size[:2]) - margin - body.footprint_radius
    return bool(np.all(np.abs(body.position[:2] - np.asarray(t.centre[:2])) <= half))


def _moved(parts: tuple[Part, ...], xy: NDArray) -> tuple[Part, ...]:
    return tuple(
        Part(p.shape, (p.centre[0] + xy[0], p.centre[1] + xy[1], p.centre[2]), p.size, p.yaw)
        for p in parts
    )


def draw_obstacles(
    rng: np.random.Generator,
    config: ClutterConfig,
    grasp: GraspSpec,
    fixed: tuple[Body, ...],
    table: Body,
) -> tuple[Body, ...]:
    """Two to four obstacles placed by the corridor rule (module docstring) around ``grasp``,
    clear of the ``fixed`` bodies (target, stand) and of each other, on the ``table``.

    Number, kinds and colours are drawn once. Then, per try, each obstacle gets a seeded side,
    clearance and size; on each side the first one stands at a seeded ``s`` in ``along_range``
    and each next one a seeded ``along_gap`` further back than footprint contact. A try whose
    obstacles leave ``[-corridor.extension, corridor.length]`` or the table, enter the start
    keep-out, or touch the target or stand is redrawn as a whole (at most ``max_tries``), so
    no early obstacle blocks the rest; so does one that enters the forearm's band.
    """
    cfg = config
    n = int(rng.integers(cfg.n_obstacles[0], cfg.n_obstacles[1] + 1))
    kinds = [str(k) for k in rng.choice(cfg.obstacle_kinds, size=n)]
    colours = [PALETTE[int(c)] for c in rng.permutation(len(PALETTE))[:n]]
    z0 = table.top
    for _ in range(cfg.max_tries):
        sides = rng.choice([-1.0, 1.0], size=n)
        clearance = rng.uniform(*cfg.clearance_range, size=n)
        yaws = rng.uniform(0.0, np.pi / 2, size=n)
        shapes = [
            draw_obstacle_shape(kinds[k], rng, cfg.sizes, np.zeros(2), z0, yaws[k])
            for k in range(n)
        ]
        r_fp = np.array(
            [Body("", "", 0, parts, (0, 0, 0, 1)).footprint_radius for parts, _ in shapes]
        )
        s = np.empty(n)
        for side in (-1.0, 1.0):
            ks = np.flatnonzero(sides == side)
            if len(ks) == 0:
                continue
            steps = (
                r_fp[ks[:-1]]
                + r_fp[ks[1:]]
                + cfg.min_gap
                + rng.uniform(*cfg.along_gap, len(ks) - 1)
            )
            s[ks] = rng.uniform(*cfg.along_range) + np.concatenate([[0.0], np.cumsum(steps)])
        if np.any(s > cfg.corridor.length):
            continue
        offset = cfg.corridor.half_width + clearance + r_fp
        xy = (
            np.asarray(grasp.point)[:2]
            - s[:, None] * grasp.approach[:2]
            + (sides * offset)[:, None] * grasp.lateral[:2]
        )
        bodies = tuple(
            Body(
                f"obstacle_{k}",
                kinds[k],
                FIRST_OBSTACLE_LABEL + k,
                _moved(shapes[k][0], xy[k]),
                colours[k],
                shapes[k][1],
            )
            for k in range(n)
        )
        others = (*fixed, *bodies)
        out = keepout_distance(xy, cfg) - r_fp >= cfg.start_keepout_radius
        out &= forearm_keepout_distance(xy, grasp, cfg) - r_fp >= cfg.forearm_keepout_radius
        ok = bool(np.all(out)) and all(_on_table(b, table, cfg.table_margin) for b in bodies)
        ok = ok and all(
            horizontal_gap(b, o) >= cfg.min_gap for b in bodies for o in others if o is not b
        )
        if ok:
            return bodies
    raise RuntimeError(
        f"could not place {n} obstacles ({kinds}) beside the corridor of grasp {grasp} in "
        f"{cfg.max_tries} tries: lengthen corridor.length, narrow along_range / along_gap, lower "
        "n_obstacles, move target_xy away from the table edge or raise max_tries"
    )


def draw_scene(seed: int, index: int, config: ClutterConfig, world: WorldConfig) -> ClutterScene:
    """Scene ``index`` of the experiment with seed ``seed`` (its own generator, module doc).

    ``world``: the world the scene will be built in (its table, target cylinder and
    ``grasp_gap``)."""
    cfg = config
    wc = world
    if not 0 <= index < cfg.n_scenes:
        raise IndexError(f"scene index {index} outside [0, {cfg.n_scenes})")
    ss = np.random.SeedSequence(seed).spawn(cfg.n_scenes)[index]
    rng = np.random.default_rng(ss)
    table = table_body(wc)
    sx, sy, sz = cfg.stand_size
    xy = np.asarray(cfg.target_xy) + rng.uniform(-cfg.target_xy_jitter, cfg.target_xy_jitter, 2)
    stand = Body(
        "stand",
        "stand",
        STAND_LABEL,
        (Part("box", (xy[0], xy[1], table.top + sz / 2), (sx, sy, sz)),),
        cfg.stand_rgba,
    )
    tc = wc.target
    target_xyz = np.array([xy[0], xy[1], stand.top + tc.height / 2])
    target = Body(
        "target",
        "target",
        TARGET_LABEL,
        (Part("cylinder", tuple(target_xyz), (tc.radius, tc.radius, tc.height)),),
        tc.rgba,
        tc.mass,
    )
    grasp = draw_grasp(index, rng, cfg, target_xyz, wc)
    obstacles = draw_obstacles(rng, cfg, grasp, (target, stand), table)
    return ClutterScene(
        index,
        seed,
        grasp,
        (target, stand, table, *obstacles),
        cfg.corridor,
    )


def draw_scenes(seed: int, config: ClutterConfig, world: WorldConfig) -> tuple[ClutterScene, ...]:
    """All ``n_scenes`` scenes of seed ``seed``: the same for every method."""
    return tuple(draw_scene(seed, i, config, world) for i in range(config.n_scenes))
