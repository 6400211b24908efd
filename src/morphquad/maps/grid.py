"""The occupancy grid with the smallest frame's clearance, the front-end route on it, and the
bucket index of the raw points.

Front end: A* (coarse to fine on a large grid, :func:`find_route`) over the cells whose centre
is at least the smallest frame's radius + margin from every raw point, then a greedy
line-of-sight shortcut; a step nearer than the frame's ball + :data:`ROUTE_PAD_M` to an
obstacle costs :data:`ROUTE_NEAR_COST` times more, so the route keeps to the middle of a wide
passage and still threads a narrow one.  A grid search rather than OMPL's RRT* (whose wheel installs here): it is
deterministic (the same map gives the same route, so plans repeat bit for bit), complete at the
grid's resolution (no passage is an answer, with the place where the search stopped), and its
cost is bounded by the grid, which the memory cap checks before anything is allocated.  The grid
is bit-packed (:mod:`morphquad.maps.grid_kernels`), so a 10^8-cell map takes 12.5 MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.errors import MapInputError, NoPassageError, OptionsError
from morphquad.maps.spec import MapSpec

ASTAR_BUDGET = math.inf
"""A* may close this many cells per cell of the straight start-goal distance (at least 500 cells
of it) at each level before the breadth-first search takes over (:func:`find_route`; 0:
breadth-first only)."""
NO_BAND = np.zeros(0, dtype=np.uint64)
NO_BAND.flags.writeable = False
"""An empty near band (every step at its plain cost)."""
BUCKET_M = 0.5
"""Edge of the raw points' index buckets, m."""
ROUTE_PAD_M = 0.3
"""The route keeps this much more than the frame's ball from the obstacles where the detour is
worth it (:func:`find_route`), m."""
ROUTE_NEAR_COST = 2.0
"""Step cost, per voxel, of the route inside the ``ROUTE_PAD_M`` band (1 outside it)."""
COARSE_MIN_CELLS = 1 << 21
"""Grids of at least this many cells are searched coarse first (:func:`coarse_factor`)."""


@dataclass(frozen=True)
class Grid:
    """Cells blocked for a ball of ``radius_m`` (its centre within it of a raw point or of the
    bounds' faces; the outermost layer always), bit-packed along z
    (:mod:`morphquad.maps.grid_kernels`).

    Attributes
    ----------
    origin_m : (3,)  the low corner of the bounds
    voxel_m : float
    shape : (nx, ny, nz)
    bits : (nx * ny * ceil(nz / 64),) uint64, a set bit a blocked cell
    radius_m : float
    """

    origin_m: np.ndarray
    voxel_m: float
    shape: tuple[int, int, int]
    bits: np.ndarray
    radius_m: float

    @property
    def cells(self) -> int:
        """Number of cells."""
        return self.shape[0] * self.shape[1] * self.shape[2]

    @property
    def blocked(self) -> np.ndarray:
        """The grid as (nx * ny * nz,) uint8 in C order, 1 where blocked (a copy)."""
        from morphquad.maps.grid_kernels import unpack

        return unpack(self.bits, *self.shape)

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


