"""The convex free-space corridor along the front end's route: FIRI region inflation against the
raw points (Wang et al., "FIRI: Fast Iterative Region Inflation", 2022; GCOPTER's ``firi.hpp``),
one polytope per stretch of the route, in H-form, consecutive polytopes overlapping.

Each polytope starts from a seed segment [a, b] of the route inside a box around it (the
bounds' faces clipped to ``range_m`` beyond the segment) and alternates two steps:

1. restrictive: a plane through each point, tangent to the current ellipsoid scaled up to it,
   and greedily the plane nearest the ellipsoid kept and every point it hides dropped
   (:func:`~morphquad.maps.kernels.firi_halfspaces`).  Where a tangent plane would come nearer
   than a clearance to the seed (FIRI turns it through the seed's end, leaving that end on a
   face), the plane through the point normal to its offset from the seed is taken instead: the
   seed then stays at least the clearance inside, so a frame fits at the route points;
2. inflating: the maximum-volume ellipsoid inscribed in those planes
   ``max log det L  s.t.  |L^T u_i| + u_i . c <= d_i``, with GCOPTER's smoothed-hinge penalty
   (:func:`~morphquad.maps.kernels.mvie_cost`), solved by a compiled L-BFGS
   (:func:`~morphquad.maps.kernels.mvie_solve`: scipy's L-BFGS-B spent about 5 ms a call in
   its Fortran driver on this 9-variable problem, 0.9 s a polytope).

Every plane passes through or beyond an obstacle point, so each polytope holds no point in its
interior, and it holds its seed segment, so consecutive polytopes share the route point between
them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError


@dataclass(frozen=True, kw_only=True)
class CorridorOptions:
    """How the corridor is inflated.

    Parameters
    ----------
    progress_m : float   longest seed segment (a longer route leg is split), m (default 1: a long seed
                         through a narrow hole makes a polytope as narrow as the hole along all of it)
    range_m : float      the box a polytope may grow into, beyond its seed segment, m (default 2)
    iterations : int     restrictive + inflating rounds per polytope (default 4, as GCOPTER)
    """

    progress_m: float = 1.0
    range_m: float = 2.0
    iterations: int = 4

    def __post_init__(self) -> None:
        if not (0.05 <= self.progress_m <= 100 and 0.05 <= self.range_m <= 100):
            raise OptionsError(
                f"progress_m and range_m must be in [0.05, 100] m, got {self.progress_m}, {self.range_m}"
            )
        if not 1 <= self.iterations <= 20:
            raise OptionsError(f"iterations must be in 1..20, got {self.iterations}")


@dataclass(frozen=True)
class Polytope:
    """A convex polytope ``{x : u_i . x <= d_i}``.

    Attributes
    ----------
    halfspaces : (m, 4) rows ``(u, d)``, ``u`` the unit outward normal (world), ``d`` m
    seed_m : (2, 3) the route segment it was grown from
    centre_m : (3,) the inscribed ellipsoid's centre
    axes_m : (3, 3) the inscribed ellipsoid's semi-axes as columns
    """

    halfspaces: np.ndarray
    seed_m: np.ndarray
    centre_m: np.ndarray
    axes_m: np.ndarray

    def depth_m(self, points_m: np.ndarray) -> np.ndarray:
        """Distance inside the polytope (negative outside): ``min_i d_i - u_i . x``, (n,)."""
        p = np.atleast_2d(points_m)
        return np.min(self.halfspaces[:, 3][None, :] - p @ self.halfspaces[:, :3].T, axis=1)


def box_halfspaces(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The six faces of the box [lo, hi] as rows ``(u, d)``, (6, 4)."""
    h = np.zeros((6, 4))
    for k in range(3):
        h[2 * k, k], h[2 * k, 3] = 1.0, hi[k]
        h[2 * k + 1, k], h[2 * k + 1, 3] = -1.0, -lo[k]
    return h


def mvie(h: np.ndarray, inner: np.ndarray, rotation: np.ndarray, centre: np.ndarray, radii: np.ndarray):
    """The (near) maximum-volume ellipsoid inscribed in the polytope ``h`` (rows ``(u, d)``),
    started from the ellipsoid ``rotation diag(radii)`` about ``centre``; ``inner`` is a point
    strictly inside ``h``.

    Returns (rotation (3, 3), centre (3,), radii (3,))."""
    from morphquad.maps.kernels import mvie_solve

    slack = h[:, 3] - h[:, :3] @ inner
    a = h[:, :3] / np.maximum(slack, 1e-12)[:, None]
    q = rotation @ np.diag(radii**2) @ rotation.T
    l0 = np.linalg.cholesky(q + 1e-12 * np.eye(3))
    x0 = np.array([*(centre - inner), *np.sqrt(np.diag(l0)), l0[1, 0], l0[2, 1], l0[2, 0]])
    x = mvie_solve(x0, np.ascontiguousarray(a), 1e-2, 1e3, 300, 1e-7)
    low = np.array([[x[3] ** 2, 0, 0], [x[6], x[4] ** 2, 0], [x[8], x[7], x[5] ** 2]])
    u, s, _ = np.linalg.svd(low)
    if np.linalg.det(u) < 0:
        u[:, [0, 1]] = u[:, [1, 0]]
        s[[0, 1]] = s[[1, 0]]
    return u, x[:3] + inner, np.maximum(s, 1e-9)


