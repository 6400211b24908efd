"""The benchmarks' independent distance check (benchmarks/_clearance.py) against closed forms."""

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fcl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _clearance import PointCloudClearance


def cylinder_distance(q, p, z, r, h):
    """Signed distance from points q (M, 3) to a cylinder (centre p, unit axis z, radius r, thickness h)."""
    d = q - p
    a = d @ z
    rho = np.linalg.norm(d - np.outer(a, z), axis=1)
    out_r, out_a = rho - r, np.abs(a) - 0.5 * h
    outside = np.hypot(np.maximum(out_r, 0.0), np.maximum(out_a, 0.0))
    inside = np.maximum(out_r, out_a)
    return np.where((out_r > 0) | (out_a > 0), outside, inside)


def test_disc_closed_forms():
    z = np.array([[0.0, 0.0, 1.0]])
    t, p = np.zeros(1), np.zeros((1, 3))
    for q, want in [
        ((0.5, 0, 0), 0.3),
        ((0, 0, 0.5), 0.48),
        ((0.3, 0, 0.1), np.hypot(0.1, 0.08)),
        ((0.1, 0, 0), -0.02),
    ]:
        c = PointCloudClearance(np.array([q])).disc(t, p, z, 0.2, 0.04)
        assert c.distance_m == pytest.approx(want, abs=1e-9)
    # banked to a knife edge (body z along world x): the thickness faces the point
    c = PointCloudClearance(np.array([[0.5, 0.0, 0.0]])).disc(t, p, np.array([[1.0, 0, 0]]), 0.2, 0.04)
    assert c.distance_m == pytest.approx(0.48, abs=1e-9)


def test_disc_equals_brute_force_over_every_point_and_sample():
    rng = np.random.default_rng(7)
    cloud = rng.uniform(-2.0, 2.0, size=(3000, 3))
    n = 60
    t = np.linspace(0.0, 3.0, n)
    p = np.column_stack([np.linspace(-1.5, 1.5, n), 0.3 * np.sin(t), 0.2 * np.cos(2 * t)])
    z = rng.normal(size=(n, 3))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    r = rng.uniform(0.11, 0.4, size=n)
    c = PointCloudClearance(cloud).disc(t, p, z, r, 0.03)
    every = np.array([cylinder_distance(cloud, p[i], z[i], r[i], 0.03).min() for i in range(n)])
    assert c.distance_m == pytest.approx(every.min(), abs=1e-9)
    assert c.time_s == t[np.argmin(every)]
    assert c.exact_queries < n * len(cloud) / 10  # the pruning did its job
    assert c.max_step_m == pytest.approx(np.linalg.norm(np.diff(p, axis=0), axis=1).max())


def test_ball_is_the_nearest_point_less_the_radius():
    rng = np.random.default_rng(3)
    cloud = rng.uniform(-1.0, 1.0, size=(500, 3))
    t = np.linspace(0.0, 1.0, 20)
    p = np.column_stack([t - 0.5, 0.1 * t, np.zeros_like(t)])
    c = PointCloudClearance(cloud).ball(t, p, 0.25)
    brute = np.linalg.norm(cloud[None, :, :] - p[:, None, :], axis=2).min() - 0.25
    assert c.distance_m == pytest.approx(brute, abs=1e-9)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="non-empty"):
        PointCloudClearance(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="positions"):
        PointCloudClearance(np.zeros((2, 3))).ball(np.zeros(2), np.zeros((3, 3)), 0.1)
