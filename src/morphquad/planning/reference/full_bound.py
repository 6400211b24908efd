"""Full-dynamics time-optimal reference (optional extra ``morphquad[reference]``: CasADi + IPOPT).

The rigid-body model with single-rotor thrusts as inputs (:mod:`.full_model`), solved as one
nonlinear program -- the formulation CPC (Foehn et al., Science Robotics 2021) solves, with the
progress assignment fixed: each segment between consecutive waypoints has its own duration
``T_j`` (a decision variable) split into ``K`` RK4 intervals, and waypoint ``j`` is passed at
the end of segment ``j``.  Fixing the assignment (instead of CPC's complementarity progress
constraints) keeps the NLP smooth and small; the price is that the order of the waypoints is
given, which it is here anyway.  Warm-started from our plan (:mod:`.full_warm`).

Limits at every node: rotor thrusts in the vehicle's range, body rates, the scenario's tilt,
speed, minimum height and total thrust; the arm range and servo limits.  Waypoints (balls):
``|p - o_j| <= delta_j - l`` at the segment end.  Start at rest, level, yaw 0; end at rest and
level (any yaw), or -- ``end_at_rest=False``, CPC's setting -- anywhere within
``end_tolerance_m`` of the end position at any velocity.  The rotor thrusts may step from
interval to interval (the model has no rotor dynamics, as CPC's), which a smooth polynomial plan
cannot: on short hops that alone is worth several percent.

Its lap time is what any planner with the same model and limits could reach (up to IPOPT's
local optimality and the discretisation: piecewise-constant thrusts and limits imposed at the
nodes), so the gap of our plans to it measures how much the MINCO parametrisation and the
penalty method leave on the table.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError
from morphquad.extras import require
from morphquad.model.params import VehicleParams
from morphquad.planning.reference.full_model import POSITION, ROTOR_THRUST
from morphquad.planning.reference.full_solve import SolveOutcome, SolveProgress, SolverSettings, solve_staged
from morphquad.scenarios.schema import Limits, Scenario

log = logging.getLogger(__name__)

__all__ = ["FullBoundOptions", "FullBoundResult", "SolveProgress", "full_dynamics_optimum"]

BARRIER_UPDATES = frozenset({"adaptive", "monotone"})


@dataclass(frozen=True, kw_only=True)
class FullBoundOptions:
    """Options of :func:`full_dynamics_optimum`.

    Parameters
    ----------
    intervals_per_segment : int
        RK4 intervals per segment (default 16).
    max_iterations : int
        IPOPT iteration cap per solve (default 3000).
    tolerance : float
        IPOPT's convergence tolerance ``tol`` (default 1e-6).
    rigid : bool
        Fix the arm at ``arm_length_m`` (default: the maximum) for a morphing vehicle.
    arm_length_m : float or None
    barrier_updates : tuple of str
        IPOPT's barrier-parameter updates (``mu_strategy``) tried in turn from the same start
        until one converges to a reference (not slower than the warm start): default
        ``("adaptive", "monotone")``; one entry tries once.
    end_at_rest : bool
        End at rest and level at the scenario's end position (default True, as our plans).
        False is CPC's setting: pass within ``end_tolerance_m`` of it at any velocity.
    end_tolerance_m : float
        With ``end_at_rest=False``: how close to the end position the lap ends, m (default 0).
    """

    intervals_per_segment: int = 16
    max_iterations: int = 3000
    tolerance: float = 1e-6
    rigid: bool = False
    arm_length_m: float | None = None
    barrier_updates: tuple[str, ...] = ("adaptive", "monotone")
    end_at_rest: bool = True
    end_tolerance_m: float = 0.0

    def __post_init__(self) -> None:
        if not 2 <= int(self.intervals_per_segment) <= 200:
            raise OptionsError(f"intervals_per_segment must be in [2, 200], got {self.intervals_per_segment}")
        if not 1 <= int(self.max_iterations) <= 100_000:
            raise OptionsError(f"max_iterations must be in [1, 100000], got {self.max_iterations}")
        if not 0 < self.tolerance < 1:
            raise OptionsError(f"tolerance must be in (0, 1), got {self.tolerance}")
        if not self.barrier_updates or not set(self.barrier_updates) <= BARRIER_UPDATES:
            raise OptionsError(
                f"barrier_updates must be a non-empty tuple of {sorted(BARRIER_UPDATES)}, got {self.barrier_updates!r}"
            )
        if not 0 <= self.end_tolerance_m < 100:
            raise OptionsError(f"end_tolerance_m must be in [0, 100) m, got {self.end_tolerance_m}")


@dataclass(frozen=True)
class FullBoundResult:
    """The full-dynamics optimum.

    Attributes
    ----------
    lap_time_s : float
    segment_times_s : ndarray (n + 1,)
    positions_m : ndarray (K + 1, 3)      the nodes
    rotor_thrust_n : ndarray (K, 4)       held over each interval
    arm_length_m : ndarray (K + 1,)
    status : str                          IPOPT's return status (and why it is not a reference)
    success : bool                        IPOPT converged, and not slower than the warm start
    iterations : int                      over all solves
    wall_time_s : float
    assumptions : tuple of str
    """

    lap_time_s: float
    segment_times_s: np.ndarray
    positions_m: np.ndarray
    rotor_thrust_n: np.ndarray
    arm_length_m: np.ndarray
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    assumptions: tuple[str, ...]


def _spec(scenario: Scenario, vehicle: VehicleParams, limits: Limits, opts: FullBoundOptions):
    from morphquad.planning.reference.full_problem import ProblemSpec

    morphing = vehicle.arm is not None and not opts.rigid
    return ProblemSpec(
        scenario=scenario,
        vehicle=vehicle,
        limits=limits,
        intervals_per_segment=int(opts.intervals_per_segment),
        morphing=morphing,
        fixed_arm_m=float(opts.arm_length_m if opts.arm_length_m is not None else vehicle.arm_length_max_m),
        end_at_rest=opts.end_at_rest,
        end_tolerance_m=float(opts.end_tolerance_m),
    )


def _verdict(out: SolveOutcome, warm_lap_s: float | None) -> tuple[str, bool]:
    """IPOPT's status, and whether the solve is a reference (converged, not slower than its start)."""
    if out.converged and warm_lap_s is not None and out.lap_time_s > warm_lap_s * (1 + 1e-3):
        # the warm start is (up to the discretisation) a feasible point: a slower "optimum" is a
        # worse local solution, not a reference
        return f"{out.status}, but {out.lap_time_s:.3f} s is slower than the warm start's {warm_lap_s:.3f} s", False
    return out.status, out.converged


