"""Obstacle primitives: box, vertical cylinder (a trunk), wall with rectangular or circular windows,
and tube (a bent pipe: a polyline and a radius).

Each is a frozen dataclass with

- ``surface_points(spacing_m) -> (n, 3)``: points on its surface no farther than ``spacing_m``
  apart along the surface, so every surface point lies within ``spacing_m`` of a sample (the
  verdict's margin is at least the spacing: then a frame clear of the samples by the margin is
  clear of the surface);
- ``contains(points (n, 3)) -> (n,) bool``: inside the solid (a tube is a thin shell: never).

Poses use the scenario conventions (:mod:`morphquad.scenarios.geometry`): ``rotation`` is the
world-from-local matrix ``Rz(yaw) Ry(pitch) Rx(roll)``.  A wall's local x is its thickness (its
normal), local y its width and local z its height; windows sit in the local y-z plane at an
offset ``(y, z)`` from the wall's centre.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np


def _grid(a: float, b: float, s: float) -> np.ndarray:
    """A grid on [-a/2, a/2] x [-b/2, b/2] with spacing at most ``s``, edges included, (n, 2)."""
    u = np.linspace(-a / 2, a / 2, max(2, math.ceil(a / s) + 1))
    v = np.linspace(-b / 2, b / 2, max(2, math.ceil(b / s) + 1))
    g = np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1)
    return g.reshape(-1, 2)


def _box_faces_local(size: np.ndarray, s: float) -> np.ndarray:
    """Samples of the six faces of an axis-aligned box of ``size`` centred at 0, (n, 3)."""
    out = []
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        g = _grid(size[i], size[j], s)
        for sign in (-1.0, 1.0):
            f = np.empty((len(g), 3))
            f[:, axis] = sign * size[axis] / 2
            f[:, i], f[:, j] = g[:, 0], g[:, 1]
            out.append(f)
    return np.concatenate(out)


def _disc(radius: float, s: float) -> np.ndarray:
    """Samples of a disc of ``radius`` in the x-y plane, (n, 2): rings at most ``s`` apart."""
    rings = max(1, math.ceil(radius / s))
    out = [np.zeros((1, 2))]
    for k in range(1, rings + 1):
        r = radius * k / rings
        n = max(6, math.ceil(2 * math.pi * r / s))
        a = np.linspace(0, 2 * math.pi, n, endpoint=False)
        out.append(np.column_stack([r * np.cos(a), r * np.sin(a)]))
    return np.concatenate(out)


def _cylinder_side(radius: float, length: float, s: float) -> np.ndarray:
    """Samples of the side of a cylinder about local z, z in [0, length], (n, 3)."""
    n = max(6, math.ceil(2 * math.pi * radius / s))
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    z = np.linspace(0, length, max(2, math.ceil(length / s) + 1))
    aa, zz = np.meshgrid(a, z, indexing="ij")
    return np.column_stack([radius * np.cos(aa.ravel()), radius * np.sin(aa.ravel()), zz.ravel()])


@dataclass(frozen=True)
class Box:
    """A solid box: ``center_m`` (3,), ``size_m`` (3,) along its local axes, ``rotation`` (3, 3)."""

    center_m: np.ndarray
    size_m: np.ndarray
    rotation: np.ndarray

    def surface_points(self, spacing_m: float) -> np.ndarray:
        return self.center_m + _box_faces_local(self.size_m, spacing_m) @ self.rotation.T

    def contains(self, points: np.ndarray) -> np.ndarray:
        local = (points - self.center_m) @ self.rotation
        return np.all(np.abs(local) <= self.size_m / 2, axis=1)


@dataclass(frozen=True)
class Cylinder:
    """A solid vertical cylinder (a trunk): ``base_m`` (3,) the centre of its bottom, ``radius_m``,
    ``height_m`` (up, world z)."""

    base_m: np.ndarray
    radius_m: float
    height_m: float

    def surface_points(self, spacing_m: float) -> np.ndarray:
        side = _cylinder_side(self.radius_m, self.height_m, spacing_m)
        cap = _disc(self.radius_m, spacing_m)
        caps = [np.column_stack([cap, np.full(len(cap), z)]) for z in (0.0, self.height_m)]
        return self.base_m + np.concatenate([side, *caps])

    def contains(self, points: np.ndarray) -> np.ndarray:
        d = points - self.base_m
        return (np.hypot(d[:, 0], d[:, 1]) <= self.radius_m) & (d[:, 2] >= 0) & (d[:, 2] <= self.height_m)


@dataclass(frozen=True)
class Window:
    """An opening through a wall, in the wall's local y-z plane.

    Attributes
    ----------
    shape : ``"rectangle"`` (``width_m`` along local y, ``height_m`` along local z) or ``"circle"``
        (``radius_m``)
    center_m : (2,) offset (y, z) from the wall's centre
    """

    shape: str
    center_m: np.ndarray
    width_m: float = 0.0
    height_m: float = 0.0
    radius_m: float = 0.0

    def inside(self, yz: np.ndarray) -> np.ndarray:
        """Strictly inside the opening, for local (y, z) points (n, 2)."""
        d = yz - self.center_m
        if self.shape == "circle":
            return np.hypot(d[:, 0], d[:, 1]) < self.radius_m
        return (np.abs(d[:, 0]) < self.width_m / 2) & (np.abs(d[:, 1]) < self.height_m / 2)

    def half_extent(self) -> np.ndarray:
        """Half the bounding box of the opening along (y, z), (2,)."""
        if self.shape == "circle":
            return np.array([self.radius_m, self.radius_m])
        return np.array([self.width_m / 2, self.height_m / 2])

    def rim_local(self, thickness_m: float, s: float) -> np.ndarray:
        """Samples of the opening's inner surface through a wall of ``thickness_m``, local (n, 3)."""
        xs = np.linspace(-thickness_m / 2, thickness_m / 2, max(2, math.ceil(thickness_m / s) + 1))
        if self.shape == "circle":
            n = max(6, math.ceil(2 * math.pi * self.radius_m / s))
            a = np.linspace(0, 2 * math.pi, n, endpoint=False)
            yz = self.center_m + self.radius_m * np.column_stack([np.cos(a), np.sin(a)])
        else:
            w, h = self.width_m, self.height_m
            ny, nz = max(2, math.ceil(w / s) + 1), max(2, math.ceil(h / s) + 1)
            ys, zs = np.linspace(-w / 2, w / 2, ny), np.linspace(-h / 2, h / 2, nz)
            yz = self.center_m + np.concatenate(
                [
                    np.column_stack([ys, np.full(ny, -h / 2)]),
                    np.column_stack([ys, np.full(ny, h / 2)]),
                    np.column_stack([np.full(nz, -w / 2), zs]),
                    np.column_stack([np.full(nz, w / 2), zs]),
                ]
            )
        xx = np.repeat(xs, len(yz))
        return np.column_stack([xx, np.tile(yz, (len(xs), 1))])


