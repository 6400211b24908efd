"""IPOPT on the staged NLP, with its progress reported per iteration.

IPOPT (MUMPS, exact Hessian) is started at the guess with the barrier update asked for; an
``iteration_callback`` reports each iteration's lap (the objective), the largest constraint
violation and the elapsed time through ``on_iteration`` (and ``logging`` at DEBUG), so a long
solve is never silent.  The alternatives measured against it (``fatrop``, SX expansion,
generated C derivatives, a limited-memory Hessian, other interval counts) are in
``benchmarks/full_solvers.py``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from morphquad.planning.reference.full_problem import StagedNlp

log = logging.getLogger(__name__)

CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class SolveProgress:
    """One solver iteration of the full-dynamics reference.

    Attributes
    ----------
    phase : str                     which solve (e.g. ``"16 intervals/segment, monotone"``)
    iteration : int                 IPOPT's iteration count in this solve
    lap_time_s : float              the objective: the lap time of the current iterate, s
    constraint_violation : float    the largest violation of any constraint row (m, m/s, ... as
                                    the row; the RK4 steps' defects among them)
    elapsed_s : float               since the reference started, s
    """

    phase: str
    iteration: int
    lap_time_s: float
    constraint_violation: float
    elapsed_s: float


@dataclass(frozen=True, kw_only=True)
class SolverSettings:
    """IPOPT's settings for one solve (from :class:`~.full_bound.FullBoundOptions`)."""

    max_iterations: int
    tolerance: float
    mu_strategy: str


@dataclass(frozen=True)
class SolveOutcome:
    """The last iterate of one solve.

    Attributes
    ----------
    states : ndarray (K + 1, nx)
    controls : ndarray (K, nu)
    lap_time_s : float
    status : str                    IPOPT's return status
    converged : bool
    iterations : int
    """

    states: np.ndarray
    controls: np.ndarray
    lap_time_s: float
    status: str
    converged: bool
    iterations: int


def solver_options(settings: SolverSettings) -> dict:
    """CasADi's ``nlpsol`` options for IPOPT (silent; failures returned, not raised)."""
    ipopt = {
        "print_level": 0,
        "sb": "yes",
        "max_iter": int(settings.max_iterations),
        "tol": float(settings.tolerance),
        "acceptable_tol": 100 * float(settings.tolerance),
        "mu_strategy": settings.mu_strategy,
    }
    return {"print_time": False, "error_on_fail": False, "ipopt": ipopt}


def _violation(nlp: StagedNlp, g: np.ndarray) -> float:
    over = np.maximum(nlp.lbg - g, g - nlp.ubg)
    return float(max(over.max(initial=0.0), 0.0))


def _progress_callback(ca, nlp: StagedNlp, report: Callable[[int, float, float], None]):
    """A CasADi ``iteration_callback`` that hands ``(iteration, lap, violation)`` to ``report``."""
    n_x, n_g = int(nlp.lbx.size), int(nlp.lbg.size)

    class _Iteration(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.calls = 0
            self.construct("full_bound_progress", {})

        def get_n_in(self) -> int:
            return ca.nlpsol_n_out()

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return ca.nlpsol_out(i)

        def get_name_out(self, i: int) -> str:
            return "ret"

        def get_sparsity_in(self, i: int):
            name = ca.nlpsol_out(i)
            sizes = {"f": 1, "x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g}
            return ca.Sparsity.dense(sizes[name]) if name in sizes else ca.Sparsity(0, 0)

        def eval(self, arg):
            g = np.asarray(arg[ca.nlpsol_out().index("g")], dtype=float).ravel()
            report(self.calls, float(arg[ca.nlpsol_out().index("f")]), _violation(nlp, g))
            self.calls += 1
            return [0]

    return _Iteration()


def solve_staged(
    ca,
    nlp: StagedNlp,
    guess: np.ndarray,
    settings: SolverSettings,
    phase: str,
    on_iteration: Callable[[SolveProgress], None] | None,
    t0: float,
) -> SolveOutcome:
    """Solve ``nlp`` with IPOPT from ``guess`` (the packed variable vector); never raises on failure."""

    def report(iteration: int, lap: float, violation: float) -> None:
        event = SolveProgress(phase, iteration, lap, violation, time.perf_counter() - t0)
        log.debug("%s: iteration %d, lap %.4f s, violation %.2e", phase, iteration, lap, violation)
        if on_iteration is not None:
            on_iteration(event)

    callback = _progress_callback(ca, nlp, report)
    solver = ca.nlpsol("full_bound", "ipopt", nlp.problem, {**solver_options(settings), "iteration_callback": callback})
    res = solver(x0=guess, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    states, controls = nlp.unpack(np.asarray(res["x"], dtype=float))
    return SolveOutcome(
        states=states,
        controls=controls,
        lap_time_s=float(res["f"]),
        status=status,
        converged=status in CONVERGED,
        iterations=int(stats.get("iter_count", 0)),
    )
