"""The map pipeline's front half: clearance grid, route, corridor (FIRI), their bad-input rules."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from morphquad.errors import MapInputError, NoPassageError
from morphquad.maps import primitives as pr
from morphquad.maps.corridor import Polytope, box_halfspaces, firi, mvie, shortcut, thin_points
from morphquad.maps.grid import PointIndex, ball_radius_m, clearance_grid, find_route
from morphquad.maps.pipeline import build_corridor
from morphquad.maps.spec import MapSpec
from morphquad.scenarios import load_scenario


def _wall_map(hole_radius: float, voxel: float = 0.05, **kw) -> MapSpec:
    """A 0.1 m wall across a 4 x 2 x 2 m box at x = 2 with one round hole at (2, 1, 1)."""
    wall = pr.Wall(
        np.array([2.0, 1.0, 1.0]),
        np.array([0.1, 2.0, 2.0]),
        np.eye(3),
        (pr.Window("circle", np.zeros(2), radius_m=hole_radius),),
    )
    pts = wall.surface_points(0.02)
    return MapSpec(
        points_m=pts,
        bounds_m=np.array([[0.0, 0.0, 0.0], [4.0, 2.0, 2.0]]),
        voxel_m=voxel,
        spacing_m=0.02,
        obstacles=(wall,),
        **kw,
    )


START, GOAL = np.array([0.5, 1.0, 1.0]), np.array([3.5, 1.0, 1.0])


def test_clearance_grid_blocks_exactly_the_cells_near_a_point_and_the_bounds():
    pts = np.array([[1.02, 0.97, 1.01]])
    spec = MapSpec(points_m=pts, bounds_m=np.array([[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]]), voxel_m=0.1, spacing_m=0.01)
    g = clearance_grid(spec, 0.25, "t")
    ii = np.stack(np.meshgrid(*(np.arange(n) for n in g.shape), indexing="ij"), -1).reshape(-1, 3)
    c = g.centre_of(ii)
    near = np.linalg.norm(c - pts[0], axis=1) <= 0.25
    wall = np.minimum(c - spec.bounds_m[0], spec.bounds_m[1] - c).min(axis=1) < 0.25
    np.testing.assert_array_equal(g.blocked.astype(bool), near | wall)


def test_route_goes_through_the_hole_with_the_frame_clearance():
    spec = _wall_map(0.30)
    index = PointIndex.build(spec.points_m, spec.bounds_m)
    g = clearance_grid(spec, 0.2, "t")
    route = find_route(g, START, GOAL)
    np.testing.assert_allclose(route.points_m[[0, -1]], [START, GOAL])
    dense = np.concatenate(
        [a + np.linspace(0, 1, 200)[:, None] * (b - a) for a, b in zip(route.points_m, route.points_m[1:])]
    )
    d = np.array([index.nearest_distance(p, 1.0) for p in dense])
    assert d.min() >= 0.2 - spec.voxel_m * np.sqrt(3) / 2
    at_wall = dense[np.argmin(np.abs(dense[:, 0] - 2.0))]
    assert np.hypot(at_wall[1] - 1.0, at_wall[2] - 1.0) < 0.30 - 0.2 + 0.05


def test_no_passage_names_where_the_search_stopped():
    spec = _wall_map(0.15)
    g = clearance_grid(spec, 0.2, "t")
    with pytest.raises(NoPassageError, match="stopped at") as err:
        find_route(g, START, GOAL)
    at = np.array(err.value.stopped_at_m)
    assert abs(at[0] - 2.0) < 0.35 and np.hypot(at[1] - 1.0, at[2] - 1.0) < 0.3  # at the hole
    assert err.value.exit_code == 3


def test_the_astar_and_breadth_first_routes_agree_in_length():
    """Without the pad: the shortest grid path and the fewest-steps one, both shortcut."""
    spec = _wall_map(0.30)
    g = clearance_grid(spec, 0.2, "t")
    a = find_route(g, START + [0, 0.6, 0.5], GOAL - [0, 0.6, 0.5], pad_m=0.0)
    b = find_route(g, START + [0, 0.6, 0.5], GOAL - [0, 0.6, 0.5], astar_budget=0, pad_m=0.0)
    length = [np.linalg.norm(np.diff(r.points_m, axis=0), axis=1).sum() for r in (a, b)]
    assert length[1] == pytest.approx(length[0], rel=0.05)


@pytest.mark.parametrize(
    "where, message",
    [
        (np.array([-0.1, 1.0, 1.0]), "outside the bounds"),
        (np.array([0.1, 1.0, 1.0]), "from the bounds' faces"),
        (np.array([2.0, 0.3, 0.3]), "inside obstacle 0"),
        (np.array([1.9, 0.3, 0.3]), "from the nearest obstacle point"),
    ],
)
def test_bad_start_is_refused_before_any_search(where, message):
    with pytest.raises(MapInputError, match="start .* m (is|lies) .*" + message.split()[0]) as err:
        build_corridor(
            _wall_map(0.3), where, GOAL, arm_length_m=0.11, frame_margin_m=0.0, thickness_m=0.0, clearance_m=0.02
        )
    assert message in str(err.value)


def test_grid_above_the_memory_cap_names_the_size():
    spec = dataclasses.replace(_wall_map(0.3, voxel=0.01), max_grid_bytes=16 << 20)  # 400 x 200 x 200 cells
    with pytest.raises(MapInputError, match=r"map.voxel_m: .* would need 44 MiB .* cap of 16 MiB \(map.max_grid_mb\)"):
        build_corridor(spec, START, GOAL, arm_length_m=0.11, frame_margin_m=0.0, thickness_m=0.0, clearance_m=0.02)


def test_corridor_holds_no_point_its_seeds_deep_inside():
    spec = _wall_map(0.30)
    c = build_corridor(spec, START, GOAL, arm_length_m=0.15, frame_margin_m=0.02, thickness_m=0.04, clearance_m=0.02)
    assert c.ball_radius_m == pytest.approx(ball_radius_m(0.15, 0.02, 0.04, 0.02))
    assert c.ball_radius_m == pytest.approx(np.hypot(0.17, 0.02) + 0.02)
    seed_clearance = c.ball_radius_m - spec.voxel_m * np.sqrt(3) / 2
    for p in c.polytopes:
        assert p.depth_m(spec.points_m).max() <= 1e-9  # no raw point inside
        assert p.depth_m(p.seed_m).min() >= seed_clearance - 1e-9
        assert np.allclose(np.linalg.norm(p.halfspaces[:, :3], axis=1), 1.0)
    for a, b, j in zip(c.polytopes[:-1], c.polytopes[1:], c.junctions_m, strict=True):
        assert min(a.depth_m(j)[0], b.depth_m(j)[0]) >= seed_clearance - 1e-9  # the frame fits in both
    stages = c.stages
    assert min(stages.index_s, stages.grid_s, stages.route_s, stages.corridor_s) >= 0
    assert stages.total_s == pytest.approx(stages.index_s + stages.grid_s + stages.route_s + stages.corridor_s)


def test_firi_polytope_of_an_empty_box_is_the_box_and_its_ellipsoid_fills_it():
    lo, hi = np.zeros(3), np.array([2.0, 1.0, 0.5])
    p = firi(box_halfspaces(lo, hi), np.zeros((0, 3)), np.array([0.5, 0.5, 0.25]), np.array([1.5, 0.5, 0.25]), 4, 0.1)
    assert len(p.halfspaces) == 6
    np.testing.assert_allclose(np.sort(np.linalg.norm(p.axes_m, axis=0)), [0.25, 0.5, 1.0], rtol=2e-2)
    np.testing.assert_allclose(p.centre_m, [1.0, 0.5, 0.25], atol=1e-2)


def _box_poly(lo, hi, seed_a, seed_b) -> Polytope:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Polytope(
        box_halfspaces(lo, hi), np.array([seed_a, seed_b], float), 0.5 * (lo + hi), np.diag(0.5 * (hi - lo))
    )


def _indices(polys, kept) -> list[int]:
    return [next(i for i, q in enumerate(polys) if q is p) for p in kept]


def test_deepest_point_of_a_box_is_its_chebyshev_centre():
    from morphquad.maps.firi_kernels import deepest_point

    h = box_halfspaces(np.zeros(3), np.array([4.0, 1.0, 3.0]))
    x, depth = deepest_point(h, np.array([3.9, 0.05, 0.1]), 0.5, 2e-4)
    assert depth == pytest.approx(0.5, abs=2e-3)  # half the narrowest side
    assert x[1] == pytest.approx(0.5, abs=2e-3)
    assert h[:, 3].min() >= 0 and np.min(h[:, 3] - h[:, :3] @ x) == pytest.approx(depth)
    # two disjoint boxes: negative depth
    both = np.vstack([h, box_halfspaces(np.array([5.0, 0, 0]), np.array([6.0, 1, 1]))])
    assert deepest_point(both, np.array([4.5, 0.5, 0.5]), 0.5, 2e-4)[1] < 0


def test_shortcut_keeps_the_fewest_polytopes_whose_overlaps_hold_the_ball():
    # a chain of five boxes along x; box 0 and box 2 overlap by a 1 m cube, box 2 and box 4 by 0.2 m only
    polys = (
        _box_poly([0, 0, 0], [3, 1, 1], [0.5, 0.5, 0.5], [1.0, 0.5, 0.5]),
        _box_poly([0.8, 0, 0], [2.2, 1, 1], [1.0, 0.5, 0.5], [2.0, 0.5, 0.5]),
        _box_poly([2.0, 0, 0], [4.1, 1, 1], [2.0, 0.5, 0.5], [3.0, 0.5, 0.5]),
        _box_poly([2.5, 0, 0], [4.5, 1, 1], [3.0, 0.5, 0.5], [4.0, 0.5, 0.5]),
        _box_poly([3.9, 0, 0], [6.0, 1, 1], [4.0, 0.5, 0.5], [5.0, 0.5, 0.5]),
    )
    kept, joints = shortcut(polys, 0.3)
    assert _indices(polys, kept) == [0, 2, 3, 4]  # 2-4 overlap only 0.2 m: 3 stays
    assert joints.shape == (3, 3)
    for a, b, j in zip(kept[:-1], kept[1:], joints, strict=True):
        assert min(a.depth_m(j)[0], b.depth_m(j)[0]) >= 0.1 - 1e-3  # deep in both
    assert min(kept[0].depth_m(joints[0])[0], kept[1].depth_m(joints[0])[0]) >= 0.3
    # a ball of 0.09 m fits in the 0.2 m overlap of 2 and 4 as well
    assert _indices(polys, shortcut(polys, 0.09)[0]) == [0, 2, 4]
    assert shortcut(polys[:1], 0.3)[1].shape == (0, 3)


def test_thin_points_keeps_one_point_per_cell_and_firi_on_them_still_excludes_all():
    rng = np.random.default_rng(5)
    pts = rng.uniform([0, -1, -1], [2, 1, 1], size=(4000, 3))
    pts = pts[np.abs(pts[:, 1]) > 0.4]  # a slot around y = 0
    few = thin_points(pts, 0.25)
    cells = np.floor((few - pts.min(axis=0)) / 0.25).astype(int)
    assert len(np.unique(cells, axis=0)) == len(few) < len(pts)
    assert len(np.unique(np.floor((pts - pts.min(axis=0)) / 0.25).astype(int), axis=0)) == len(few)
    bounds = box_halfspaces(np.array([0, -1, -1.0]), np.array([2, 1, 1.0]))
    a, b = np.array([0.5, 0, 0]), np.array([1.5, 0, 0])
    p = firi(bounds, pts, a, b, 4, 0.1, few)
    assert p.depth_m(pts).max() <= 1e-9  # no point inside, though grown among the few
    assert p.depth_m(np.array([a, b])).min() >= 0.1 - 1e-9


def test_mvie_cost_gradient_matches_finite_differences():
    from morphquad.maps.firi_kernels import mvie_cost

    rng = np.random.default_rng(11)
    for _ in range(5):
        a = rng.normal(size=(15, 3))
        x = rng.normal(size=9) * 0.4
        _, g = mvie_cost(x, a, 1e-2, 1e3)
        num = np.array(
            [(mvie_cost(x + e, a, 1e-2, 1e3)[0] - mvie_cost(x - e, a, 1e-2, 1e3)[0]) / 2e-6 for e in np.eye(9) * 1e-6]
        )
        np.testing.assert_allclose(g, num, rtol=1e-5, atol=1e-4)


def test_mvie_of_a_cube_is_its_inscribed_ball():
    h = box_halfspaces(-np.ones(3), np.ones(3))
    rot, centre, radii = mvie(h, np.full(3, 0.1), np.eye(3), np.full(3, 0.1), np.full(3, 0.2))
    np.testing.assert_allclose(radii, 1.0, rtol=2e-2)
    np.testing.assert_allclose(centre, 0.0, atol=2e-2)


def test_pipe_has_a_passage_only_for_the_contracted_frame():
    sc = load_scenario("map-pipe-1")
    kw = dict(frame_margin_m=0.0, thickness_m=0.0, clearance_m=sc.map.spacing_m)
    c = build_corridor(sc.map, sc.start.position_m, sc.end.position_m, arm_length_m=0.11, **kw)
    assert len(c.polytopes) >= 3
    with pytest.raises(NoPassageError) as err:
        build_corridor(sc.map, sc.start.position_m, sc.end.position_m, arm_length_m=0.20, **kw)
    assert err.value.stopped_at_m[0] < 4.0  # stopped before the first bulkhead


def test_forest_rigid_route_detours_and_the_contracted_goes_straight():
    sc = load_scenario("map-forest-1")
    kw = dict(frame_margin_m=0.0, thickness_m=0.0, clearance_m=sc.map.spacing_m)
    lengths = []
    for arm in (0.11, 0.20):
        c = build_corridor(sc.map, sc.start.position_m, sc.end.position_m, arm_length_m=arm, **kw)
        lengths.append(np.linalg.norm(np.diff(c.route_m, axis=0), axis=1).sum())
    assert lengths[0] < 1.05 * np.linalg.norm(sc.end.position_m - sc.start.position_m)
    assert lengths[1] > 1.8 * lengths[0]
