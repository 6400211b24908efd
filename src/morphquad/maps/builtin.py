"""Seeded map generators: ``forest``, ``window-wall``, ``rubble``, ``pipe`` and ``perlin`` (the
built-in scenarios ``map-<kind>-<seed>``; descriptions in :mod:`morphquad.maps.kinds`).

The passages are sized for the ``morphing`` preset (arm 0.11-0.20 m, no frame margin) with the
maps' clearance of one point spacing (0.03 m) and the controller's 36 deg tilt bound:

- the contracted frame needs a round hole of radius 0.11 + 0.03 = 0.14 m, and the front end
  (a ball of that radius on a 0.05 m grid) finds gaps of 0.28 m + one voxel;
- the rigid 0.20 m frame needs 2 x 0.23 = 0.46 m level, and banked at 36 deg across a vertical
  gap ``2 x 0.23 cos 36 + 0.06 sin 36 = 0.41 m`` (with a zero rotor-plane thickness).

So ``forest``'s 0.34-0.40 m gaps and ``window-wall``'s round windows of radius 0.17-0.19 m
pass only contracted, its 0.43-0.45 m slots also banked rigid, and ``pipe``'s tube
(radius 0.185-0.20 m, the only way through two closed bulkheads) has no passage for the rigid
frame at all.  The same seed always gives the same map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from morphquad.maps.kinds import KINDS
from morphquad.maps.primitives import Box, Cylinder, Obstacle, Tube, Wall, Window

SPACING_M = 0.03
"""Surface sampling of the generated primitives (and so the maps' clearance), m."""


@dataclass(frozen=True, kw_only=True)
class GeneratedMap:
    """A generated map: primitives and/or raw points, bounds, start, goal, grid voxel.

    Attributes
    ----------
    obstacles : tuple of primitives (sampled at ``spacing_m``)
    points_m : (N, 3) raw points beyond the primitives (``perlin``'s noise surface)
    bounds_m : (2, 3) [low; high]
    start_m, goal_m : (3,)
    voxel_m, spacing_m : float
    """

    obstacles: tuple[Obstacle, ...]
    points_m: np.ndarray = field(repr=False)
    bounds_m: np.ndarray
    start_m: np.ndarray
    goal_m: np.ndarray
    voxel_m: float = 0.05
    spacing_m: float = SPACING_M


def _rng(kind: str, seed: int) -> np.random.Generator:
    code = list(KINDS).index(kind)
    return np.random.default_rng(np.random.SeedSequence([20260525, code, int(seed)]))


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    from morphquad.scenarios.geometry import rotation_from_rpy_deg

    return rotation_from_rpy_deg(np.degrees([roll, pitch, yaw]))


def forest(seed: int) -> GeneratedMap:
    """Five rows of trunks across a 24 x 12 x 3 m box (module docstring for the gap sizes)."""
    rng = _rng("forest", seed)
    width, height = 12.0, 3.0
    trunks: list[Obstacle] = []
    for row, x in enumerate((4.0, 7.5, 11.0, 14.5, 18.0)):
        wide_at = rng.uniform(0.8, 2.5) if row % 2 == 0 else width - rng.uniform(0.8, 2.5)
        y, xp, rp = -0.3, x, 0.15
        while y < width + 0.3:
            r = rng.uniform(0.08, 0.20)
            xc = x + rng.uniform(-0.1, 0.1)
            gap = rng.uniform(0.34, 0.40)
            if abs(y + gap / 2 - wide_at) < 0.7:  # this row's one wide gap
                gap = rng.uniform(0.9, 1.3)
            dy = math.sqrt(max((gap + r + rp) ** 2 - (xc - xp) ** 2, 0.0))
            y, xp, rp = y + dy, xc, r
            trunks.append(Cylinder(np.array([xc, y, 0.0]), float(r), height))
    return GeneratedMap(
        obstacles=tuple(trunks),
        points_m=np.zeros((0, 3)),
        bounds_m=np.array([[0.0, 0.0, 0.0], [24.0, width, height]]),
        start_m=np.array([1.0, width / 2, 1.5]),
        goal_m=np.array([23.0, width / 2, 1.5]),
    )


def window_wall(seed: int) -> GeneratedMap:
    """Four 0.15 m walls across a 20 x 8 x 4 m box, each with round windows near the straight
    line (contracted only), a slot (banked rigid too) and a wide window on alternating sides."""
    rng = _rng("window-wall", seed)
    width, height = 8.0, 4.0
    walls: list[Obstacle] = []
    for k, x in enumerate((4.0, 8.0, 12.0, 16.0)):
        side = -1.0 if k % 2 == 0 else 1.0
        windows: list[Window] = []
        for _ in range(2 + int(rng.integers(0, 2))):
            for _try in range(50):
                c = np.array([rng.uniform(-1.2, 1.2), rng.uniform(-0.7, 0.7)])
                if all(np.linalg.norm(c - w.center_m) > 0.6 for w in windows):
                    break
            windows.append(Window("circle", c, radius_m=float(rng.uniform(0.17, 0.19))))
        slot_c = np.array([-side * rng.uniform(2.2, 2.8), rng.uniform(-0.5, 0.5)])
        windows.append(Window("rectangle", slot_c, width_m=float(rng.uniform(0.43, 0.45)), height_m=1.2))
        wide_c = np.array([side * rng.uniform(2.8, 3.2), rng.uniform(-0.6, 0.6)])
        windows.append(Window("rectangle", wide_c, width_m=0.9, height_m=0.9))
        walls.append(
            Wall(np.array([x, width / 2, height / 2]), np.array([0.15, width, height]), np.eye(3), tuple(windows))
        )
    return GeneratedMap(
        obstacles=tuple(walls),
        points_m=np.zeros((0, 3)),
        bounds_m=np.array([[0.0, 0.0, 0.0], [20.0, width, height]]),
        start_m=np.array([1.0, width / 2, height / 2]),
        goal_m=np.array([19.0, width / 2, height / 2]),
    )


def pipe(seed: int) -> GeneratedMap:
    """Two closed bulkheads (x = 4 and 10 m) of a 14 x 6 x 4 m box joined by a bent tube."""
    rng = _rng("pipe", seed)
    width, height = 6.0, 4.0
    radius = float(rng.uniform(0.185, 0.20))
    a = np.array([4.0, rng.uniform(2.2, 3.8), rng.uniform(1.5, 2.5)])
    b = np.array([10.0, rng.uniform(2.2, 3.8), rng.uniform(1.5, 2.5)])
    bends = [a, a + [0.6, 0.0, 0.0]]
    for x in np.sort(rng.uniform(5.5, 8.5, int(rng.integers(1, 4)))):
        bends.append(np.array([x, rng.uniform(1.6, 4.4), rng.uniform(1.2, 2.8)]))
    bends += [b - [0.6, 0.0, 0.0], b]
    walls = tuple(
        Wall(
            np.array([m[0], width / 2, height / 2]),
            np.array([0.2, width, height]),
            np.eye(3),
            (Window("circle", np.array([m[1] - width / 2, m[2] - height / 2]), radius_m=radius),),
        )
        for m in (a, b)
    )
    return GeneratedMap(
        obstacles=(*walls, Tube(np.array(bends), radius)),
        points_m=np.zeros((0, 3)),
        bounds_m=np.array([[0.0, 0.0, 0.0], [14.0, width, height]]),
        start_m=np.array([1.0, width / 2, height / 2]),
        goal_m=np.array([13.0, width / 2, height / 2]),
        voxel_m=0.04,
    )


def rubble(seed: int) -> GeneratedMap:
    """Tilted slabs, lying pipes and low ceilings in a 20 x 10 x 3 m box (start and goal kept
    1 m clear)."""
    rng = _rng("rubble", seed)
    start, goal = np.array([1.0, 5.0, 1.0]), np.array([19.0, 5.0, 1.0])
    items: list[Obstacle] = []

    def clear(p: np.ndarray, reach: float) -> bool:
        return bool(min(np.linalg.norm(p - start), np.linalg.norm(p - goal)) > reach + 1.0)

    while len(items) < 10:  # collapsed slabs
        c = np.array([rng.uniform(3, 17), rng.uniform(0.5, 9.5), rng.uniform(0.3, 2.2)])
        size = np.array([rng.uniform(1.5, 3.0), rng.uniform(1.0, 2.5), 0.15])
        if clear(c, float(np.linalg.norm(size)) / 2):
            rot = _rpy(rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(0, math.pi))
            items.append(Box(c, size, rot))
    for _ in range(int(rng.integers(2, 4))):  # low ceilings
        c = np.array([rng.uniform(5, 15), rng.uniform(2, 8), rng.uniform(1.1, 1.6)])
        items.append(Box(c, np.array([rng.uniform(2, 3.5), rng.uniform(2, 3.5), 0.2]), _rot_z(rng.uniform(0, math.pi))))
    pipes = 0
    while pipes < int(rng.integers(4, 7)):  # lying pipes
        r = float(rng.uniform(0.15, 0.35))
        c = np.array([rng.uniform(3, 17), rng.uniform(1, 9), r])
        d = _rot_z(rng.uniform(0, math.pi))[:, 0] * rng.uniform(1.5, 3.0)
        if clear(c, float(np.linalg.norm(d))):
            items.append(Tube(np.array([c - d, c + d]), r))
            pipes += 1
    return GeneratedMap(
        obstacles=tuple(items),
        points_m=np.zeros((0, 3)),
        bounds_m=np.array([[0.0, 0.0, 0.0], [20.0, 10.0, 3.0]]),
        start_m=start,
        goal_m=goal,
    )


def value_noise(
    rng: np.random.Generator, shape: tuple[int, int, int], period_cells: tuple[float, float, float]
) -> np.ndarray:
    """Smooth 3-D value noise in [0, 1] on a grid of ``shape``: random lattice values every
    ``period_cells`` cells, interpolated with the smoothstep ``3t^2 - 2t^3``, (nx, ny, nz)."""
    lattice = [int(math.ceil(n / p)) + 2 for n, p in zip(shape, period_cells, strict=True)]
    values = rng.random(lattice)
    idx, frac = [], []
    for n, p in zip(shape, period_cells, strict=True):
        t = np.arange(n) / p
        i = np.floor(t).astype(np.int64)
        f = t - i
        idx.append(i)
        frac.append(f * f * (3 - 2 * f))
    ix, iy, iz = np.meshgrid(*idx, indexing="ij")
    fx, fy, fz = np.meshgrid(*frac, indexing="ij")
    out = np.zeros(shape)
    for dx in (0, 1):
        wx = fx if dx else 1 - fx
        for dy in (0, 1):
            wy = fy if dy else 1 - fy
            for dz in (0, 1):
                wz = fz if dz else 1 - fz
                out += wx * wy * wz * values[ix + dx, iy + dy, iz + dz]
    return out


def perlin(seed: int, *, size_m: tuple[float, float, float] = (50.0, 50.0, 5.0), cell_m: float = 0.2) -> GeneratedMap:
    """Thresholded 3-D value noise (two octaves, stretched along z into pillars and blobs) over
    ``size_m``, as the centres of the occupied ``cell_m`` cells on the free surface (a cloud of
    spacing ``cell_m``); start and goal at opposite corners, 1.5 m kept clear around them."""
    rng = _rng("perlin", seed)
    nx, ny, nz = (max(2, int(round(s / cell_m))) for s in size_m)
    shape = (nx, ny, nz)
    per = 4.0 / cell_m
    coarse = value_noise(rng, shape, (per, per, 2.5 * per))
    fine = value_noise(rng, shape, (per / 2.5, per / 2.5, per))
    noise = 0.65 * coarse + 0.35 * fine
    occ = noise > np.quantile(noise, 0.85)
    centres = [(np.arange(n) + 0.5) * cell_m for n in shape]
    start = np.array([2.0, 2.0, size_m[2] / 2])
    goal = np.array([size_m[0] - 2.0, size_m[1] - 2.0, size_m[2] / 2])
    for p in (start, goal):
        lo = np.maximum(((p - 1.5) / cell_m).astype(int), 0)
        hi = np.minimum(((p + 1.5) / cell_m).astype(int) + 1, shape)
        gx, gy, gz = np.meshgrid(*(c[a:b] for c, a, b in zip(centres, lo, hi, strict=True)), indexing="ij")
        near = (gx - p[0]) ** 2 + (gy - p[1]) ** 2 + (gz - p[2]) ** 2 <= 1.5**2
        occ[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] &= ~near
    padded = np.pad(occ, 1, constant_values=False)
    inner = padded[1:-1, 1:-1, 1:-1]
    surface = inner & ~(
        padded[:-2, 1:-1, 1:-1]
        & padded[2:, 1:-1, 1:-1]
        & padded[1:-1, :-2, 1:-1]
        & padded[1:-1, 2:, 1:-1]
        & padded[1:-1, 1:-1, :-2]
        & padded[1:-1, 1:-1, 2:]
    )
    ii = np.argwhere(surface)
    pts = (ii + 0.5) * cell_m
    return GeneratedMap(
        obstacles=(),
        points_m=pts,
        bounds_m=np.array([[0.0, 0.0, 0.0], list(size_m)]),
        start_m=start,
        goal_m=goal,
        voxel_m=cell_m,
        spacing_m=cell_m,
    )


GENERATORS = {"forest": forest, "window-wall": window_wall, "rubble": rubble, "pipe": pipe, "perlin": perlin}


def generate(kind: str, seed: int) -> GeneratedMap:
    """The map of ``kind`` (one of :func:`~morphquad.maps.kinds.builtin_kinds`) and ``seed``."""
    return GENERATORS[kind](int(seed))
