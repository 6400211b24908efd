"""The verdict against the raw points, held against a separate code path (FCL's GJK distance
between a cylinder and each point)."""

from __future__ import annotations

import fcl  # the test extra: FCL's distance, a separate code path
import numpy as np
import pytest

from morphquad.maps.grid import PointIndex
from morphquad.maps.verdict import frame_reach_m, map_clearance


def _rotation_to(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _fcl_distance(points: np.ndarray, centre: np.ndarray, z: np.ndarray, radius: float, thickness: float) -> float:
    frame = fcl.CollisionObject(fcl.Cylinder(radius, thickness), fcl.Transform(_rotation_to(z), centre))
    best = np.inf
    for q in points:
        res = fcl.DistanceResult()
        d = fcl.distance(frame, fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform(q)), fcl.DistanceRequest(), res)
        best = min(best, d)
    return best


def test_frame_distance_matches_fcl_on_random_frames_and_clouds():
    rng = np.random.default_rng(2026)
    bounds = np.array([[-2.0, -2.0, -2.0], [2.0, 2.0, 2.0]])
    pts = rng.uniform(-1.0, 1.0, (400, 3))
    index = PointIndex.build(pts, bounds, bucket_m=0.25)
    T = 40
    centre = rng.uniform(-1.2, 1.2, (T, 3))
    z = rng.normal(size=(T, 3))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    arm = rng.uniform(0.08, 0.25, T)
    thickness = 0.05
    c = map_clearance(
        index, bounds, np.arange(T) * 0.1, centre, z, arm, frame_margin_m=0.02, thickness_m=thickness, margin_m=0.01
    )
    for t in range(T):
        ref = _fcl_distance(pts, centre[t], z[t], arm[t] + 0.02, thickness)
        ours = c.distances_m[t]
        if ref > 0:  # FCL answers 0 or below when they touch; then ours must say inside too
            assert ours == pytest.approx(min(ref, 0.5), abs=1e-6)
        else:
            assert ours <= 1e-9
    assert c.distance_m == c.distances_m.min()
    assert c.time_s == pytest.approx(0.1 * int(np.argmin(c.distances_m)))


def test_a_frame_inside_the_points_reads_minus_its_depth_and_fails():
    pts = np.array([[0.0, 0.05, 0.01]])  # 0.05 m off the axis, 1 cm above the plane
    bounds = np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]])
    c = map_clearance(
        PointIndex.build(pts, bounds),
        bounds,
        np.zeros(1),
        np.zeros((1, 3)),
        np.array([[0.0, 0.0, 1.0]]),
        np.array([0.2]),
        frame_margin_m=0.0,
        thickness_m=0.04,
        margin_m=0.01,
    )
    assert c.distance_m == pytest.approx(-0.01) and not c.ok  # depth min(0.02 - 0.01, 0.2 - 0.05)
    np.testing.assert_allclose(c.nearest_point_m, pts[0])


def test_frame_reach_is_the_support_of_the_cylinder():
    rng = np.random.default_rng(5)
    for _ in range(20):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        z = rng.normal(size=3)
        z /= np.linalg.norm(z)
        r, h = 0.17, 0.06
        rot = _rotation_to(z)
        ang = np.linspace(0, 2 * np.pi, 20001)
        rim = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.zeros_like(ang)])
        corners = np.concatenate([rim + [0, 0, h / 2], rim - [0, 0, h / 2]]) @ rot.T
        assert frame_reach_m(u[None, :], z[None, :], np.array([r]), h)[0, 0] == pytest.approx(
            (corners @ u).max(), abs=1e-7
        )


def test_bounds_room_counts_the_tilted_frame():
    bounds = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    z = np.array([[np.sin(0.5), 0.0, np.cos(0.5)]])
    c = map_clearance(
        PointIndex.build(np.array([[0.9, 0.9, 0.9]]), bounds),
        bounds,
        np.zeros(1),
        np.array([[0.5, 0.5, 0.1]]),
        z,
        np.array([0.15]),
        frame_margin_m=0.0,
        thickness_m=0.02,
        margin_m=0.0,
    )
    assert c.bounds_m == pytest.approx(0.1 - 0.15 * np.sin(0.5) - 0.01 * np.cos(0.5))
