"""A map scenario as the planner sees it: the corridor's polytopes assigned to pieces, the frame's
clearance from the raw points as a dense check, and the starting point.

Each polytope of :func:`~morphquad.maps.pipeline.build_corridor` gets ``pieces_per_polytope``
consecutive pieces; every quadrature sample of a piece keeps the frame inside its polytope's
faces (the ``corridor`` row: ``u . p + (l + m) sqrt(1 - (u . z_b)^2) + (h/2) |u . z_b| <= d - c``,
:func:`~morphquad.planning.kernels.penalty.corridor_penalty`, ``c`` the map clearance), so a
junction between two pieces lies in both polytopes.  Every face passes through or beyond a raw
point, so a frame ``c`` inside every face keeps ``c`` from the points; the verdict measures that
distance against the raw points themselves (``map_clearance``,
:func:`~morphquad.maps.verdict.map_clearance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.maps.grid import PointIndex
from morphquad.maps.pipeline import Corridor
from morphquad.maps.verdict import MapClearance, map_clearance

MAP_PIECES_PER_POLYTOPE = 2
"""Pieces of a map plan in each corridor polytope (one plan stage)."""
GUESS_SLOWDOWNS = (1.3, 1.8, 2.5, 3.5, 5.0)
"""The first guess flies the route this many times slower than the rest-to-rest bang-bang time:
the first of these whose rotor thrusts stay within their range (:func:`first_guess`)."""
MIN_PIECE_S = 0.05
"""No piece of the first guess is shorter than this, s."""
"""How far inside the map clearance the dense verdict still accepts a sample, m."""


@dataclass(frozen=True)
class CorridorPieces:
    """The kernel's view of the corridor.

    Attributes
    ----------
    piece_poly : (M,) int64     the polytope of each piece
    faces : (P, F, 4)           faces ``(u, d)`` of each polytope (zero rows past its count)
    half_thickness_m : float    half the frame's rotor-plane thickness
    """

    piece_poly: np.ndarray
    faces: np.ndarray
    half_thickness_m: float

    @property
    def max_faces(self) -> int:
        """Faces of the largest polytope (the multiplier slots a sample needs)."""
        return int(self.faces.shape[1])


def corridor_pieces(corridor: Corridor, pieces_per_polytope: int, thickness_m: float) -> CorridorPieces:
    """``pieces_per_polytope`` consecutive pieces per polytope of ``corridor``."""
    polys = corridor.polytopes
    f = max(len(p.halfspaces) for p in polys)
    faces = np.zeros((len(polys), f, 4))
    for k, p in enumerate(polys):
        faces[k, : len(p.halfspaces)] = p.halfspaces
    piece_poly = np.repeat(np.arange(len(polys), dtype=np.int64), int(pieces_per_polytope))
    return CorridorPieces(piece_poly, np.ascontiguousarray(faces), 0.5 * float(thickness_m))


@dataclass(frozen=True)
class MapCheck:
    """The frame's clearance from the raw points and the bounds, for the dense verdict (and a
    flight's check against the map).

    ``distance_m`` of each sample is the smaller of the distance to the points and (the room
    inside the bounds + the margin), so one check ``>= margin_m`` covers both.

    Attributes
    ----------
    index : PointIndex       the raw points (the corridor's index)
    bounds_m : (2, 3)        the map's bounds [low; high], m
    frame_margin_m, thickness_m : float   the vehicle's frame margin and rotor-plane thickness, m
    margin_m : float         the clearance kept from the points, m
    """

    index: PointIndex
    bounds_m: np.ndarray
    frame_margin_m: float
    thickness_m: float
    margin_m: float

    def clearance(
        self, times_s: np.ndarray, position_m: np.ndarray, body_z: np.ndarray, arm_m: np.ndarray
    ) -> MapClearance:
        """:func:`~morphquad.maps.verdict.map_clearance` at these samples."""
        return map_clearance(
            self.index,
            self.bounds_m,
            times_s,
            position_m,
            body_z,
            arm_m,
            frame_margin_m=self.frame_margin_m,
            thickness_m=self.thickness_m,
            margin_m=self.margin_m,
        )

    def distances_m(self, times_s, position_m, body_z, arm_m) -> np.ndarray:
        """Per sample: ``min(distance to the points, room inside the bounds + margin)``, (N,)."""
        from morphquad.maps.verdict import frame_reach_m

        c = self.clearance(times_s, position_m, body_z, arm_m)
        faces = np.vstack([np.eye(3), -np.eye(3)])
        offsets = np.concatenate([self.bounds_m[1], -self.bounds_m[0]])
        radius = np.asarray(arm_m, dtype=float) + self.frame_margin_m
        room = (offsets[None, :] - position_m @ faces.T - frame_reach_m(faces, body_z, radius, self.thickness_m)).min(
            axis=1
        )
        return np.minimum(c.distances_m, room + self.margin_m)


def smooth_junctions(corridor: Corridor, rounds: int = 30) -> np.ndarray:
    """The junctions pulled straight (an elastic band): each moves toward the midpoint of its
    neighbours as far as it stays as deep in both its polytopes as the frame's ball (or as it
    was, if less), (P - 1, 3).  The route's kinks at a gap are grid steps a few centimetres long;
    a plan through them at speed would start with lateral accelerations of tens of g.  The
    junctions between legs (the gates' centres) stay where they are."""
    polys = corridor.polytopes
    pts = np.vstack([corridor.route_m[0], corridor.junctions_m, corridor.route_m[-1]])
    need = [
        min(corridor.ball_radius_m, float(min(polys[j].depth_m(pts[j + 1])[0], polys[j + 1].depth_m(pts[j + 1])[0])))
        for j in range(len(polys) - 1)
    ]
    gates = set((np.cumsum(corridor.legs)[:-1]).tolist())  # pts index of each gate junction
    for _ in range(rounds):
        for j in range(1, len(pts) - 1):
            if j in gates:
                continue
            target = 0.5 * (pts[j - 1] + pts[j + 1])
            a, b = polys[j - 1], polys[j]
            step = 1.0
            for _try in range(6):
                cand = pts[j] + step * (target - pts[j])
                if min(float(a.depth_m(cand)[0]), float(b.depth_m(cand)[0])) >= need[j - 1]:
                    pts[j] = cand
                    break
                step *= 0.5
    return pts[1:-1]


def map_guess(
    problem,
    corridor: Corridor,
    vehicle,
    opts,
    limits=None,
    slowdown: float = 1.3,
    junctions_m: np.ndarray | None = None,
) -> np.ndarray:
    """The first decision vector of a map plan: within each polytope the pieces' junctions
    evenly on the straight line from its entry to its exit (the route points between
    consecutive polytopes), the arm at its shortest (the optimiser lengthens it where there is
    room), the junctions' times from a rest-to-rest bang-bang profile along the route (the
    horizontal acceleration the tilt bound allows, if any) slowed by ``slowdown``; each gate's
    crossing variables at its centre (:func:`~morphquad.planning.problem.guess.gate_variables`),
    its arm at mid-range.
    ``opts`` is the planner's :class:`~morphquad.planning.options.GuessOptions`; ``junctions_m``
    the :func:`smooth_junctions` of ``corridor`` if already computed (P - 1, 3)."""
    from morphquad.planning.problem.guess import gate_variables

    lay = problem.layout
    polys = corridor.polytopes
    k = int(problem.M // len(polys))
    joints = smooth_junctions(corridor) if junctions_m is None else junctions_m
    ends = np.vstack([corridor.route_m[0], joints, corridor.route_m[-1]])
    pts = []
    for i in range(len(polys)):
        a, b = ends[i], ends[i + 1]
        for m in range(1, k + 1):
            if i == len(polys) - 1 and m == k:
                break
            pts.append(a + m / k * (b - a))
    pts_a = np.array(pts).reshape(-1, 3)
    path = np.vstack([ends[0], pts_a, ends[-1]])
    lengths = np.maximum(np.linalg.norm(np.diff(path, axis=0), axis=1), 1e-3)
    acc = opts.initial_accel_mps2 or 0.5 * GRAVITY_MPS2 * np.sqrt(max(vehicle.thrust_to_weight**2 - 1.0, 0.25))
    if limits is not None and limits.max_tilt_deg is not None and limits.max_tilt_deg < 90:
        acc = min(acc, 0.8 * GRAVITY_MPS2 * np.tan(np.radians(limits.max_tilt_deg)))
    arc = np.concatenate([[0.0], np.cumsum(lengths)])
    total_len = arc[-1]
    # rest to rest, accelerating over the first half of the route and braking over the second
    t_half = np.sqrt(total_len / acc)
    t_at = np.where(
        arc <= total_len / 2, np.sqrt(2 * arc / acc), 2 * t_half - np.sqrt(2 * np.maximum(total_len - arc, 0.0) / acc)
    )
    durations = np.maximum(np.diff(t_at) * slowdown, MIN_PIECE_S)
    from morphquad.planning.kernels.maps import tau_from_time

    tau = tau_from_time(durations)
    free = np.ones(len(pts_a), dtype=bool)
    free[problem.waypoint_rows] = False  # the gates' rows: their own variables
    if lay.morphing:
        xi = np.column_stack([pts_a[free], np.full(int(free.sum()), vehicle.arm_length_min_m)])
    else:
        xi = pts_a[free]
    gates = problem.gates
    q, _ = gate_variables(gates, np.zeros((gates.size, 3)), 0.0)
    s = np.zeros(gates.size if lay.morphing else 0)
    e = np.zeros(1 if lay.free_end_arm else 0)
    return lay.join(tau, q, s, xi[:, : lay.free_dim], e, np.zeros(lay.sizes[5]))


def first_guess(problem, corridor: Corridor, vehicle, opts, limits, check_set) -> np.ndarray:
    """:func:`map_guess` at the first of :data:`GUESS_SLOWDOWNS` whose dense rotor thrusts stay
    within their range (the last one otherwise): a guess that asks for ten times the thrust
    leaves the augmented Lagrangian stalled far from any feasible plan."""
    from morphquad.errors import MorphquadError
    from morphquad.planning.problem.check import dense_check

    x = None
    joints = smooth_junctions(corridor)  # the same path at every slowdown
    for slow in GUESS_SLOWDOWNS:
        x = map_guess(problem, corridor, vehicle, opts, limits, slow, joints)
        try:
            checks = dense_check(problem.trajectory(x), check_set, problem, 32)
        except MorphquadError:
            continue
        if all(c.satisfied for c in checks if c.name.startswith("rotor_thrust")):
            return x
    assert x is not None
    return x
