"""The occupancy grid with the smallest frame's clearance, the front-end route on it, and the
bucket index of the raw points.

Front end: a grid search (A*, or breadth-first where A* would flood dead ends:
:func:`find_route`) over the cells whose centre is at least the smallest frame's radius + margin
from every raw point, then a greedy line-of-sight shortcut.  A grid search rather than OMPL's
RRT* (whose wheel installs here): it is
deterministic (the same map gives the same route, so plans repeat bit for bit), complete at the
grid's resolution (no passage is an answer, with the place where the search stopped), and its
cost is bounded by the grid, which the memory cap checks before anything is allocated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.errors import MapInputError, NoPassageError
from morphquad.maps.spec import MapSpec

BYTES_PER_CELL = 7
"""The grid (1 byte) and the route search's work arrays (6 bytes: A*'s cost, state and parent,
shared with the breadth-first step counts) per cell."""
ASTAR_BUDGET = 40
"""A* may close this many cells per cell of the straight start-goal distance (at least 500 cells
of it) before the breadth-first search takes over (:func:`find_route`; 0: breadth-first only)."""
BUCKET_M = 0.5
"""Edge of the raw points' index buckets, m."""


@dataclass(frozen=True)
class Grid:
    """Cells blocked for a ball of ``radius_m`` (its centre within it of a raw point or of the
    bounds' faces; the outermost layer always).

    Attributes
    ----------
    origin_m : (3,)  the low corner of the bounds
    voxel_m : float
    shape : (nx, ny, nz)
    blocked : (nx * ny * nz,) uint8, C order
    radius_m : float
    """

    origin_m: np.ndarray
    voxel_m: float
    shape: tuple[int, int, int]
    blocked: np.ndarray
    radius_m: float

    def cell_of(self, point_m: np.ndarray) -> np.ndarray:
        """The (i, j, k) cell holding ``point_m`` (3,), clipped to the grid."""
        c = np.floor((np.asarray(point_m) - self.origin_m) / self.voxel_m).astype(np.int64)
        return np.clip(c, 0, np.array(self.shape) - 1)

    def centre_of(self, cells: np.ndarray) -> np.ndarray:
        """World centres of cells (k, 3), m."""
        return self.origin_m + (np.asarray(cells, dtype=float) + 0.5) * self.voxel_m


def grid_shape(spec: MapSpec) -> tuple[int, int, int]:
    """Cells along x, y, z covering the bounds at ``spec.voxel_m``."""
    n = np.ceil(spec.extent_m / spec.voxel_m - 1e-9).astype(np.int64)
    return int(max(n[0], 1)), int(max(n[1], 1)), int(max(n[2], 1))


def check_grid_size(spec: MapSpec, source: str) -> tuple[int, int, int]:
    """The grid's shape, or :class:`MapInputError` naming the memory it would need above the cap."""
    shape = grid_shape(spec)
    cells = shape[0] * shape[1] * shape[2]
    need = cells * BYTES_PER_CELL
    if need > spec.max_grid_bytes:
        ext = " x ".join(f"{e:g}" for e in spec.extent_m)
        coarser = spec.voxel_m * (need / spec.max_grid_bytes) ** (1 / 3)
        raise MapInputError(
            f"{source}: map.voxel_m: a {spec.voxel_m:g} m grid over {ext} m is {shape[0]} x {shape[1]} x {shape[2]} "
            f"= {cells:.3g} cells and would need {need / 2**20:.0f} MiB with the route search, above the cap of "
            f"{spec.max_grid_bytes / 2**20:.0f} MiB (map.max_grid_mb): use voxel_m >= {coarser:.3g} m, smaller "
            "bounds_m or a larger max_grid_mb"
        )
    return shape