def firi(
    bounds_h: np.ndarray, points_m: np.ndarray, a: np.ndarray, b: np.ndarray, iterations: int, clearance_m: float
) -> Polytope:
    """The FIRI polytope of the seed segment [a, b] among ``points_m`` (n, 3) inside the box
    ``bounds_h`` (rows ``(u, d)``), every face at least ``clearance_m`` from the seed (which
    must be that far from every point), module docstring."""
    from morphquad.maps.kernels import firi_halfspaces

    rot, centre, radii = np.eye(3), 0.5 * (a + b), np.full(3, max(clearance_m, 1e-3))
    mid = 0.5 * (a + b)
    pts = np.ascontiguousarray(points_m, dtype=np.float64)
    for loop in range(iterations):
        back = rot @ np.diag(radii)
        fwd = np.diag(1.0 / radii) @ rot.T
        h = firi_halfspaces(pts, bounds_h, centre, fwd, back, a, b, float(clearance_m), 1e-9)
        if loop == iterations - 1:
            break
        rot, centre, radii = mvie(h, mid, rot, centre, radii)
    return Polytope(h, np.array([a, b]), centre, rot @ np.diag(radii))


def cover(
    route_m: np.ndarray, index, bounds_m: np.ndarray, clearance_m: float, options: CorridorOptions | None = None
) -> tuple[Polytope, ...]:
    """Polytopes along the route (k, 3): its legs cut into seed segments of at most
    ``progress_m``, each inflated by :func:`firi` among the indexed raw points
    (:class:`~morphquad.maps.grid.PointIndex`) in the box ``range_m`` around it, its faces at
    least ``clearance_m`` from its seed (so the route points between consecutive polytopes lie
    that deep in both)."""
    opts = options or CorridorOptions()
    polys: list[Polytope] = []
    b = np.asarray(route_m[0], dtype=float)
    i = 1
    while i < len(route_m):
        a = b
        leg = route_m[i] - a
        if np.linalg.norm(leg) > opts.progress_m:
            b = a + leg / np.linalg.norm(leg) * opts.progress_m
        else:
            b = np.asarray(route_m[i], dtype=float)
            i += 1
        lo = np.maximum(np.minimum(a, b) - opts.range_m, bounds_m[0])
        hi = np.minimum(np.maximum(a, b) + opts.range_m, bounds_m[1])
        pts = index.in_box(lo, hi)
        polys.append(firi(box_halfspaces(lo, hi), pts, a, b, opts.iterations, clearance_m))
    return tuple(polys)


def junctions(polys: tuple[Polytope, ...]) -> np.ndarray:
    """The route points between consecutive polytopes (each one's seed end), (len - 1, 3)."""
    return np.array([p.seed_m[1] for p in polys[:-1]]).reshape(-1, 3)


def drop_redundant(polys: tuple[Polytope, ...], joints: np.ndarray, depth_m: float):
    """The polytopes without those a neighbour pair makes redundant, and the new junctions.

    Polytope k goes when a route point at an end of its seed lies at least ``depth_m`` deep in
    both the last kept polytope and polytope k + 1; that point becomes their junction.  (A short
    seed at a kink of the route gives a polytope whose neighbours already overlap around it, and
    a piece a few centimetres long.)  Returns (polytopes, junctions (len - 1, 3))."""
    if len(polys) <= 2:
        return polys, joints
    kept, out = [polys[0]], []
    pending = joints[0]
    for k in range(1, len(polys) - 1):
        prev, nxt = kept[-1], polys[k + 1]
        for p in (pending, joints[k]):
            if min(float(prev.depth_m(p)[0]), float(nxt.depth_m(p)[0])) >= depth_m:
                pending = p
                break
        else:
            kept.append(polys[k])
            out.append(pending)
            pending = joints[k]
    kept.append(polys[-1])
    out.append(pending)
    return tuple(kept), np.array(out).reshape(-1, 3)
