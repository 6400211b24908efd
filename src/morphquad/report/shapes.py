"""Polylines for drawing gates and the frame (shared by the static figures, the interactive view
and the MCAP scene): all (N, 3) world points, z up."""

from __future__ import annotations

import numpy as np

from morphquad.scenarios.crossings import Crossing


def _basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(normal, float) / max(float(np.linalg.norm(normal)), 1e-12)
    a = np.cross(n, [0.0, 0.0, 1.0])
    if np.linalg.norm(a) < 1e-6:
        a = np.array([1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def circle(center, radius: float, normal, n: int = 60) -> np.ndarray:
    """A closed circle of ``radius`` about ``center`` in the plane with ``normal``, (n, 3)."""
    a, b = _basis(normal)
    th = np.linspace(0.0, 2.0 * np.pi, n)
    return np.asarray(center, float) + radius * (np.outer(np.cos(th), a) + np.outer(np.sin(th), b))


def gate_outline(c: Crossing, normal_hint=None) -> np.ndarray:
    """A closed outline of a crossing: the opening polygon of a gate section, or a ball's circle
    facing ``normal_hint`` (e.g. the planned velocity there), (N, 3)."""
    if c.is_ball:
        return circle(c.center_m, c.radius_m, normal_hint if normal_hint is not None else [1.0, 0.0, 0.0])
    v = c.world_opening()
    return np.vstack([v, v[:1]])


def frame_disc(position, body_z, reach_m: float, n: int = 48) -> np.ndarray:
    """The frame's outline: a circle of radius ``reach_m`` in the body x-y plane, (n, 3)."""
    return circle(position, reach_m, body_z, n)


def polytope_vertices(halfspaces: np.ndarray) -> np.ndarray:
    """The vertices of the bounded polytope ``{x : u . x <= d}`` (rows ``(u, d)``, unit ``u``,
    (m, 4)), (V, 3): scipy's half-space intersection from the centre of the largest inscribed
    ball (a linear programme); none for an empty or flat polytope."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    h = np.asarray(halfspaces, float)
    # max r s.t. u . c + r <= d: the Chebyshev centre c, strictly inside when r > 0
    lp = linprog(
        [0.0, 0.0, 0.0, -1.0],
        A_ub=np.column_stack([h[:, :3], np.ones(len(h))]),
        b_ub=h[:, 3],
        bounds=[(None, None)] * 3 + [(0.0, None)],
    )
    if not lp.success or lp.x[3] <= 1e-9:
        return np.zeros((0, 3))
    qhull = np.column_stack([h[:, :3], -h[:, 3]])  # scipy's rows: A x + b <= 0
    v = HalfspaceIntersection(qhull, lp.x[:3]).intersections
    return np.unique(np.round(v, 9), axis=0)


def polytope_edges(halfspaces: np.ndarray, tol_m: float = 1e-6) -> list[np.ndarray]:
    """The edges of the polytope (see :func:`polytope_vertices`) as 2-point segments, each (2, 3):
    the vertex pairs that share two faces."""
    h = np.asarray(halfspaces, float)
    v = polytope_vertices(h)
    active = np.abs(v @ h[:, :3].T - h[:, 3]) <= tol_m * max(1.0, float(np.abs(h[:, 3]).max()))
    shared = active.astype(np.int64) @ active.T.astype(np.int64)
    i, j = np.nonzero(np.triu(shared >= 2, 1))
    return [np.vstack([v[a], v[b]]) for a, b in zip(i, j, strict=True)]


def decimated(points_m: np.ndarray, cap: int, seed: int = 0) -> np.ndarray:
    """At most ``cap`` of ``points_m`` (N, 3): all of them, or a seeded random subset in their
    order (the same subset every time)."""
    p = np.asarray(points_m)
    if len(p) <= cap:
        return p
    keep = np.sort(np.random.default_rng(seed).choice(len(p), cap, replace=False))
    return p[keep]