def clearance_grid(spec: MapSpec, radius_m: float, source: str) -> Grid:
    """The cells whose centre lies within ``radius_m`` of a raw point or of the bounds, blocked."""
    from morphquad.maps.kernels import mark_clearance

    shape = check_grid_size(spec, source)
    blocked = np.zeros(shape[0] * shape[1] * shape[2], dtype=np.uint8)
    origin = np.ascontiguousarray(spec.bounds_m[0], dtype=np.float64)
    mark_clearance(spec.points_m, origin, float(spec.voxel_m), *shape, float(radius_m), blocked)
    return Grid(origin, float(spec.voxel_m), shape, blocked, float(radius_m))


@dataclass(frozen=True)
class Route:
    """The front end's route: shortcut waypoints from start to goal, (k, 3) m, and its search."""

    points_m: np.ndarray
    explored_cells: int
    grid_cells: int


def find_route(grid: Grid, start_m: np.ndarray, goal_m: np.ndarray, *, astar_budget: float = ASTAR_BUDGET) -> Route:
    """A short grid path from ``start_m`` to ``goal_m`` through free cells, shortcut by line of
    sight; the exact start and goal replace their cells' centres.

    First A* with the octile heuristic (the shortest grid path), while it has closed fewer than
    ``astar_budget`` times the straight distance in cells (taken as at least 500); where
    obstacles leave dead ends in front of the goal (a rigid frame zig-zagging through
    ``forest``'s rows) A* floods them at several microseconds a cell, so past the budget a
    breadth-first pass from the goal counts every cell's steps (each cell once, no priority
    queue) and the path descends those counts from the start (the fewest steps).

    Raises
    ------
    NoPassageError
        No free path, naming the cell nearest the goal that a search from the start reached.
    """
    from morphquad.maps.kernels import astar, bfs_steps, descend, shortcut

    n = grid.blocked.size
    s, t = grid.cell_of(start_m), grid.cell_of(goal_m)
    blocked = grid.blocked.copy()  # the endpoints were checked exactly: their cells are free
    for c in (s, t):
        blocked[(c[0] * grid.shape[1] + c[1]) * grid.shape[2] + c[2]] = 0
    work = np.empty(6 * n, dtype=np.uint8)  # A*: cost | state | parent; breadth-first: steps
    g, state, parent = work[: 4 * n].view(np.float32), work[4 * n : 5 * n], work[5 * n :]
    budget = int(astar_budget * max(float(np.linalg.norm(t - s)), 500.0))
    status, path, visited = astar(blocked, *grid.shape, s, t, budget, state, parent, g)
    if status != 1:
        steps = work[: 2 * n].view(np.uint16)
        reached, _, visited = bfs_steps(blocked, *grid.shape, t, s, steps)
        if not reached:  # where could the start's side get? (a pass from the start, for the message)
            _, closest, visited = bfs_steps(blocked, *grid.shape, s, t, steps)
            at = grid.centre_of(closest[None, :])[0]
            left = float(np.linalg.norm(at - np.asarray(goal_m)))
            raise NoPassageError(
                (float(at[0]), float(at[1]), float(at[2])),
                f"no passage for the smallest frame (a ball of radius {grid.radius_m:.3f} m on a {grid.voxel_m:g} m "
                f"grid): the route search from the start stopped at ({at[0]:.2f}, {at[1]:.2f}, {at[2]:.2f}) m, "
                f"{left:.2f} m from the goal, after visiting {visited} of {n} cells",
            )
        path = descend(blocked, *grid.shape, s, t, steps)
    del work
    keep = shortcut(blocked, *grid.shape, path)
    pts = grid.centre_of(path[keep])
    pts[0], pts[-1] = start_m, goal_m
    return Route(pts, int(visited), int(n))


