"""The convex free-space corridor along the front end's route: FIRI region inflation against the
raw points (Wang et al., "FIRI: Fast Iterative Region Inflation", 2022; GCOPTER's ``firi.hpp``),
one polytope per stretch of the route, in H-form, consecutive polytopes overlapping.

Each polytope starts from a seed segment [a, b] of the route inside a box around it (the
bounds' faces clipped to ``range_m`` beyond the segment) and alternates two steps:

1. restrictive: a plane through each point, tangent to the current ellipsoid scaled up to it,
   and greedily the plane nearest the ellipsoid kept and every point it hides dropped
   (:func:`~morphquad.maps.firi_kernels.firi_halfspaces`).  Where a tangent plane would come nearer
   than a clearance to the seed (FIRI turns it through the seed's end, leaving that end on a
   face), the plane through the point normal to its offset from the seed is taken instead: the
   seed then stays at least the clearance inside, so a frame fits at the route points;
2. inflating: the maximum-volume ellipsoid inscribed in those planes
   ``max log det L  s.t.  |L^T u_i| + u_i . c <= d_i``, with GCOPTER's smoothed-hinge penalty
   (:func:`~morphquad.maps.firi_kernels.mvie_cost`), solved by a compiled L-BFGS
   (:func:`~morphquad.maps.firi_kernels.mvie_solve`: scipy's L-BFGS-B spent about 5 ms a call in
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
    coarse_m : float     the ellipsoid grows among one point per cube of this size, the last
                         restrictive step sees them all (0: all points every round; default 0.1 m)
    """

    progress_m: float = 1.0
    range_m: float = 2.0
    iterations: int = 4
    coarse_m: float = 0.1

    def __post_init__(self) -> None:
        if not (0.05 <= self.progress_m <= 100 and 0.05 <= self.range_m <= 100):
            raise OptionsError(
                f"progress_m and range_m must be in [0.05, 100] m, got {self.progress_m}, {self.range_m}"
            )
        if not 0 <= self.coarse_m <= 10:
            raise OptionsError(f"coarse_m must be in [0, 10] m, got {self.coarse_m}")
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
    from morphquad.maps.firi_kernels import mvie_solve

    slack = h[:, 3] - h[:, :3] @ inner
    a = h[:, :3] / np.maximum(slack, 1e-12)[:, None]
    q = rotation @ np.diag(radii**2) @ rotation.T
    l0 = np.linalg.cholesky(q + 1e-12 * np.eye(3))
    x0 = np.array([*(centre - inner), *np.sqrt(np.diag(l0)), l0[1, 0], l0[2, 1], l0[2, 0]])
    x = mvie_solve(x0, np.ascontiguousarray(a), 1e-2, 1e3, 100, 1e-5)
    low = np.array([[x[3] ** 2, 0, 0], [x[6], x[4] ** 2, 0], [x[8], x[7], x[5] ** 2]])
    u, s, _ = np.linalg.svd(low)
    if np.linalg.det(u) < 0:
        u[:, [0, 1]] = u[:, [1, 0]]
        s[[0, 1]] = s[[1, 0]]
    return u, x[:3] + inner, np.maximum(s, 1e-9)


def firi(
    bounds_h: np.ndarray,
    points_m: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    iterations: int,
    clearance_m: float,
    coarse_m: np.ndarray | None = None,
) -> Polytope:
    """The FIRI polytope of the seed segment [a, b] among ``points_m`` (n, 3) inside the box
    ``bounds_h`` (rows ``(u, d)``), every face at least ``clearance_m`` from the seed (which
    must be that far from every point), module docstring.  With ``coarse_m`` (a subset of the
    points) the polytope is grown among those, then cut by a plane through each point of
    ``points_m`` still inside it (greedily, nearest first, as the restrictive step): it holds no
    point of ``points_m`` either way."""
    from morphquad.maps.firi_kernels import firi_halfspaces, points_inside

    rot, centre, radii = np.eye(3), 0.5 * (a + b), np.full(3, max(clearance_m, 1e-3))
    mid = 0.5 * (a + b)
    pts = np.ascontiguousarray(points_m, dtype=np.float64)
    few = pts if coarse_m is None else np.ascontiguousarray(coarse_m, dtype=np.float64)
    for loop in range(iterations):
        back = rot @ np.diag(radii)
        fwd = np.diag(1.0 / radii) @ rot.T
        h = firi_halfspaces(few, bounds_h, centre, fwd, back, a, b, float(clearance_m), 1e-9)
        if loop == iterations - 1:
            if coarse_m is not None:
                left = points_inside(pts, h, 1e-9)
                if len(left):
                    h = firi_halfspaces(left, h, centre, fwd, back, a, b, float(clearance_m), 1e-9)
            break
        rot, centre, radii = mvie(h, mid, rot, centre, radii)
    return Polytope(h, np.array([a, b]), centre, rot @ np.diag(radii))


