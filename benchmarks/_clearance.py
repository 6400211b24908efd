"""The benchmarks' independent distance check: a body along a trajectory against raw points.

One code path for every planner compared (ours rigid, ours morphing, GCOPTER), separate from the
library's own verdict: candidate points come from a k-d tree of the cloud (``scipy.spatial.cKDTree``)
and the exact body-to-point distance from the Flexible Collision Library (``python-fcl``: a cylinder
or a sphere against a point as ``Sphere(0)``).  A point inside the body counts as minus its
penetration depth (FCL's contact); FCL's own signed distance is not used (in python-fcl 0.7 it
returns wrong separations for rotated cylinders: 0.52 m for a point 0.48 m away).

The bodies:

* the frame disc: a cylinder of radius ``radius_m`` (the arm length, per sample) and thickness
  ``thickness_m`` (the rotor plane's), its axis the body z axis at the planned attitude;
* a ball of radius ``radius_m`` (GCOPTER's vehicle model: a point with a safety radius).

Pruning keeps the answer exact at the samples: a point ``q`` is at least ``|q - p| - e`` from a body
centred at ``p`` that fits in a ball of radius ``e``, and at most ``|q - p|`` from it, so samples are
visited by that lower bound and the search stops when no remaining sample can beat the best so far.
Between samples nothing is checked: :attr:`Clearance.max_step_m` reports the largest travel between
two samples, the resolution of the answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Clearance:
    """The smallest signed distance from a body along a trajectory to a point cloud.

    Attributes
    ----------
    distance_m : float          smallest distance (< 0: a point inside the body, by its depth)
    time_s : float              when it occurs
    position_m : ndarray (3,)   the body's centre then
    point_m : ndarray (3,)      the nearest cloud point then
    samples : int               trajectory samples checked
    max_step_m : float          largest distance between consecutive sample centres
    exact_queries : int         body-point distances computed by FCL
    """

    distance_m: float
    time_s: float
    position_m: np.ndarray
    point_m: np.ndarray
    samples: int
    max_step_m: float
    exact_queries: int


def _frame(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z``, (3, 3)."""
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


class PointCloudClearance:
    """Distances from bodies to one point cloud ``points_m`` (N, 3), metres."""

    def __init__(self, points_m: np.ndarray):
        from scipy.spatial import cKDTree

        pts = np.asarray(points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] == 0:
            raise ValueError(f"points must be a non-empty (N, 3) array, got shape {pts.shape}")
        self.points_m = pts
        self._tree = cKDTree(pts)

    def disc(
        self,
        time_s: np.ndarray,
        position_m: np.ndarray,
        body_z: np.ndarray,
        radius_m: np.ndarray | float,
        thickness_m: float,
    ) -> Clearance:
        """The frame disc (cylinder of ``radius_m``, (T,) or scalar, and ``thickness_m``, axis
        ``body_z`` (T, 3)) at every sample of ``position_m`` (T, 3) taken at ``time_s`` (T,)."""
        import fcl

        radius = np.broadcast_to(np.asarray(radius_m, dtype=float), (len(time_s),))
        h = max(float(thickness_m), 1e-9)  # FCL's cylinder needs a length
        extent = np.hypot(radius, 0.5 * h)

        def body(i: int):
            return fcl.CollisionObject(
                fcl.Cylinder(float(radius[i]), h), fcl.Transform(_frame(np.asarray(body_z[i], float)), position_m[i])
            )

        return self._smallest(np.asarray(time_s, float), np.asarray(position_m, float), extent, body)

    def ball(self, time_s: np.ndarray, position_m: np.ndarray, radius_m: float) -> Clearance:
        """A ball of ``radius_m`` centred at every sample of ``position_m`` (T, 3)."""
        import fcl

        p = np.asarray(position_m, float)
        extent = np.full(len(time_s), float(radius_m))
        return self._smallest(
            np.asarray(time_s, float),
            p,
            extent,
            lambda i: fcl.CollisionObject(fcl.Sphere(float(radius_m)), fcl.Transform(p[i])),
        )

    def _smallest(self, t: np.ndarray, p: np.ndarray, extent: np.ndarray, body) -> Clearance:
        import fcl

        if p.ndim != 2 or p.shape[1] != 3 or len(p) != len(t) or len(t) == 0:
            raise ValueError(f"positions must be (T, 3) with T = len(time_s) > 0, got {p.shape} and {t.shape}")
        nearest, _ = self._tree.query(p)
        lower = nearest - extent
        request = fcl.DistanceRequest(enable_nearest_points=False, enable_signed_distance=False)
        contact = fcl.CollisionRequest(num_max_contacts=1, enable_contact=True)
        probe = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform())

        def distance(obj) -> float:
            d = fcl.distance(obj, probe, request, fcl.DistanceResult())
            if d > 0.0:
                return d
            result = fcl.CollisionResult()
            fcl.collide(obj, probe, contact, result)
            return -max((c.penetration_depth for c in result.contacts), default=0.0)

        best, best_i, best_q, queries = np.inf, 0, np.zeros(3), 0
        for i in np.argsort(lower, kind="stable"):
            if lower[i] >= best:
                break
            obj = body(int(i))
            reach = min(best, nearest[i]) + extent[i] + 1e-9
            for j in self._tree.query_ball_point(p[i], reach):
                probe.setTranslation(self.points_m[j])
                d = distance(obj)
                queries += 1
                if d < best:
                    best, best_i, best_q = d, int(i), self.points_m[j].copy()
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        return Clearance(
            distance_m=float(best),
            time_s=float(t[best_i]),
            position_m=p[best_i].copy(),
            point_m=best_q,
            samples=len(t),
            max_step_m=float(steps.max()) if steps.size else 0.0,
            exact_queries=queries,
        )
