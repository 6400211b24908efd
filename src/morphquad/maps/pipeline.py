"""The map pipeline's front half: the raw points' index, the occupancy grid with the frame's
clearance, the front-end route and the convex corridor, each stage timed.

With gates (``via_m``) the route has one leg per gate: start -> gate 1 -> ... -> goal, each leg
searched and covered on its own (the index and the grid are built once), so every gate's
centre is a route point at the end of one leg's last polytope and the start of the next one's
first: a plan whose pieces meet at the gate crosses it inside the corridor.

The frame the route is searched for is the ball that holds it at any attitude: radius
``hypot(l + m, h/2) + clearance`` with ``l`` the shortest arm of a morphing vehicle (or the
rigid arm), ``m`` the frame margin, ``h`` the rotor-plane thickness and the clearance at least
the points' spacing.  The planner then fits the disc itself, at its attitude and arm length,
inside every face of the corridor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from morphquad.errors import NoPassageError
from morphquad.maps.corridor import CorridorOptions, Polytope, cover, shortcut
from morphquad.maps.grid import (
    ASTAR_BUDGET,
    ROUTE_PAD_M,
    PointIndex,
    ball_radius_m,
    check_endpoint,
    check_grid_size,
    clearance_grid,
    find_route,
)
from morphquad.maps.spec import MapSpec


@dataclass(frozen=True)
class StageTimings:
    """Wall time of each stage, s: the points' bucket index, the occupancy grid with the frame's
    clearance (GCOPTER's voxel map + dilation), the route search with its shortcut, the
    corridor."""

    index_s: float
    grid_s: float
    route_s: float
    corridor_s: float

    @property
    def total_s(self) -> float:
        """Sum of the stages, s."""
        return self.index_s + self.grid_s + self.route_s + self.corridor_s


@dataclass(frozen=True)
class Corridor:
    """The corridor a plan through a map is made in.

    Attributes
    ----------
    polytopes : tuple of :class:`~morphquad.maps.corridor.Polytope`, start to goal
    junctions_m : (len(polytopes) - 1, 3) a point deep inside each consecutive pair (their overlap)
    route_m : (k, 3) the front end's shortcut route, start to goal
    ball_radius_m : float   the ball the route was searched for (frame at any attitude + clearance)
    clearance_m : float     kept between the frame and the raw points (>= the points' spacing)
    index : PointIndex      the raw points, for the verdict
    stages : StageTimings
    explored_cells, grid_cells : int   cells the route search visited (all legs), of the grid's
    leg_polytopes : tuple of int       polytopes of each leg (start -> gate 1 -> ... -> goal), in
                                       order; they sum to ``len(polytopes)``.  The junction
                                       between two legs is the gate's centre
    """

    polytopes: tuple[Polytope, ...]
    junctions_m: np.ndarray
    route_m: np.ndarray
    ball_radius_m: float
    clearance_m: float
    index: PointIndex = field(repr=False)
    stages: StageTimings
    explored_cells: int
    grid_cells: int
    leg_polytopes: tuple[int, ...] = ()

    @property
    def legs(self) -> tuple[int, ...]:
        """Polytopes of each leg (one leg when the route has no gate)."""
        return self.leg_polytopes or (len(self.polytopes),)


def map_clearance_m(spec: MapSpec, clearance_margin_m: float) -> float:
    """The clearance a plan keeps from the raw points: the larger of the planner's clearance
    margin and the points' spacing (a frame between two samples must not touch the surface)."""
    return max(float(clearance_margin_m), float(spec.spacing_m))


def build_corridor(
    spec: MapSpec,
    start_m: np.ndarray,
    goal_m: np.ndarray,
    *,
    arm_length_m: float,
    frame_margin_m: float,
    thickness_m: float,
    clearance_m: float,
    options: CorridorOptions | None = None,
    source: str = "map",
    astar_budget: float = ASTAR_BUDGET,
    route_pad_m: float = ROUTE_PAD_M,
    via_m: np.ndarray | None = None,
    via_names: tuple[str, ...] = (),
) -> Corridor:
    """Index, grid, route and corridor for a frame of arm ``arm_length_m`` (the shortest one a
    morphing vehicle reaches) from ``start_m`` to ``goal_m`` (3,), through the gate centres
    ``via_m`` (k, 3) in order (``via_names``: how a message names each, default ``gate i``); the
    route keeps ``route_pad_m`` more from the obstacles where the detour is worth it
    (:func:`~morphquad.maps.grid.find_route`).

    Raises
    ------
    MapInputError
        The grid is above the memory cap, or the start, a gate or the goal is outside the
        bounds, inside an obstacle or too near a point for the frame (named, nothing computed).
    NoPassageError
        No route for the frame, naming where the search stopped (and the leg).
    """
    check_grid_size(spec, source)  # before anything is allocated
    t0 = time.perf_counter()
    index = PointIndex.build(spec.points_m, spec.bounds_m)
    radius = ball_radius_m(arm_length_m, frame_margin_m, thickness_m, clearance_m)
    via = np.asarray(via_m if via_m is not None else np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    names = tuple(via_names) or tuple(f"gate {i}" for i in range(len(via)))
    stops = [np.asarray(start_m, float), *via, np.asarray(goal_m, float)]
    labels = ("start", *names, "goal")
    for p, name in zip(stops, labels, strict=True):
        check_endpoint(spec, index, p, name, radius, source)
    t1 = time.perf_counter()
    grid = clearance_grid(spec, radius, source)
    t2 = time.perf_counter()
    routes = []
    for k in range(len(stops) - 1):
        try:
            routes.append(find_route(grid, stops[k], stops[k + 1], astar_budget=astar_budget, pad_m=route_pad_m))
        except NoPassageError as exc:
            if len(stops) == 2:
                raise
            raise NoPassageError(exc.stopped_at_m, f"{labels[k]} -> {labels[k + 1]}: {exc}") from None
    del grid
    t3 = time.perf_counter()
    # faces at least the frame's ball from the seed where the points allow (the route itself may
    # come within half a voxel diagonal less of a point: the face through it is then that near)
    polys: list = []
    joints: list = []
    legs = []
    for k, route in enumerate(routes):
        leg = cover(route.points_m, index, spec.bounds_m, radius, options)
        # the fewest polytopes whose overlaps each hold the frame's ball (consecutive ones always join)
        leg, inner = shortcut(leg, radius)
        if k > 0:
            joints.append(stops[k][None, :])  # the gate: the seed end of the last leg, start of this one
        joints.append(inner)
        polys += leg
        legs.append(len(leg))
    t4 = time.perf_counter()
    return Corridor(
        polytopes=tuple(polys),
        junctions_m=np.concatenate(joints).reshape(-1, 3),
        route_m=np.concatenate([r.points_m[: len(r.points_m) - (k < len(routes) - 1)] for k, r in enumerate(routes)]),
        ball_radius_m=radius,
        clearance_m=float(clearance_m),
        index=index,
        stages=StageTimings(t1 - t0, t2 - t1, t3 - t2, t4 - t3),
        explored_cells=sum(r.explored_cells for r in routes),
        grid_cells=routes[0].grid_cells,
        leg_polytopes=tuple(legs) if len(routes) > 1 else (),
    )
