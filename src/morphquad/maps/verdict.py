"""The verdict against the raw points: the frame's smallest distance to the map along a whole
trajectory, at the planned (or flown) attitude and arm length — not against the corridor.

The frame is a solid cylinder: the disc of radius ``l + m`` (arm + frame margin) in the body
x-y plane, swept ``h/2`` either side along the body z axis (``h`` the rotor-plane thickness).
A point ``q`` at ``q - p = a z_b + b`` (``b`` in the disc's plane) is at distance
``hypot(max(|a| - h/2, 0), max(|b| - (l + m), 0))`` from it (negative inside: minus the depth).
The verdict also keeps the frame inside the bounds: for each face (``u``, ``d``) the frame's
reach along ``u`` is ``(l + m) sqrt(1 - (u . z_b)^2) + (h/2) |u . z_b|`` (the corridor's face
constraint).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphquad.maps.grid import PointIndex

REACH_M = 0.5
"""Points farther than this beyond the frame are not visited (the distance reads as at least this)."""


@dataclass(frozen=True)
class MapClearance:
    """The frame's clearance from the map along a trajectory.

    Attributes
    ----------
    distance_m : float     smallest distance from the frame to a raw point (negative: inside), m
    bounds_m : float       smallest room between the frame and the bounds' faces, m
    margin_m : float       the clearance the plan must keep from the points
    time_s : float         when the smallest distance occurs
    position_m : (3,)      where the vehicle's centre is then
    nearest_point_m : (3,) the raw point nearest the frame then (NaN beyond ``REACH_M``)
    distances_m : (T,)     the distance at every sample
    """

    distance_m: float
    bounds_m: float
    margin_m: float
    time_s: float
    position_m: np.ndarray
    nearest_point_m: np.ndarray
    distances_m: np.ndarray = field(repr=False)

    @property
    def ok(self) -> bool:
        """True when the frame keeps the margin from every point and stays inside the bounds."""
        return self.distance_m >= self.margin_m and self.bounds_m >= 0.0

    def describe(self) -> str:
        """One line: the smallest distance, when and where, and the margin."""
        p, q = self.position_m, self.nearest_point_m
        near = "" if np.isnan(q).any() else f", nearest point ({q[0]:.3f}, {q[1]:.3f}, {q[2]:.3f}) m"
        return (
            f"frame {self.distance_m * 1e3:.1f} mm from the map (margin {self.margin_m * 1e3:.1f} mm) at "
            f"t = {self.time_s:.3f} s, centre ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m{near}; "
            f"{self.bounds_m * 1e3:.1f} mm inside the bounds"
        )


def frame_reach_m(normals: np.ndarray, body_z: np.ndarray, radius_m: np.ndarray, thickness_m: float) -> np.ndarray:
    """The frame's extent along each unit direction ``normals`` (F, 3) at each sample (``body_z``
    (T, 3), disc radius ``radius_m`` (T,)): ``r sqrt(1 - (u . z_b)^2) + (h/2) |u . z_b|``, (T, F)."""
    uz = body_z @ normals.T
    return radius_m[:, None] * np.sqrt(np.maximum(1.0 - uz * uz, 0.0)) + 0.5 * thickness_m * np.abs(uz)


def map_clearance(
    index: PointIndex,
    bounds_m: np.ndarray,
    times_s: np.ndarray,
    positions_m: np.ndarray,
    body_z: np.ndarray,
    arm_length_m: np.ndarray,
    *,
    frame_margin_m: float,
    thickness_m: float,
    margin_m: float,
) -> MapClearance:
    """The frame's clearance from the raw points and the bounds at every sample.

    Parameters
    ----------
    index : the raw points (:class:`~morphquad.maps.grid.PointIndex`)
    bounds_m : (2, 3) [low; high]
    times_s : (T,)
    positions_m, body_z : (T, 3)   centre and unit thrust axis (world)
    arm_length_m : (T,)
    frame_margin_m, thickness_m : the frame beyond the arm, its rotor-plane thickness, m
    margin_m : the clearance the plan keeps from the points, m
    """
    radius = np.asarray(arm_length_m, dtype=float) + float(frame_margin_m)
    dist, near = index.frame_distance(positions_m, body_z, radius, 0.5 * float(thickness_m), REACH_M)
    k = int(np.argmin(dist))
    faces = np.vstack([np.eye(3), -np.eye(3)])
    offsets = np.concatenate([bounds_m[1], -bounds_m[0]])
    room = offsets[None, :] - positions_m @ faces.T - frame_reach_m(faces, body_z, radius, float(thickness_m))
    return MapClearance(
        distance_m=float(dist[k]),
        bounds_m=float(room.min()),
        margin_m=float(margin_m),
        time_s=float(times_s[k]),
        position_m=np.array(positions_m[k], dtype=float),
        nearest_point_m=np.array(near[k], dtype=float),
        distances_m=dist,
    )
