"""The places a plan must pass, one :class:`Crossing` per ball or gate section, in flight order.

A ball is one crossing (paper eqs. 9-11).  A planar gate is one crossing in its plane; a tunnel
(``length_m > 0``) is ``midpoints + 2`` crossings: its entry, its inner sections and its exit,
ordered in the direction the track comes from.  The same objects serve the planner (which
shrinks the opening further by its clearance margin), the plan's verdict and the flown check, so
all three measure the frame the same way (:func:`Crossing.clearance_m`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError
from morphquad.scenarios.geometry import frame_clearance_m, shrink, world_edges
from morphquad.scenarios.geometry import local_edges as _local_edges
from morphquad.scenarios.schema import Scenario


@dataclass(frozen=True)
class Crossing:
    """One ball or one gate section.

    Attributes
    ----------
    waypoint : int                the scenario waypoint (0-based)
    section : int                 0 for a ball or plain gate; a tunnel's sections 0, 1, ... in flight order
    shape : str                   ``"ball"`` or the gate's shape
    center_m : ndarray (3,)       the ball's centre or the section's centre (world)
    radius_m : float              the ball's hole radius; a gate's circumradius (plots)
    rotation : ndarray (3, 3) or None   world from gate (columns: local x, y, normal)
    opening_m : ndarray (V, 2) or None  the opening in local (x, y), shrunk by the gate's ``margin_m``
    """

    waypoint: int
    section: int
    shape: str
    center_m: np.ndarray
    radius_m: float
    rotation: np.ndarray | None = None
    opening_m: np.ndarray | None = None

    @property
    def is_ball(self) -> bool:
        """True for a ball."""
        return self.opening_m is None

    @property
    def normal(self) -> np.ndarray | None:
        """The gate's normal (world), None for a ball."""
        return None if self.rotation is None else self.rotation[:, 2]

    @property
    def label(self) -> str:
        """``"waypoint 3"`` or ``"waypoint 3 section 1"`` (0-based, as in every error message)."""
        return f"waypoint {self.waypoint}" + (f" section {self.section}" if self.section else "")

    def planar(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rotation, opening_m)`` of a gate section.

        Raises
        ------
        OptionsError
            For a ball (it has neither).
        """
        if self.opening_m is None or self.rotation is None:
            raise OptionsError(f"{self.label} is a ball: it has no opening polygon")
        return self.rotation, self.opening_m

    def edges(self) -> np.ndarray:
        """World edges ``(u, d)`` of the opening, (V, 4) (:func:`~morphquad.scenarios.geometry.world_edges`)."""
        rot, opening = self.planar()
        return world_edges(opening, rot)

    def world_opening(self) -> np.ndarray:
        """The opening's vertices in the world, (V, 3)."""
        rot, opening = self.planar()
        return self.center_m + opening @ rot[:, :2].T

    def clearance_m(self, position_m, body_z, arm_length_m, frame_margin_m: float = 0.0) -> np.ndarray:
        """How far the frame (a disc of radius ``arm + frame_margin`` in the body x-y plane) stays
        inside, m, (N,): ball ``delta - reach - |p - o|``; gate
        :func:`~morphquad.scenarios.geometry.frame_clearance_m`.  Negative: it touches or misses.

        ``position_m``, ``body_z`` (N, 3) (body_z unused for a ball), ``arm_length_m`` (N,).
        """
        p = np.atleast_2d(np.asarray(position_m, float))
        reach = np.asarray(arm_length_m, float).reshape(-1) + frame_margin_m
        if self.is_ball:
            return self.radius_m - reach - np.linalg.norm(p - self.center_m, axis=1)
        return frame_clearance_m(self.edges(), self.center_m, p, np.atleast_2d(body_z), reach)[0]

    def level_chord_m(self) -> float:
        """The longest chord of the opening along its level in-plane direction (normal x world up),
        m: the room a level frame (body z up) has, whose footprint in the plane is a segment
        along that direction.  A horizontal gate (normal vertical) gets its longest chord."""
        rot, v = self.planar()
        n = rot[:, 2]
        h = np.cross(n, [0.0, 0.0, 1.0])
        if np.linalg.norm(h) < 1e-9:
            dirs = [np.array([np.cos(a), np.sin(a)]) for a in np.linspace(0, np.pi, 90, endpoint=False)]
        else:
            h = h / np.linalg.norm(h)
            d = np.array([h @ rot[:, 0], h @ rot[:, 1]])
            dirs = [d / np.linalg.norm(d)]
        best = 0.0
        for d in dirs:
            perp = np.array([-d[1], d[0]])
            offs = v @ perp
            for o in np.linspace(offs.min(), offs.max(), 201)[1:-1]:
                lo, hi = -np.inf, np.inf  # the line {o * perp + s d} inside every edge
                for ux, uy, dk in _local_edges(v):
                    a = ux * d[0] + uy * d[1]
                    b = dk - o * (ux * perp[0] + uy * perp[1])
                    if abs(a) < 1e-12:
                        if b < 0:
                            lo, hi = 1.0, 0.0
                        continue
                    if a > 0:
                        hi = min(hi, b / a)
                    else:
                        lo = max(lo, b / a)
                best = max(best, hi - lo)
        return float(best)

    def plane_offset_m(self, position_m) -> np.ndarray:
        """Signed distance from the section's plane along the normal, (N,) (0 for a ball)."""
        p = np.atleast_2d(np.asarray(position_m, float))
        if self.is_ball:
            return np.zeros(p.shape[0])
        return (p - self.center_m) @ self.normal

    def attitude_deg(self, body_z) -> tuple[np.ndarray, np.ndarray]:
        """``(tilt_to_normal, bank_in_plane)`` in degrees of body z axes (N, 3) at this gate.

        ``tilt_to_normal`` is the angle between the body z axis and the gate's normal line, 0..90
        (0: the frame's disc lies in the gate's plane, its largest footprint; 90: the body z axis
        lies in the plane, e.g. a level frame in a standing gate); ``bank_in_plane`` the angle of the
        body z axis' projection on the plane from the
        gate's local x axis (0: upright in a standing gate, +-90: knife edge).  NaN for a ball.
        """
        z = np.atleast_2d(np.asarray(body_z, float))
        if self.is_ball:
            nan = np.full(z.shape[0], np.nan)
            return nan, nan
        r, _ = self.planar()
        tilt = np.degrees(np.arccos(np.clip(np.abs(z @ r[:, 2]), 0.0, 1.0)))
        bank = np.degrees(np.arctan2(z @ r[:, 1], z @ r[:, 0]))
        return tilt, bank


