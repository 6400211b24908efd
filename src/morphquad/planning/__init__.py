"""Time-optimal morphing-aware trajectory planning: MINCO, maps, constraints, optimiser, planner."""

from morphquad.planning.constraints import ConstraintCheck, ConstraintSet
from morphquad.planning.lbfgs import LbfgsOptions, LbfgsResult, minimize_lbfgs
from morphquad.planning.minco import Minco
from morphquad.planning.planner import Planner
from morphquad.planning.options import PlannerOptions
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.result import PlanResult, PlanStatus, WaypointPass

__all__ = ["ConstraintCheck", "ConstraintSet", "LbfgsOptions", "LbfgsResult", "Minco", "PlanResult", "PlanStatus",
           "Planner", "PlannerOptions", "PolyTrajectory", "WaypointPass", "minimize_lbfgs"]
