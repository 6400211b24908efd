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
