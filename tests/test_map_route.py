"""The occupancy grid and the front-end route search against brute force: the clearance marking
against every cell's distance to every point, the route against 26-connected labelling
(a passage is found exactly when one exists) and against Dijkstra (the A* path is a shortest one),
on the whole grid, coarse to fine, and breadth-first."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from morphquad.errors import NoPassageError, OptionsError
from morphquad.maps import grid as grid_mod
from morphquad.maps.grid import Grid, clearance_grid, coarse_factor, find_route, grid_path
from morphquad.maps.grid_kernels import near_band, unpack
from morphquad.maps.spec import MapSpec

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MOVES = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)])


def pack(blocked: np.ndarray) -> np.ndarray:
    """A (nx, ny, nz) bool array as the grid's z-packed uint64 words."""
    nx, ny, nz = blocked.shape
    w = (nz + 63) // 64
    cols = np.zeros((nx * ny, 64 * w), dtype=bool)
    cols[:, :nz] = blocked.reshape(nx * ny, nz)
    return np.packbits(cols, axis=1, bitorder="little").view("<u8").reshape(-1).astype(np.uint64)


def make_grid(blocked: np.ndarray, radius_cells: float = 1.0) -> Grid:
    return Grid(np.zeros(3), 1.0, tuple(int(n) for n in blocked.shape), pack(blocked), float(radius_cells))


def free_graph(free: np.ndarray, near: np.ndarray | None = None, near_cost: float = 1.0):
    """The 26-connected graph of the free cells (csr, weights 1, sqrt 2, sqrt 3, times
    ``near_cost`` into a cell of ``near``), C-order ids."""
    shape = free.shape
    ids = np.arange(free.size).reshape(shape)
    rows, cols, w = [], [], []
    for m in MOVES:
        src = tuple(slice(max(0, -d), n - max(0, d)) for d, n in zip(m, shape))
        dst = tuple(slice(max(0, d), n - max(0, -d)) for d, n in zip(m, shape))
        ok = free[src] & free[dst]
        rows.append(ids[src][ok])
        cols.append(ids[dst][ok])
        step = np.full(ok.sum(), math.sqrt(np.abs(m).sum()))
        if near is not None:
            step = np.where(near[dst][ok], step * near_cost, step)
        w.append(step)
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    return coo_matrix((v, (r, c)), shape=(free.size, free.size)).tocsr()


def check_path(path: np.ndarray, free: np.ndarray, s, t) -> float:
    """The path is free cells, 26-connected, from s to t; returns its length in voxels."""
    np.testing.assert_array_equal(path[0], s)
    np.testing.assert_array_equal(path[-1], t)
    assert free[tuple(path[1:-1].T)].all()
    steps = np.abs(np.diff(path, axis=0))
    assert (steps.max(axis=1) == 1).all()
    return float(np.sqrt((steps**2).sum(axis=1)).sum())


@st.composite
def grids(draw, max_n=12):
    shape = tuple(draw(st.integers(2, max_n)) for _ in range(3))
    density = draw(st.floats(0.0, 0.6))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < density
    s = tuple(int(rng.integers(n)) for n in shape)
    t = tuple(int(rng.integers(n)) for n in shape)
    return blocked, np.array(s), np.array(t)


def reachable(blocked, s, t) -> bool:
    free = ~blocked
    free[tuple(s)] = free[tuple(t)] = True
    labels, _ = ndimage.label(free, structure=np.ones((3, 3, 3)))
    return labels[tuple(s)] == labels[tuple(t)]


def shortest(blocked, s, t) -> float:
    free = ~blocked
    free[tuple(s)] = free[tuple(t)] = True
    ids = np.ravel_multi_index
    d = dijkstra(free_graph(free), indices=ids(tuple(s), blocked.shape))
    return float(d[ids(tuple(t), blocked.shape)])


def searched(case, g: Grid | None = None, **kw):
    """The search's path (checked: free cells, 26-connected, s to t) and the free cells (the
    endpoints free); the path is None where no passage exists, after checking that the search
    says so, naming where it stopped."""
    blocked, s, t = case
    free = ~blocked
    free[tuple(s)] = free[tuple(t)] = True
    g = make_grid(blocked) if g is None else g
    if not reachable(blocked, s, t):
        with pytest.raises(NoPassageError, match="stopped at"):
            grid_path(g, s, t, **kw)
        return None, free
    path, _ = grid_path(g, s, t, **kw)
    check_path(path, free, s, t)
    return path, free