@dataclass(frozen=True)
class Wall:
    """A solid wall (a box of ``size_m`` = (thickness, width, height)) with openings ``windows``."""

    center_m: np.ndarray
    size_m: np.ndarray
    rotation: np.ndarray
    windows: tuple[Window, ...] = ()

    def _in_window(self, yz: np.ndarray) -> np.ndarray:
        out = np.zeros(len(yz), dtype=bool)
        for w in self.windows:
            out |= w.inside(yz)
        return out

    def surface_points(self, spacing_m: float) -> np.ndarray:
        local = _box_faces_local(self.size_m, spacing_m)
        on_face = np.abs(np.abs(local[:, 0]) - self.size_m[0] / 2) < 1e-12
        keep = ~(on_face & self._in_window(local[:, 1:]))
        parts = [local[keep]] + [w.rim_local(float(self.size_m[0]), spacing_m) for w in self.windows]
        return self.center_m + np.concatenate(parts) @ self.rotation.T

    def contains(self, points: np.ndarray) -> np.ndarray:
        local = (points - self.center_m) @ self.rotation
        in_box = np.all(np.abs(local) <= self.size_m / 2, axis=1)
        return in_box & ~self._in_window(local[:, 1:])


def polyline_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance from each of ``points`` (n, 3) to the polyline through ``vertices`` (k, 3), (n,)."""
    best = np.full(len(points), np.inf)
    for a, b in itertools.pairwise(vertices):
        ab = b - a
        t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-300), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * ab), axis=1))
    return best


def _frame(axis: np.ndarray) -> np.ndarray:
    """Two unit vectors orthogonal to ``axis`` (unit) and to each other, as columns (3, 2)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    return np.column_stack([e1, np.cross(axis, e1)])


@dataclass(frozen=True)
class Tube:
    """A bent pipe: a thin shell of ``radius_m`` about the polyline ``points_m`` (k, 3), open at
    both ends (the surface of the union of its segments' capsules, without the end caps)."""

    points_m: np.ndarray
    radius_m: float

    def surface_points(self, spacing_m: float) -> np.ndarray:
        r, s = self.radius_m, spacing_m
        parts = []
        for a, b in itertools.pairwise(self.points_m):
            length = float(np.linalg.norm(b - a))
            axis = (b - a) / length
            side = _cylinder_side(r, length, s)
            e = _frame(axis)
            parts.append(a + side[:, :2] @ e.T + np.outer(side[:, 2], axis))
        n = max(12, math.ceil(4 * math.pi * r * r / (0.5 * s * s)))
        k = np.arange(n) + 0.5
        z = 1 - 2 * k / n
        phi = math.pi * (1 + 5**0.5) * k
        sphere = r * np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
        parts += [joint + sphere for joint in self.points_m[1:-1]]
        pts = np.concatenate(parts)
        keep = polyline_distance(pts, self.points_m) > r * (1 - 1e-9)
        return pts[keep]

    def contains(self, points: np.ndarray) -> np.ndarray:
        return np.zeros(len(points), dtype=bool)


Obstacle = Box | Cylinder | Wall | Tube


def obstacle_points(obstacles: tuple[Obstacle, ...], spacing_m: float) -> np.ndarray:
    """The surface samples of every obstacle, (n, 3) (empty (0, 3) without obstacles)."""
    if not obstacles:
        return np.zeros((0, 3))
    return np.concatenate([o.surface_points(spacing_m) for o in obstacles])


def first_containing(obstacles: tuple[Obstacle, ...], point: np.ndarray) -> int | None:
    """Index of the first obstacle whose solid holds ``point`` (3,), or None."""
    for i, o in enumerate(obstacles):
        if bool(o.contains(np.asarray(point, dtype=float)[None, :])[0]):
            return i
    return None