def full_dynamics_optimum(
    scenario: Scenario,
    vehicle: VehicleParams,
    warm_start=None,
    limits: Limits | None = None,
    options: FullBoundOptions | None = None,
    on_progress: Callable[[SolveProgress], None] | None = None,
) -> FullBoundResult:
    """Solve the full-dynamics minimum-time problem (module docstring).

    Parameters
    ----------
    warm_start : PlanResult, optional
        A plan of the same scenario and vehicle (strongly recommended: IPOPT starts from its
        states, rotor thrusts and segment times).
    on_progress : callable, optional
        Called with a :class:`SolveProgress` after every IPOPT iteration.

    Raises
    ------
    ExtraNotInstalledError
        CasADi is not installed.
    OptionsError
        A planar gate (the reference handles ball waypoints only), or a fixed arm that does not
        fit a hole.
    """
    require("reference")
    import casadi as ca

    from morphquad.planning.reference.full_problem import build_nlp
    from morphquad.planning.reference.full_warm import guess_from_plan, guess_straight

    opts = options or FullBoundOptions()
    if any(w.gate is not None for w in scenario.waypoints):
        raise OptionsError("the full-dynamics reference handles ball waypoints only; this scenario has planar gates")
    t0 = time.perf_counter()
    spec = _spec(scenario, vehicle, limits if limits is not None else scenario.limits, opts)
    nlp = build_nlp(ca, spec)
    if warm_start is not None:
        states, controls = guess_from_plan(spec, nlp.layout, warm_start)
    else:
        states, controls = guess_straight(spec, nlp.layout)
    guess = nlp.pack(states, controls)
    warm_lap = warm_start.lap_time_s if warm_start is not None else None
    failed, iterations = [], 0
    for mu_strategy in opts.barrier_updates:
        settings = SolverSettings(max_iterations=opts.max_iterations, tolerance=opts.tolerance, mu_strategy=mu_strategy)
        phase = f"{spec.intervals_per_segment} intervals/segment, {mu_strategy}"
        out = solve_staged(ca, nlp, guess, settings, phase, on_progress, t0)
        iterations += out.iterations
        status, ok = _verdict(out, warm_lap)
        log.info("full-dynamics reference of %s (%s): %s, lap %.4f s", scenario.name, phase, status, out.lap_time_s)
        if ok:
            break
        failed.append(f"{mu_strategy}: {status}")
    notes = list(nlp.notes)
    if warm_start is not None:
        notes.append(f"warm-started from the plan ({warm_start.lap_time_s:.3f} s)")
    if failed and ok:
        notes.append(f"IPOPT failed first ({'; '.join(failed)}); solved with the {mu_strategy} barrier update")
    if not ok:
        status = "; ".join(failed) if len(failed) > 1 else status
        log.warning("full-dynamics reference of %s: %s", scenario.name, status)
    return _result(spec, nlp.layout, out, status, ok, iterations, time.perf_counter() - t0, tuple(notes))


def _result(spec, lay, out: SolveOutcome, status: str, ok: bool, iterations: int, wall_s: float, notes):
    k_int = spec.intervals_per_segment
    seg_t = out.states[:-1:k_int, lay.segment_time]
    arm = out.states[:, lay.arm_length] if lay.morphing else np.full(out.states.shape[0], spec.fixed_arm_m)
    return FullBoundResult(
        lap_time_s=float(seg_t.sum()),
        segment_times_s=seg_t.copy(),
        positions_m=out.states[:, POSITION].copy(),
        rotor_thrust_n=out.controls[:, ROTOR_THRUST].copy(),
        arm_length_m=np.array(arm, dtype=float),
        status=str(status),
        success=bool(ok),
        iterations=iterations,
        wall_time_s=wall_s,
        assumptions=notes,
    )