@SETTINGS
@given(grids())
def test_astar_finds_a_shortest_path_exactly_when_one_exists(case):
    blocked, s, t = case
    assert coarse_factor(make_grid(blocked)) == 1
    path, free = searched(case)
    if path is not None:
        length = check_path(path, free, s, t)
        assert length == pytest.approx(shortest(blocked, s, t), rel=1e-3, abs=1e-9)  # integer costs: 2e-4 a move


@SETTINGS
@given(grids(max_n=16), st.sampled_from([1.0, 3.0, 5.0, 7.0]))
def test_coarse_to_fine_finds_a_path_exactly_when_one_exists(monkeypatch_case, radius_cells):
    blocked, s, t = monkeypatch_case
    g = make_grid(blocked, radius_cells)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(grid_mod, "COARSE_MIN_CELLS", 0)
        assert coarse_factor(g) == {1.0: 2, 3.0: 2, 5.0: 3, 7.0: 4}[radius_cells]
        path, free = searched(monkeypatch_case, g)
    if path is not None:
        assert check_path(path, free, s, t) >= shortest(blocked, s, t) * (1 - 1e-3) - 1e-9


@SETTINGS
@given(grids())
def test_breadth_first_finds_a_fewest_steps_path_exactly_when_one_exists(case):
    blocked, s, t = case
    path, free = searched(case, astar_budget=0)
    if path is None:
        return
    unit = free_graph(free)
    unit.data[:] = 1.0
    ids = np.ravel_multi_index
    fewest = dijkstra(unit, indices=ids(tuple(s), blocked.shape))[ids(tuple(t), blocked.shape)]
    assert len(path) - 1 == fewest


def test_a_wall_the_coarse_grid_joins_is_found_closed_by_the_fine_search():
    """A one-cell wall: the coarse blocks on either side hold free cells, so the coarse grid passes
    it; the tube has no path and the whole-grid search says where it stopped."""
    blocked = np.zeros((20, 9, 9), dtype=bool)
    blocked[9] = True
    g = make_grid(blocked, 1.0)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(grid_mod, "COARSE_MIN_CELLS", 0)
        with pytest.raises(NoPassageError) as err:
            grid_path(g, np.array([2, 4, 4]), np.array([17, 4, 4]))
        assert err.value.stopped_at_m[0] == pytest.approx(8.5)  # the last free cells before the wall
        blocked[9, 6, 6] = False  # one hole: found, through it
        path, _ = grid_path(make_grid(blocked, 1.0), np.array([2, 4, 4]), np.array([17, 4, 4]))
    assert [6, 6] in path[path[:, 0] == 9][:, 1:].tolist()


@st.composite
def clouds(draw):
    voxel = draw(st.floats(0.05, 0.4))
    shape = np.array([draw(st.integers(1, 10)) for _ in range(3)])
    shape[2] = draw(st.sampled_from([int(shape[2]), 63, 64, 65, 130]))  # columns of one to three words
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    lo = rng.normal(size=3)
    hi = lo + shape * voxel
    pts = lo + rng.uniform(-0.2, 1.2, size=(draw(st.integers(1, 25)), 3)) * (hi - lo)
    radius = draw(st.floats(0.01, 3.0)) * voxel
    return MapSpec(points_m=pts, bounds_m=np.array([lo, hi]), voxel_m=voxel, spacing_m=voxel / 2), radius


@SETTINGS
@given(clouds())
def test_clearance_grid_equals_brute_force_dilation(case):
    spec, radius = case
    g = clearance_grid(spec, radius, "t")
    cells = np.stack(np.meshgrid(*(np.arange(n) for n in g.shape), indexing="ij"), -1).reshape(-1, 3)
    c = g.centre_of(cells)
    d = np.sqrt(((c[:, None, :] - spec.points_m[None]) ** 2).sum(-1)).min(axis=1)
    top = g.origin_m + np.array(g.shape) * g.voxel_m
    face = np.minimum(c - g.origin_m, top - c).min(axis=1)
    outer = (cells == 0).any(axis=1) | (cells == np.array(g.shape) - 1).any(axis=1)
    want = (d <= radius) | (face < radius) | outer
    got = g.blocked.astype(bool)
    tie = (np.abs(d - radius) < 1e-9) | (np.abs(face - radius) < 1e-9)
    np.testing.assert_array_equal(got[~tie], want[~tie])


