"""Time-optimal morphing-aware trajectory planning: MINCO, maps, constraints, optimiser, planner."""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "ConstraintCheck": "morphquad.planning.constraints",
        "ConstraintSet": "morphquad.planning.constraints",
        "LbfgsOptions": "morphquad.planning.lbfgs",
        "LbfgsResult": "morphquad.planning.lbfgs",
        "Minco": "morphquad.planning.minco",
        "PlanResult": "morphquad.planning.result",
        "PlanStatus": "morphquad.planning.result",
        "Planner": "morphquad.planning.planner",
        "PlannerOptions": "morphquad.planning.options",
        "PolyTrajectory": "morphquad.planning.polynomial",
        "WaypointPass": "morphquad.planning.result",
        "minimize_lbfgs": "morphquad.planning.lbfgs",
    },
)
