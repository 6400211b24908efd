"""Time-optimal morphing-aware trajectory planning (paper Sec. III).

Layers, each importing only the ones listed before it (``planning/README.md``):

* ``options``, ``solver_options``, ``result``, ``polynomial``, ``plan_file``: the options, the
  result objects, the piecewise-polynomial trajectory and the ``plan.npz`` file (light: they load
  no compiled kernel);
* ``kernels/``: the compiled cost (numba): sampling, penalty, the unconstraining maps, MINCO, the
  fused cost and gradient, the decision-vector assembly, and the thread tuner that runs it;
* ``problem/``: what the optimiser solves, set up in Python: the crossings (gates), the
  constraints, the cost of one piece structure (``TrajectoryProblem``), the starting points, the
  checks made before solving and the dense verdict after it;
* ``solve/``: the optimiser (L-BFGS) and the planner that runs the stages;
* ``bound``, ``full_bound``: the optional CasADi references (the ``reference`` extra).
"""

from morphquad._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "ConstraintCheck": "morphquad.planning.result",
        "ConstraintSet": "morphquad.planning.problem.constraints",
        "LbfgsOptions": "morphquad.planning.options",
        "LbfgsResult": "morphquad.planning.solve.lbfgs",
        "Minco": "morphquad.planning.kernels.minco",
        "PlanResult": "morphquad.planning.result",
        "PlanStatus": "morphquad.planning.result",
        "Planner": "morphquad.planning.solve.planner",
        "PlannerOptions": "morphquad.planning.options",
        "PolyTrajectory": "morphquad.planning.polynomial",
        "WaypointPass": "morphquad.planning.result",
        "minimize_lbfgs": "morphquad.planning.solve.lbfgs",
    },
)