def _section_offsets(scenario: Scenario, i: int) -> list[float]:
    """Offsets along the normal of waypoint ``i``'s sections, in flight order (entry first)."""
    w = scenario.waypoints[i]
    g = w.gate
    if g is None or g.length_m <= 0:
        return [0.0]
    k = g.midpoints + 1
    offs = [-0.5 * g.length_m + j * g.length_m / k for j in range(k + 1)]
    prev = scenario.start.position_m if i == 0 else scenario.waypoints[i - 1].center_m
    if float(np.dot(prev - w.center_m, g.normal)) > 0:  # coming from the positive side: enter at +L/2
        offs = offs[::-1]
    return offs


def crossings(scenario: Scenario) -> tuple[Crossing, ...]:
    """Every crossing of ``scenario`` in flight order (module docstring)."""
    out = []
    for i, w in enumerate(scenario.waypoints):
        g = w.gate
        if g is None:
            out.append(Crossing(i, 0, "ball", np.asarray(w.center_m, float), float(w.radius_m)))
            continue
        opening = shrink(g.vertices_m, g.margin_m)
        for j, off in enumerate(_section_offsets(scenario, i)):
            out.append(
                Crossing(
                    i,
                    j,
                    g.shape,
                    np.asarray(w.center_m, float) + off * g.normal,
                    float(w.radius_m),
                    g.rotation,
                    opening,
                )
            )
    return tuple(out)


def crossing_arrays(items: tuple[Crossing, ...]) -> dict[str, np.ndarray]:
    """Arrays (for a ``plan.npz``) from which :func:`crossings_from_arrays` rebuilds ``items``."""
    n = len(items)
    vmax = max([3] + [c.opening_m.shape[0] for c in items if c.opening_m is not None])
    rot = np.tile(np.eye(3), (n, 1, 1))
    opening = np.full((n, vmax, 2), np.nan)
    nvert = np.zeros(n, dtype=np.int64)
    for k, c in enumerate(items):
        if c.opening_m is not None:
            rot[k] = c.rotation
            opening[k, : c.opening_m.shape[0]] = c.opening_m
            nvert[k] = c.opening_m.shape[0]
    return {
        "crossing_waypoint": np.array([c.waypoint for c in items], dtype=np.int64),
        "crossing_section": np.array([c.section for c in items], dtype=np.int64),
        "crossing_shape": np.array([c.shape for c in items], dtype=np.str_),  # (text even when empty)
        "crossing_center_m": np.array([c.center_m for c in items], dtype=float).reshape(-1, 3),
        "crossing_radius_m": np.array([c.radius_m for c in items], dtype=float),
        "crossing_rotation": rot,
        "crossing_opening_m": opening,
        "crossing_nvert": nvert,
    }


def crossings_from_arrays(a) -> tuple[Crossing, ...]:
    """Inverse of :func:`crossing_arrays` (``a`` a mapping of those arrays)."""
    out = []
    for k in range(len(a["crossing_radius_m"])):
        m = int(a["crossing_nvert"][k])
        ball = m == 0
        out.append(
            Crossing(
                int(a["crossing_waypoint"][k]),
                int(a["crossing_section"][k]),
                str(a["crossing_shape"][k]),
                np.asarray(a["crossing_center_m"][k], float),
                float(a["crossing_radius_m"][k]),
                None if ball else np.asarray(a["crossing_rotation"][k], float),
                None if ball else np.asarray(a["crossing_opening_m"][k, :m], float),
            )
        )
    return tuple(out)