def thin_points(points_m: np.ndarray, cell_m: float) -> np.ndarray:
    """One of the points (the first) in each occupied cubic cell of ``cell_m``, (k, 3)."""
    if len(points_m) == 0:
        return points_m
    cells = np.floor((points_m - points_m.min(axis=0)) / cell_m).astype(np.int64)
    dims = cells.max(axis=0) + 1
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    _, first = np.unique(keys, return_index=True)
    return points_m[np.sort(first)]


def cover(
    route_m: np.ndarray, index, bounds_m: np.ndarray, clearance_m: float, options: CorridorOptions | None = None
) -> tuple[Polytope, ...]:
    """Polytopes along the route (k, 3): its legs cut into seed segments of at most
    ``progress_m``, each inflated by :func:`firi` among the indexed raw points
    (:class:`~morphquad.maps.grid.PointIndex`) in the box ``range_m`` around it, its faces at
    least ``clearance_m`` from its seed (so the route points between consecutive polytopes lie
    that deep in both)."""
    opts = options or CorridorOptions()
    coarse = None
    if opts.coarse_m > 0:
        from morphquad.maps.grid import PointIndex

        coarse = PointIndex.build(thin_points(index.points_m, opts.coarse_m), bounds_m)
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
        few = None if coarse is None else coarse.in_box(lo, hi)
        polys.append(firi(box_halfspaces(lo, hi), pts, a, b, opts.iterations, clearance_m, few))
    return tuple(polys)


def deepest_common_point(p: Polytope, q: Polytope, start_m: np.ndarray) -> tuple[np.ndarray, float]:
    """A point deep in both polytopes and its depth (m; negative: they do not overlap, or barely),
    :func:`~morphquad.maps.firi_kernels.deepest_point` from ``start_m`` (3,), within a millimetre
    of the largest ball's centre and radius."""
    from morphquad.maps.firi_kernels import deepest_point

    h = np.ascontiguousarray(np.vstack([p.halfspaces, q.halfspaces]))
    x, depth = deepest_point(h, np.asarray(start_m, dtype=float), 0.5, 2e-4)
    return np.asarray(x), float(depth)


def _box(p: Polytope) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned box of a polytope's bounding faces (every polytope of :func:`firi` keeps them)."""
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    for u0, u1, u2, d in p.halfspaces:
        u = np.array([u0, u1, u2])
        k = int(np.argmax(np.abs(u)))
        if abs(u[k]) == 1.0:
            if u[k] > 0:
                hi[k] = min(hi[k], d)
            else:
                lo[k] = max(lo[k], -d)
    return lo, hi


def shortcut(polys: tuple[Polytope, ...], depth_m: float) -> tuple[tuple[Polytope, ...], np.ndarray]:
    """The chain of polytopes with the fewest links from the first to the last, each link an
    overlap that holds a ball of ``depth_m`` (GCOPTER's ``sfc_gen::shortCut``, with a frame's
    depth instead of its 1 cm): from the last polytope back, each kept one is joined to the
    earliest polytope it overlaps that deep; consecutive polytopes always join (they share their
    seeds' common end).  Returns (polytopes, junctions (len - 1, 3)): the centre of the largest
    ball in each overlap, or the shared seed end where that one lies deeper."""
    n = len(polys)
    if n <= 1:
        return polys, np.zeros((0, 3))
    boxes = [_box(p) for p in polys]
    kept, joints = [n - 1], []
    i = n - 1
    while i > 0:
        for j in range(i):
            lo, hi = np.maximum(boxes[i][0], boxes[j][0]), np.minimum(boxes[i][1], boxes[j][1])
            if j < i - 1 and np.any(hi - lo < 2.0 * depth_m):
                continue
            start = polys[j].seed_m[1] if j == i - 1 else 0.5 * (polys[i].centre_m + polys[j].centre_m)
            centre, radius = deepest_common_point(polys[i], polys[j], start)
            if j == i - 1:
                shared = polys[j].seed_m[1]
                if radius < min(float(polys[i].depth_m(shared)[0]), float(polys[j].depth_m(shared)[0])):
                    centre = shared
                break
            if radius >= depth_m:
                break
        kept.append(j)
        joints.append(centre)
        i = j
    kept.reverse()
    joints.reverse()
    return tuple(polys[k] for k in kept), np.array(joints).reshape(-1, 3)
