"""Planner result objects."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from morphquad.flatness.map import FlatnessOptions
from morphquad.model.params import VehicleParams
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.scenarios.crossings import Crossing
from morphquad.scenarios.schema import Limits


@dataclass(frozen=True)
class MapStages:
    """Wall time of each stage of a map plan, s: the raw points' index, the occupancy grid with the
    frame's clearance, the front-end route, the corridor, the optimisation and the dense verdict."""

    index_s: float
    grid_s: float
    route_s: float
    corridor_s: float
    optimise_s: float
    verdict_s: float

    @property
    def total_s(self) -> float:
        """Sum of the stages, s."""
        return self.index_s + self.grid_s + self.route_s + self.corridor_s + self.optimise_s + self.verdict_s


@dataclass(frozen=True)
class ConstraintCheck:
    """Worst value of one constraint over a dense check.

    Attributes
    ----------
    name : str
    unit : str
    limit : float
        The bound in physical units.
    worst : float
        The worst value of the constrained quantity.
    excess : float
        ``max h`` (positive means violated), physical units.
    relative_excess : float
        ``excess / scale``.
    tolerance : float
        Largest excess the verdict accepts (physical units).
    """

    name: str
    unit: str
    limit: float
    worst: float
    excess: float
    relative_excess: float
    tolerance: float

    @property
    def satisfied(self) -> bool:
        """``excess <= tolerance``."""
        return self.excess <= self.tolerance


class PlanStatus(str, Enum):
    """Verdict of a plan after the dense re-check."""

    FEASIBLE = "feasible"
    INFEASIBLE = "infeasible"


@dataclass(frozen=True)
class WaypointPass:
    """How the plan passes one crossing (a ball, or a section of a planar gate).

    Attributes
    ----------
    index : int                    0-based crossing index (a tunnel has several per waypoint)
    time_s : float                 pass time t_i
    position_m : ndarray (3,)      p(t_i)
    arm_length_m : float           l(t_i)
    center_m : ndarray (3,)        the ball's or the section's centre
    radius_m : float               ball: hole radius delta_i; gate: the opening's circumradius
    distance_m : float             |p(t_i) - o_i|
    allowed_m : float              ball: delta_i - l(t_i) - frame margin, the largest centre offset
                                   allowed; NaN for a gate (the allowance depends on direction)
    clearance_m : float            how far the frame stays inside (>= 0: it passes; a gate: the
                                   frame disc at the planned attitude, against the opening shrunk
                                   by the gate's own margin_m)
    radius_used_fraction : float   distance / allowed (balls; NaN for gates)
    waypoint : int                 the scenario waypoint (0-based)
    section : int                  the tunnel section (0 otherwise)
    shape : str                    ``"ball"`` or the gate's shape
    tilt_to_normal_deg, bank_in_plane_deg : float
        Body z axis against the gate's normal and its bank in the gate's plane (0: upright, +-90:
        knife edge), :meth:`~morphquad.scenarios.crossings.Crossing.attitude_deg`; NaN for balls.
    crossing : Crossing or None    the geometry checked
    """

    index: int
    time_s: float
    position_m: np.ndarray
    arm_length_m: float
    center_m: np.ndarray
    radius_m: float
    distance_m: float
    allowed_m: float
    clearance_m: float
    radius_used_fraction: float
    waypoint: int = -1
    section: int = 0
    shape: str = "ball"
    tilt_to_normal_deg: float = float("nan")
    bank_in_plane_deg: float = float("nan")
    crossing: Crossing | None = field(default=None, repr=False)

    @property
    def label(self) -> str:
        """``"p3"`` or ``"p3.2"`` (1-based waypoint, and section of a tunnel)."""
        w = self.waypoint if self.waypoint >= 0 else self.index
        return f"p{w + 1}" + (f".{self.section + 1}" if self.section else "")


@dataclass(frozen=True)
class StageInfo:
    """One solve at a fixed piece structure and penalty parameter.

    ``weight_scale`` is the penalty weight (smoothed-L1) or the augmented-Lagrangian penalty
    ``rho``; ``max_sampled_violation`` is the worst normalised constraint value at the quadrature
    samples after the solve, floored at 0 (0: all satisfied; NaN when not measured);
    ``pieces_per_segment`` is the mean (rounded) when the segments have different counts,
    ``num_pieces`` the total.
    """

    pieces_per_segment: int
    weight_scale: float
    iterations: int
    evaluations: int
    lap_time_s: float
    optimizer_status: str
    wall_time_s: float
    max_sampled_violation: float = float("nan")
    num_pieces: int = 0


@dataclass(frozen=True)
class PlanResult:
    """A planned trajectory with its verdict.

    Attributes
    ----------
    scenario_name : str
    vehicle : VehicleParams
    mode : str                              "morphing" or "rigid"
    trajectory : PolyTrajectory             evaluates p, l and derivatives at any t
    lap_time_s, path_length_m : float
    arm_length_min_m, arm_length_max_m : float   range used along the plan
    waypoints : tuple of WaypointPass
    checks : tuple of ConstraintCheck       dense re-check (>= 64 samples per piece + waypoints)
    status : PlanStatus
    iterations, evaluations : int           totals over all stages solved (with two coarse
                                            structures tried, both refinements)
    wall_time_s : float
    limits : Limits                         the extra limits used
    stages : tuple of StageInfo             the stages of the plan returned
    flatness : FlatnessOptions              the flatness map the plan was made with (its
                                            external acceleration); use it to evaluate the plan
    point_gates : bool                      planned with TOGT's point model of the gates
                                            (``PlannerOptions.point_gates``)
    map_stages : MapStages or None          a map plan: the wall time of each stage
    map_clearance : MapClearance or None    a map plan: the frame's distance to the raw points
                                            (:mod:`morphquad.maps.verdict`)
    corridor : Corridor or None             a map plan: the route and the polytopes it was made in
    map_check : MapCheck or None            a map plan: the raw points, the bounds and the margin
                                            its verdict measured against (a flight is checked
                                            against the same, :mod:`morphquad.planning.problem.corridor`)
    """

    scenario_name: str
    vehicle: VehicleParams
    mode: str
    trajectory: PolyTrajectory
    lap_time_s: float
    path_length_m: float
    arm_length_min_m: float
    arm_length_max_m: float
    waypoints: tuple[WaypointPass, ...]
    checks: tuple[ConstraintCheck, ...]
    status: PlanStatus
    iterations: int
    evaluations: int
    wall_time_s: float
    limits: Limits
    stages: tuple[StageInfo, ...] = field(default=())
    flatness: FlatnessOptions = field(default_factory=FlatnessOptions)
    point_gates: bool = False
    map_stages: MapStages | None = None
    map_clearance: Any = field(default=None, repr=False)
    corridor: Any = field(default=None, repr=False)
    map_check: Any = field(default=None, repr=False)

    @property
    def feasible(self) -> bool:
        """True when every constraint passed the dense check."""
        return self.status is PlanStatus.FEASIBLE

    @property
    def max_excess(self) -> dict[str, float]:
        """Worst excess per constraint name (physical units; <= 0 means satisfied)."""
        return {c.name: c.excess for c in self.checks}

    @property
    def violated(self) -> tuple[ConstraintCheck, ...]:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.satisfied)
