"""Geometry of planar gates: the opening's polygon in the gate's own plane, its pose, its edges.

Convention (the same as TOGT-Planner's race files, so they import unchanged):

* The gate's local frame has its origin at the gate's ``position``; the opening lies in the local
  x-y plane and the local z axis is the gate's normal.  Local x is the gate's "height" direction,
  local y its "width" direction.
* The pose is ``rpy_deg = (roll, pitch, yaw)`` in degrees with ``R_world_gate = Rz(yaw) Ry(pitch)
  Rx(roll)`` (ZYX, as everywhere in morphquad).  A gate standing upright with its normal along
  world -x is ``rpy_deg = (0, -90, 0)``: local x then points up, local y along world +y.
  Alternatively a ``normal`` (world) and an in-plane ``angle_deg`` give the same frame: local z
  along the normal, local x the component of world up in the gate plane (world x when the normal is
  vertical), turned by ``angle_deg`` about the normal.
* Shapes (sizes in metres, as TOGT defines them): ``rectangle`` ``width`` x ``height``;
  ``triangle`` of base ``width`` (along local y, at local x = -height/2) and apex at local x =
  +height/2; ``pentagon`` of circumradius ``radius`` (a vertex on local +x); ``hexagon`` of side
  ``side`` (vertices on local +-y); ``polygon``: convex ``vertices`` (local x, y), counter-clockwise.
* ``margin_m`` is kept from every edge by the planner (each side), in addition to the frame.

Edges are returned as outward normals ``u`` (unit, in the gate plane, in the world frame) and
offsets ``d`` from the gate's centre: a point ``x`` of the plane is inside when
``u_k . (x - c) <= d_k`` for every edge.
"""

from __future__ import annotations

import math

import numpy as np

SHAPES = ("triangle", "rectangle", "pentagon", "hexagon", "polygon")
MAX_VERTICES = 12