def search_bytes(shape: tuple[int, int, int]) -> int:
    """Memory the grid and its route search take at most, bytes: the bit-packed grid and four
    more of its size for the near band (1/8 byte a cell each), and the larger of the A* work
    and a breadth-first fallback's step counts (2 bytes a cell).  A* takes 5 bytes a searched
    cell and 1 for its open list, on the whole grid below :data:`COARSE_MIN_CELLS`; above, on a
    grid at least 8 times coarser, with the tube's block ids (4 more bytes a coarse cell)."""
    cells = shape[0] * shape[1] * shape[2]
    bits = 8 * shape[0] * shape[1] * ((shape[2] + 63) // 64)
    astar = 6 * cells if cells < COARSE_MIN_CELLS else 10 * -(-cells // 8)
    return 5 * bits + max(astar, 2 * cells) + (1 << 20)  # + the open lists' and queues' first blocks


def check_grid_size(spec: MapSpec, source: str) -> tuple[int, int, int]:
    """The grid's shape, or :class:`MapInputError` naming the memory it would need above the cap."""
    shape = grid_shape(spec)
    cells = shape[0] * shape[1] * shape[2]
    need = search_bytes(shape)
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
    from morphquad.maps.grid_kernels import mark_bounds, mark_points, words_per_column

    shape = check_grid_size(spec, source)
    bits = np.zeros(shape[0] * shape[1] * words_per_column(shape[2]), dtype=np.uint64)
    origin = np.ascontiguousarray(spec.bounds_m[0], dtype=np.float64)
    mark_points(
        np.ascontiguousarray(spec.points_m, dtype=np.float64),
        origin,
        float(spec.voxel_m),
        *shape,
        float(radius_m),
        bits,
    )
    rv = radius_m / spec.voxel_m
    mark_bounds(*shape, max(1, int(math.ceil(rv - 0.5 - 1e-12))), bits)  # centres at (q + 0.5) voxel from a face
    return Grid(origin, float(spec.voxel_m), shape, bits, float(radius_m))


@dataclass(frozen=True)
class Route:
    """The front end's route: shortcut waypoints from start to goal, (k, 3) m, and its search
    (cells closed at every level of it, of the grid's)."""

    points_m: np.ndarray
    explored_cells: int
    grid_cells: int


def coarse_factor(grid: Grid) -> int:
    """The block edge, in cells, of the coarse grid a search starts on (1: none).

    Grids below :data:`COARSE_MIN_CELLS` are searched directly.  Otherwise the largest factor
    (2 to 4) whose neighbouring blocks' free cells are less than the ball's diameter apart, so
    that the coarse grid does not join the two sides of a thin wall (a joined pair only costs a
    second search, see :func:`find_route`)."""
    if grid.cells < COARSE_MIN_CELLS:
        return 1
    f = int(math.floor((2.0 * grid.radius_m / grid.voxel_m / math.sqrt(3.0) + 1.0) / 2.0))
    return min(max(f, 2), 4)


def find_route(
    grid: Grid,
    start_m: np.ndarray,
    goal_m: np.ndarray,
    *,
    astar_budget: float = ASTAR_BUDGET,
    pad_m: float = ROUTE_PAD_M,
    near_cost: float = ROUTE_NEAR_COST,
) -> Route:
    """A short grid path from ``start_m`` to ``goal_m`` through free cells (:func:`grid_path`),
    shortcut by line of sight; the exact start and goal replace their cells' centres.

    Steps into the cells whose centre lies within ``pad_m`` of a blocked cell's (the *near*
    band, :func:`~morphquad.maps.grid_kernels.near_band`) cost ``near_cost`` times more, and a
    shortcut runs no longer through the band than the path it replaces (plus half a voxel):
    the route keeps ``pad_m`` more from the obstacles where that costs less than ``near_cost``
    times the length it would run near them.  ``pad_m = 0`` or ``near_cost = 1``: the shortest
    grid path.

    Raises
    ------
    NoPassageError
        No free path, naming the cell nearest the goal that a search from the start reached.
    OptionsError
        ``pad_m`` outside [0, 5] m or ``near_cost`` outside [1, 16].
    """
    from morphquad.maps.grid_kernels import near_band
    from morphquad.maps.route_kernels import shortcut

    if not (0.0 <= pad_m <= 5.0 and 1.0 <= near_cost <= 16.0):
        raise OptionsError(f"route pad_m must be in [0, 5] m and near_cost in [1, 16], got {pad_m}, {near_cost}")
    near = NO_BAND
    if pad_m > 0 and near_cost > 1:
        near = near_band(grid.bits, *grid.shape, pad_m / grid.voxel_m)
    s, t = grid.cell_of(start_m), grid.cell_of(goal_m)
    path, explored = grid_path(grid, s, t, astar_budget=astar_budget, near=near, near_cost=near_cost)
    keep = shortcut(grid.bits, near, *grid.shape, path, 0.5)
    pts = grid.centre_of(path[keep])
    pts[0], pts[-1] = start_m, goal_m
    return Route(pts, int(explored), grid.cells)


def grid_path(
    grid: Grid,
    s: np.ndarray,
    t: np.ndarray,
    *,
    astar_budget: float = ASTAR_BUDGET,
    near: np.ndarray | None = None,
    near_cost: float = 1.0,
) -> tuple[np.ndarray, int]:
    """A 26-connected path of free cells from cell ``s`` to cell ``t`` (3,) (both count as free),
    (k, 3) int64, and the number of cells the searches closed or visited.

    A* with the octile heuristic gives the shortest grid path, a move into a cell set in
    ``near`` (bit-packed as the grid) costing ``near_cost`` times more.  On a large grid
    (:func:`coarse_factor` ``f > 1``) it runs first on the grid ``f`` times coarser whose block is
    free when any of its cells is (every fine path has a coarse one: no coarse path, no passage),
    then on the cells of the blocks within one block of the coarse path: the shortest path in that
    tube.  Where the tube holds none (the coarse grid joined two cells a wall parts), or A* closes
    more than ``astar_budget`` times the straight distance in cells (taken as at least 500) at a
    level, a breadth-first pass from the goal over the whole grid counts every cell's steps and
    the path descends those counts from the start (the fewest steps; ``astar_budget=0``: only
    this).

    Raises
    ------
    NoPassageError
        No free path, naming the cell nearest the goal that a search from the start reached.
    """
    from morphquad.maps.route_kernels import STEP_COSTS

    budget = _budget(astar_budget, s, t)
    band = NO_BAND if near is None else near
    plain = _move_costs(STEP_COSTS, 1.0)
    costs = _move_costs(STEP_COSTS, near_cost) if band.size else plain
    path, explored = None, 0
    if budget > 0:
        path, explored = _astar_route(grid, s, t, budget, band, costs)
    if path is None:
        path, visited = _bfs_route(grid, s, t)
        explored += visited
    return path, explored


def _budget(astar_budget: float, s: np.ndarray, t: np.ndarray) -> int:
    if astar_budget <= 0:
        return 0
    cells = astar_budget * max(float(np.linalg.norm(t - s)), 500.0)
    return int(min(cells, 2**62))


def _move_costs(step_costs: tuple[int, int, int], factor: float) -> np.ndarray:
    """The 26 moves' integer costs (route_kernels.neighbours' order), times ``factor``."""
    from morphquad.maps.route_kernels import neighbours

    off, _ = neighbours()
    kind = np.abs(off).sum(axis=1) - 1
    return np.round(np.asarray(step_costs, dtype=float)[kind] * factor).astype(np.int64)


def _astar(bits, near, costs, shape, s, t, b, blockid, blockcell, budget, slots):
    """:func:`~morphquad.maps.route_kernels.astar` with work arrays for ``slots`` cells (5 bytes
    a slot, and an open list grown until it holds the search)."""
    from morphquad.maps.route_kernels import astar

    g, parent = np.empty(slots, dtype=np.int32), np.empty(slots, dtype=np.uint8)
    size = max(1 << 16, slots // 8)
    while True:
        pool = np.empty((2, size), dtype=np.int32)
        out = astar(bits, near, costs, *shape, s, t, b, blockid, blockcell, budget, g, parent, pool)
        if out[0] != -2:
            return out
        size *= 4


def _astar_route(
    grid: Grid, s: np.ndarray, t: np.ndarray, budget: int, near: np.ndarray, costs: np.ndarray
) -> tuple[np.ndarray | None, int]:
    """A* (coarse first on a large grid): the cell path, or None when the breadth-first search
    must decide; the cells closed.  Raises :class:`NoPassageError` when a search proves none."""
    from morphquad.maps.grid_kernels import coarsen, words_per_column
    from morphquad.maps.route_kernels import tube_blocks

    f = coarse_factor(grid)
    whole = np.zeros(1, dtype=np.int32), np.zeros(1, dtype=np.int64)  # no blocks: the whole grid
    if f == 1:
        status, path, closed, best = _astar(grid.bits, near, costs, grid.shape, s, t, 0, *whole, budget, grid.cells)
        if status == 0:
            raise _no_passage(grid, grid.centre_of(best[None, :])[0], t, closed, grid.cells, "")
        return (path if status == 1 else None), closed
    cbits, cx, cy, cz = coarsen(grid.bits, *grid.shape, f)
    cs, ct = s // f, t // f
    cw = words_per_column(cz)
    for c in (cs, ct):  # the endpoints' cells are free, so are their blocks
        cbits[(c[0] * cy + c[1]) * cw + (c[2] >> 6)] &= ~np.uint64(1 << int(c[2] & 63))
    cnear = coarsen(near, *grid.shape, f)[0] if near.size else NO_BAND  # every cell near (or blocked)
    status, cpath, closed, best = _astar(cbits, cnear, costs, (cx, cy, cz), cs, ct, 0, *whole, budget, cx * cy * cz)
    if status == 0:  # the coarse block's centre, inside the bounds
        at = np.minimum(grid.centre_of(best[None, :] * f + (f - 1) / 2)[0], grid.centre_of(np.array(grid.shape) - 1))
        raise _no_passage(grid, at, t, closed, cx * cy * cz, f" of its {f}x coarser grid")
    if status != 1:
        return None, closed
    del cbits, cnear
    blockid = np.full(cx * cy * cz, -1, dtype=np.int32)
    blockcell = tube_blocks(cpath, cx, cy, cz, 1, blockid)
    slots = len(blockcell) * f**3
    status, path, fine, _ = _astar(grid.bits, near, costs, grid.shape, s, t, f, blockid, blockcell, budget, slots)
    return (path if status == 1 else None), closed + fine


def _bfs_route(grid: Grid, s: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, int]:
    """The fewest-steps path by a breadth-first pass from the goal, and the cells it visited."""
    from morphquad.maps.route_kernels import bfs_steps, descend

    steps = np.empty(grid.cells, dtype=np.uint16)
    reached, _, visited = bfs_steps(grid.bits, *grid.shape, t, s, steps)
    if not reached:  # where could the start's side get? (a pass from the start, for the message)
        _, closest, visited = bfs_steps(grid.bits, *grid.shape, s, t, steps)
        raise _no_passage(grid, grid.centre_of(closest[None, :])[0], t, visited, grid.cells, "")
    return descend(grid.bits, *grid.shape, s, t, steps), visited


def _no_passage(grid: Grid, at: np.ndarray, t: np.ndarray, visited: int, cells: int, level: str) -> NoPassageError:
    left = float(np.linalg.norm(at - grid.centre_of(t[None, :])[0]))
    return NoPassageError(
        (float(at[0]), float(at[1]), float(at[2])),
        f"no passage for the smallest frame (a ball of radius {grid.radius_m:.3f} m on a {grid.voxel_m:g} m "
        f"grid): the route search from the start stopped at ({at[0]:.2f}, {at[1]:.2f}, {at[2]:.2f}) m, "
        f"{left:.2f} m from the goal, after visiting {visited} of the {cells} cells{level}",
    )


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
        from morphquad.maps.grid_kernels import bucket_sort, extent

        pts = np.ascontiguousarray(points_m, dtype=np.float64)
        p_lo, p_hi = extent(pts)
        lo = np.minimum(p_lo, bounds_m[0]) - 1e-9
        hi = np.maximum(p_hi, bounds_m[1])
        dims = np.maximum(np.ceil((hi - lo) / bucket_m).astype(np.int64), 1)
        pts, starts = bucket_sort(pts, lo, float(bucket_m), dims)
        return cls(pts, starts, lo, float(bucket_m), dims)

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