@dataclass(frozen=True)
class PointIndex:
    """The raw points sorted into cubic buckets of ``bucket_m`` (CSR: bucket b holds
    ``points[starts[b]:starts[b + 1]]``), for box and frame-distance queries."""

    points_m: np.ndarray
    starts: np.ndarray
    origin_m: np.ndarray
    bucket_m: float
    dims: np.ndarray

    @classmethod
    def build(cls, points_m: np.ndarray, bounds_m: np.ndarray, bucket_m: float = BUCKET_M) -> PointIndex:
        from morphquad.maps.kernels import bucket_keys

        lo = np.minimum(points_m.min(axis=0), bounds_m[0]) - 1e-9
        hi = np.maximum(points_m.max(axis=0), bounds_m[1])
        dims = np.maximum(np.ceil((hi - lo) / bucket_m).astype(np.int64), 1)
        keys = bucket_keys(points_m, lo, float(bucket_m), dims)
        order = np.argsort(keys, kind="stable")
        counts = np.bincount(keys, minlength=int(np.prod(dims)))
        starts = np.zeros(len(counts) + 1, dtype=np.int64)
        np.cumsum(counts, out=starts[1:])
        return cls(np.ascontiguousarray(points_m[order]), starts, lo, float(bucket_m), dims)

    def in_box(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The points inside the box [lo, hi], (m, 3)."""
        from morphquad.maps.kernels import points_in_box

        return points_in_box(
            self.points_m,
            self.starts,
            self.origin_m,
            self.bucket_m,
            self.dims,
            np.asarray(lo, float),
            np.asarray(hi, float),
        )

    def nearest_distance(self, point_m: np.ndarray, reach_m: float) -> float:
        """Distance from ``point_m`` to the nearest point, or ``reach_m`` if none is nearer."""
        d, _ = self.frame_distance(
            np.asarray(point_m, float)[None, :], np.array([[0.0, 0.0, 1.0]]), np.zeros(1), 0.0, reach_m
        )
        return float(d[0])

    def frame_distance(self, centre_m, normal, radius_m, half_thickness_m: float, reach_m: float):
        """:func:`~morphquad.maps.kernels.frame_distances` over these points: (distance (T,), nearest (T, 3))."""
        from morphquad.maps.kernels import frame_distances

        return frame_distances(
            self.points_m,
            self.starts,
            self.origin_m,
            self.bucket_m,
            self.dims,
            np.ascontiguousarray(centre_m, dtype=np.float64),
            np.ascontiguousarray(normal, dtype=np.float64),
            np.ascontiguousarray(radius_m, dtype=np.float64),
            float(half_thickness_m),
            float(reach_m),
        )


def check_endpoint(
    spec: MapSpec, index: PointIndex, point_m: np.ndarray, field: str, radius_m: float, source: str
) -> None:
    """:class:`MapInputError` naming ``field`` when ``point_m`` is outside the bounds, inside a
    solid obstacle, or nearer than ``radius_m`` (the smallest frame + margin) to a raw point."""
    from morphquad.maps.primitives import first_containing

    p = np.asarray(point_m, dtype=float)
    where = f"{source}: {field} ({p[0]:g}, {p[1]:g}, {p[2]:g}) m"
    lo, hi = spec.bounds_m
    room = float(min((p - lo).min(), (hi - p).min()))
    if room < radius_m:
        what = "outside the bounds" if room < 0 else f"{room:.3f} m from the bounds' faces"
        raise MapInputError(f"{where} is {what}; the smallest frame needs {radius_m:.3f} m (map.bounds_m)")
    k = first_containing(spec.obstacles, p)
    if k is not None:
        raise MapInputError(f"{where} lies inside obstacle {k} (map.obstacles.{k})")
    d = index.nearest_distance(p, radius_m + 1.0)
    if d < radius_m:
        raise MapInputError(
            f"{where} is {d:.3f} m from the nearest obstacle point; the smallest frame needs {radius_m:.3f} m"
        )


def ball_radius_m(arm_length_m: float, frame_margin_m: float, thickness_m: float, clearance_m: float) -> float:
    """Radius of the ball that holds the frame (disc ``arm + margin``, thickness) at any attitude,
    plus the clearance, m."""
    return math.hypot(arm_length_m + frame_margin_m, thickness_m / 2) + clearance_m