def rotation_from_rpy_deg(rpy_deg) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` of ``(roll, pitch, yaw)`` in degrees, (3, 3)."""
    r, p, y = (math.radians(float(a)) for a in rpy_deg)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cp * cy, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [cp * sy, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, sr * cp, cr * cp],
        ]
    )


def rotation_from_normal(normal, angle_deg: float = 0.0) -> np.ndarray:
    """The gate frame of a world ``normal`` (local z) and an in-plane angle (module docstring)."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    up = np.array([0.0, 0.0, 1.0])
    x = up - (up @ n) * n
    if np.linalg.norm(x) < 1e-9:  # a horizontal gate: local x along world x
        x = np.array([1.0, 0.0, 0.0]) - n[0] * n
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    a = math.radians(float(angle_deg))
    x, y = math.cos(a) * x + math.sin(a) * y, -math.sin(a) * x + math.cos(a) * y
    return np.column_stack([x, y, n])


def shape_vertices(
    shape: str,
    *,
    width_m: float | None = None,
    height_m: float | None = None,
    radius_m: float | None = None,
    side_m: float | None = None,
    vertices_m=None,
) -> np.ndarray:
    """Local (x, y) vertices of a shape, counter-clockwise seen along the normal, (n, 2).

    Raises
    ------
    OptionsError
        An unknown shape, or a size the shape needs is missing.
    """
    from morphquad.errors import OptionsError

    def need(name: str, value: float | None) -> float:
        if value is None:
            raise OptionsError(f"a {shape} needs {name}")
        return float(value)

    v: list[tuple[float, float]]
    if shape == "rectangle":
        hw, hh = 0.5 * need("width_m", width_m), 0.5 * need("height_m", height_m)
        v = [(-hh, hw), (-hh, -hw), (hh, -hw), (hh, hw)]
    elif shape == "triangle":
        hw, hh = 0.5 * need("width_m", width_m), 0.5 * need("height_m", height_m)
        v = [(-hh, hw), (-hh, -hw), (hh, 0.0)]
    elif shape == "pentagon":
        r = need("radius_m", radius_m)
        v = [(r * math.cos(2 * math.pi * k / 5), r * math.sin(2 * math.pi * k / 5)) for k in range(5)]
    elif shape == "hexagon":
        side = need("side_m", side_m)
        h = side * math.sqrt(3.0) / 2.0
        v = [
            (-h, 0.5 * side),
            (-h, -0.5 * side),
            (0.0, -side),
            (h, -0.5 * side),
            (h, 0.5 * side),
            (0.0, side),
        ]
    elif shape == "polygon":
        if vertices_m is None:
            raise OptionsError("a polygon needs vertices_m")
        v = [(float(p[0]), float(p[1])) for p in vertices_m]
    else:
        raise OptionsError(f"unknown shape {shape!r} (one of {', '.join(SHAPES)})")
    arr = np.asarray(v, dtype=float).reshape(-1, 2)
    return arr if signed_area(arr) > 0 else arr[::-1].copy()


def signed_area(v: np.ndarray) -> float:
    """Shoelace area of a closed polygon (positive: counter-clockwise)."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def convexity_problem(v: np.ndarray) -> str | None:
    """Why ``v`` (n, 2) is not a proper convex polygon, or None."""
    n = v.shape[0]
    if n < 3:
        return f"needs at least 3 vertices, got {n}"
    if n > MAX_VERTICES:
        return f"at most {MAX_VERTICES} vertices, got {n}"
    if not np.all(np.isfinite(v)):
        return "vertices must be finite"
    if abs(signed_area(v)) < 1e-8:
        return "has zero area"
    s = np.sign(signed_area(v))
    for k in range(n):
        a, b, c = v[k], v[(k + 1) % n], v[(k + 2) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if cross * s <= 1e-12:
            return f"is not strictly convex at vertex {(k + 1) % n}"
        if np.linalg.norm(b - a) < 1e-6:
            return f"has a zero-length edge at vertex {k}"
    return None


def local_edges(v: np.ndarray) -> np.ndarray:
    """Edges of a counter-clockwise polygon (n, 2): rows ``(u_x, u_y, d)`` with ``u`` the outward
    unit normal in local coordinates and ``d = u . v_k`` (the origin is inside when all d > 0)."""
    e = np.roll(v, -1, axis=0) - v
    u = np.column_stack([e[:, 1], -e[:, 0]])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    d = np.sum(u * v, axis=1)
    return np.column_stack([u, d])


def shrink(v: np.ndarray, margin_m: float) -> np.ndarray:
    """The polygon with every edge moved inward by ``margin_m`` (vertices of the result).

    Only meaningful for ``margin_m`` below the polygon's inradius about its origin (callers check:
    a larger margin leaves no opening)."""
    if margin_m == 0:
        return v.copy()
    ed = local_edges(v)
    n = v.shape[0]
    out = np.empty_like(v)
    for k in range(n):
        a, b = ed[k - 1], ed[k]  # edges meeting at vertex k
        m = np.array([[a[0], a[1]], [b[0], b[1]]])
        out[k] = np.linalg.solve(m, [a[2] - margin_m, b[2] - margin_m])
    return out


def shrink_problem(v: np.ndarray, margin_m: float) -> str | None:
    """Why moving every edge of ``v`` inward by ``margin_m`` leaves no proper opening, or None
    (an edge vanishes or turns around when the margin reaches the polygon's inradius)."""
    if margin_m <= 0:
        return None
    w = shrink(v, margin_m)
    e0 = np.roll(v, -1, axis=0) - v
    e1 = np.roll(w, -1, axis=0) - w
    if np.any(np.sum(e0 * e1, axis=1) <= 1e-9 * np.sum(e0 * e0, axis=1)):
        return f"a margin of {margin_m:g} m leaves no opening (an edge vanishes)"
    return None


def inradius(v: np.ndarray) -> float:
    """Distance from the origin to the nearest edge (negative when outside)."""
    return float(local_edges(v)[:, 2].min())


def circumradius(v: np.ndarray) -> float:
    """Distance from the origin to the farthest vertex."""
    return float(np.linalg.norm(v, axis=1).max())


def world_edges(opening_m: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Edges of a local opening (n, 2) in the world: rows ``(u_x, u_y, u_z, d)``, ``u`` the outward
    in-plane normal (world) and ``d`` the offset from the gate's centre, (n, 4)."""
    ed = local_edges(opening_m)
    out = np.empty((ed.shape[0], 4))
    out[:, :3] = ed[:, :2] @ rotation[:, :2].T
    out[:, 3] = ed[:, 2]
    return out


def frame_clearance_m(
    edges: np.ndarray, center_m: np.ndarray, position_m: np.ndarray, body_z: np.ndarray, reach_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Clearance of a frame disc in a planar opening (issue 11's frame-fit test), vectorised.

    The frame is a disc of radius ``reach_m`` (arm length + frame margin) in the body x-y plane
    (normal ``body_z``); its extent along an in-plane direction ``u`` is
    ``reach sqrt(1 - (u . z_b)^2)``.  The clearance is
    ``min_k d_k - u_k . (p - c) - reach sqrt(1 - (u_k . z_b)^2)`` (>= 0: the disc fits).

    Parameters
    ----------
    edges : (V, 4)        world edges of the opening, :func:`world_edges`
    center_m : (3,)       the section's centre
    position_m, body_z : (N, 3)
    reach_m : (N,)

    Returns
    -------
    clearance_m : (N,)
    edge : (N,) int       the limiting edge
    """
    p = np.atleast_2d(position_m) - center_m
    z = np.atleast_2d(body_z)
    u = edges[:, :3]
    uz = z @ u.T  # (N, V)
    extent = np.asarray(reach_m, float).reshape(-1, 1) * np.sqrt(np.maximum(1.0 - uz * uz, 0.0))
    slack = edges[:, 3][None, :] - p @ u.T - extent
    k = np.argmin(slack, axis=1)
    return slack[np.arange(slack.shape[0]), k], k