def ball(reach: float) -> np.ndarray:
    p = int(math.floor(reach + 1e-9))
    o = np.arange(-p, p + 1)
    d2 = o[:, None, None] ** 2 + o[None, :, None] ** 2 + o[None, None, :] ** 2
    return d2 <= reach * reach + 1e-9


@SETTINGS
@given(grids(max_n=10), st.sampled_from([63, 64, 65, 130]), st.floats(0.0, 4.0))
def test_near_band_is_the_grid_dilated_by_a_ball(case, nz, reach):
    blocked, _, _ = case
    rng = np.random.default_rng(int(blocked.sum()))
    blocked = rng.random((blocked.shape[0], blocked.shape[1], nz)) < 0.02
    got = unpack(near_band(pack(blocked), *blocked.shape, reach), *blocked.shape).reshape(blocked.shape)
    want = ndimage.binary_dilation(blocked, structure=ball(reach)) | blocked
    np.testing.assert_array_equal(got.astype(bool), want)


@SETTINGS
@given(grids(), st.floats(0.0, 0.5), st.sampled_from([1.5, 4.0, 16.0]))
def test_astar_with_a_near_band_finds_a_cheapest_path_exactly_when_one_exists(case, density, cost):
    """Steps into the band cost ``cost`` times more: the path's cost is Dijkstra's on those weights
    (a passage inside the band is still found)."""
    blocked, s, t = case
    rng = np.random.default_rng(int(blocked.size + blocked.sum()))
    near = rng.random(blocked.shape) < density
    path, free = searched(case, near=pack(near), near_cost=cost)
    if path is None:
        return
    steps = np.sqrt((np.diff(path, axis=0) ** 2).sum(axis=1))
    got = float((steps * np.where(near[tuple(path[1:].T)], cost, 1.0)).sum())
    ids = np.ravel_multi_index
    want = dijkstra(free_graph(free, near, cost), indices=ids(tuple(s), blocked.shape))[ids(tuple(t), blocked.shape)]
    assert got == pytest.approx(want, rel=1e-3)


def _pillar_map() -> MapSpec:
    z = np.arange(0.0, 2.01, 0.02)
    pts = np.column_stack([np.full_like(z, 3.0), np.full_like(z, 3.0), z])
    return MapSpec(points_m=pts, bounds_m=np.array([[0.0, 0.0, 0.0], [6.0, 6.0, 2.0]]), voxel_m=0.1, spacing_m=0.02)


def _nearest_to_axis(route: np.ndarray) -> float:
    u = np.linspace(0.0, 1.0, 200)[:, None, None]
    seg = route[None, :-1] + u * (route[None, 1:] - route[None, :-1])
    return float(np.hypot(seg[..., 0] - 3.0, seg[..., 1] - 3.0).min())


def test_the_route_keeps_the_pad_from_an_obstacle_it_can_go_round():
    """A pillar on the straight line: the shortest route grazes the ball's radius, the padded one
    keeps (nearly: the grid's half diagonal) the pad more, shortcut included."""
    spec = _pillar_map()
    g = clearance_grid(spec, 0.2, "t")
    start, goal = np.array([0.5, 3.0, 1.0]), np.array([5.5, 3.0, 1.0])
    tight = find_route(g, start, goal, pad_m=0.0).points_m
    padded = find_route(g, start, goal, pad_m=0.5).points_m
    assert 0.2 - 0.1 <= _nearest_to_axis(tight) < 0.35
    assert _nearest_to_axis(padded) >= 0.2 + 0.5 - 0.1
    np.testing.assert_array_equal(padded[[0, -1]], [start, goal])


def test_a_bad_route_pad_is_refused():
    g = clearance_grid(_pillar_map(), 0.2, "t")
    with pytest.raises(OptionsError, match="pad_m"):
        find_route(g, np.array([0.5, 3.0, 1.0]), np.array([5.5, 3.0, 1.0]), pad_m=-0.1)
