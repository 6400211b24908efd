"""Reference solutions (the optional extra ``morphquad[reference]``: CasADi + IPOPT).

* :func:`point_mass_bound` -- the point-mass minimum time through the same holes, a lower bound
  of every planner with those limits (:mod:`.point_mass`);
* :func:`full_dynamics_optimum` -- the rigid-body model with single-rotor thrusts solved as one
  NLP, what any planner with the same model and limits could reach (:mod:`.full_bound`; the
  model in :mod:`.full_model`, the NLP in :mod:`.full_problem`, its guesses in
  :mod:`.full_warm`, the solve in :mod:`.full_solve`).

Importing this package loads no CasADi; the functions do, and raise
:class:`~morphquad.errors.ExtraNotInstalledError` when it is missing.
"""

from morphquad.planning.reference.full_bound import (
    FullBoundOptions,
    FullBoundResult,
    SolveProgress,
    full_dynamics_optimum,
)
from morphquad.planning.reference.point_mass import (
    BoundOptions,
    BoundResult,
    point_mass_bound,
    reference_available,
    require_reference,
)

__all__ = [
    "BoundOptions",
    "BoundResult",
    "FullBoundOptions",
    "FullBoundResult",
    "SolveProgress",
    "full_dynamics_optimum",
    "point_mass_bound",
    "reference_available",
    "require_reference",
]
