"""The stages of a plan: a one-shot plan solves one piece structure; a two-stage plan solves a
coarse one (pieces per segment ``coarse_pieces``), splits it by the thrust axis's turn or
uniformly and solves the refinement from it.  Each stage is solved by the penalty the options
choose: the augmented Lagrangian (:class:`AlmStage`) or eq. (15)'s smoothed L1 with weight
continuation (:func:`solve_smoothed_l1`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from morphquad.errors import MorphquadError
from morphquad.planning.options import AlmOptions, PlannerOptions, SmoothedL1Options
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.problem.check import dense_check, dense_samples, piece_excess, sample_checks, underresolved
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.guess import initial_guess, pieces_by_rotation, refined_guess
from morphquad.planning.problem.setup import PlanSetup
from morphquad.planning.problem.trajectory_problem import TrajectoryProblem
from morphquad.planning.result import ConstraintCheck, StageInfo
from morphquad.planning.solve.lbfgs import LbfgsResult, minimize_lbfgs

log = logging.getLogger(__name__)

BLOWUP_FACTOR = 5.0
"""An augmented-Lagrangian round whose lap exceeds this many times the stage's best has diverged."""

SMALL_TRACK_WAYPOINTS = 2
"""A track with at most this many waypoints is refined from both coarse structures (1 and 2 pieces
per segment; ``coarse_pieces=None``) and the faster plan kept: cheap there (tens of ms), and the
hops differ by a few per cent either way."""

Checks = tuple[ConstraintCheck, ...]


@dataclass(frozen=True)
class Run:
    """One pass through the stages: pieces per segment of each stage, the last stage's problem,
    trajectory and checks, the coarse stage's lap and every round's log."""

    stage_pieces: tuple[int, ...]
    problem: TrajectoryProblem
    trajectory: PolyTrajectory
    checks: Checks
    coarse_lap_s: float
    log: tuple[StageInfo, ...]

    @property
    def satisfied(self) -> bool:
        """Every check of the last stage holds."""
        return all(c.satisfied for c in self.checks)


def stage_structures(setup: PlanSetup) -> list[list[int]]:
    """Pieces per segment of the stages of each pass: one pass of one stage (one-shot), or one
    pass per coarse structure, each refined (``refine_pieces``: the least a refined segment gets)."""
    opts, st = setup.options, setup.options.stages
    if setup.corridor is not None:  # a map: one stage, its pieces in the corridor's polytopes
        from morphquad.planning.problem.corridor import MAP_PIECES_PER_POLYTOPE  # (maps load for a map only)

        return [[MAP_PIECES_PER_POLYTOPE]]
    if not opts.two_stage:
        return [[st.pieces_per_segment]]
    if st.coarse_pieces is not None:
        coarse: tuple[int, ...] = (st.coarse_pieces,)
    else:
        coarse = (1, 2) if setup.gates.size <= SMALL_TRACK_WAYPOINTS else (2,)
    return [[c, st.refine_pieces] for c in coarse]


def run_stages(setup: PlanSetup, stages_k: list[int], on_progress=None) -> Run:
    """Solve the stages ``stages_k`` (pieces per segment; the second, if any, allocated by rotation
    or uniformly) from the initial guess."""
    opts = setup.options
    stage_log: list[StageInfo] = []
    problem: Any = None
    x: Any = None
    traj: Any = None
    checks: Checks = ()
    weight = opts.solver.initial_weight if isinstance(opts.solver, SmoothedL1Options) else 0.0
    coarse_lap = np.inf
    for si, k in enumerate(stages_k):
        if problem is None:
            problem = setup.problem(k)
            if setup.corridor is not None:
                from morphquad.planning.problem.corridor import first_guess

                x = first_guess(problem, setup.corridor, setup.vehicle, opts.guess, setup.limits, setup.check_set)
            else:
                x = initial_guess(problem, setup.scenario, setup.gates, opts.guess, setup.vehicle)
        else:
            new = setup.problem(_refined_pieces(setup, traj, problem, k))
            x, problem = refined_guess(problem, x, new), new
        last = si == len(stages_k) - 1
        ks = problem.segment_pieces
        per = f"{ks.min()}" if ks.min() == ks.max() else f"{ks.min()}-{ks.max()}"
        label = f"stage {si + 1}/{len(stages_k)}: {problem.M} pieces ({per}/segment)"
        if isinstance(opts.solver, AlmOptions):
            stage = AlmStage(problem, setup.check_set, opts, stage_log, label, on_progress)
            x, traj, checks = stage.solve(x, final=last, refine=si > 0)
        else:
            # only the final stage's verdict matters: a coarse stage is solved once
            rounds = opts.solver.max_weight_rounds if last else 1
            x, traj, checks, weight = solve_smoothed_l1(
                problem, x, setup.check_set, opts, stage_log, label, on_progress, weight, rounds
            )
        if si == 0:
            coarse_lap = traj.duration_s
    return Run(tuple(stages_k), problem, traj, checks, coarse_lap, tuple(stage_log))


def _refined_pieces(setup: PlanSetup, coarse: PolyTrajectory, problem: TrajectoryProblem, k: int) -> int | np.ndarray:
    """Pieces per segment of the refinement of ``coarse`` (the trajectory of ``problem``)."""
    st = setup.options.stages
    if st.refine_allocation != "rotation":
        return k
    return pieces_by_rotation(
        coarse,
        setup.vehicle,
        st.refine_rotation_per_piece_rad,
        st.refine_pieces,
        st.refine_max_pieces,
        setup.flat_options,
        problem.segment_pieces,
    )


def verdict(problem: TrajectoryProblem, x: np.ndarray, check_set: ConstraintSet, samples_per_piece: int):
    """The trajectory at ``x`` and its dense checks."""
    traj = problem.trajectory(x)
    return traj, dense_check(traj, check_set, problem, samples_per_piece)


def refine_samples(problem: TrajectoryProblem, mask: np.ndarray, most: int) -> bool:
    """Double the samples of the pieces in ``mask`` that stay within ``most`` per piece; False when
    none can."""
    pieces = np.flatnonzero(mask & (2 * problem.samples_per_piece <= most))
    problem.refine_samples(pieces)
    return pieces.size > 0


def solve_smoothed_l1(
    problem: TrajectoryProblem,
    x: np.ndarray,
    check_set: ConstraintSet,
    opts: PlannerOptions,
    stage_log: list[StageInfo],
    label: str,
    on_progress,
    weight: float,
    rounds: int,
) -> tuple[np.ndarray, PolyTrajectory, Checks, float]:
    """Eq. (15) with a smoothed-L1 penalty; while the dense check fails (at most ``rounds`` solves),
    the weight grows by ``weight_growth`` and the samples double."""
    l1 = opts.solver
    assert isinstance(l1, SmoothedL1Options)
    kappa = opts.sampling.samples_per_piece
    most = opts.sampling.check_samples_per_piece
    for rnd in range(rounds):
        problem.set_weights({nm: weight for nm in problem.constraints.names})
        problem.set_samples(kappa)
        if on_progress is not None:
            on_progress(f"{label}, weight {weight:.0e}")
        t0 = time.perf_counter()
        res = minimize_lbfgs(problem.cost_and_gradient, x, l1.lbfgs)
        _log_optimizer(label, res)
        x = res.x
        traj, checks = verdict(problem, x, check_set, most)
        stage_log.append(_stage_info(problem, weight, res, traj, t0))
        if all(c.satisfied for c in checks):
            break
        if rnd < l1.max_weight_rounds - 1:
            weight *= l1.weight_growth
            kappa = min(2 * kappa, most)
    return x, traj, checks, weight


def _stage_info(
    problem: TrajectoryProblem, weight: float, res: LbfgsResult, traj: PolyTrajectory, t0: float, worst=np.nan
):
    return StageInfo(
        problem.K,
        weight,
        res.iterations,
        res.evaluations,
        traj.duration_s,
        res.status.value,
        time.perf_counter() - t0,
        worst,
        problem.M,
    )


class AlmStage:
    """One stage solved by the PHR augmented Lagrangian on the sampled constraints of eq. (15).

    Each round minimises ``T_sum + sum_i w_i (max(0, lam_i + rho h_i)^2 - lam_i^2) / (2 rho)``
    (``h_i`` the normalised constraint at quadrature sample i, ``w_i`` its quadrature weight)
    with L-BFGS, then updates ``lam_i <- max(0, lam_i + rho h_i)``; ``rho`` grows when the
    worst violation did not shrink enough.  It stops when the sampled constraints hold to
    ``tolerance`` and the dense check passes (a coarse stage stops at the first).  A dense-check
    failure with the samples satisfied means a peak between samples: the samples of the pieces
    that violate are doubled (multipliers interpolated) up to ``check_samples_per_piece``, after
    that the violated limit is tightened (``tighten_factor``).  A one-shot plan refines the pieces
    whose samples miss a peak already after its first ``resolve_rounds`` rounds.  The L-BFGS
    curvature pairs carry over from round to round; a round that diverges (its lap beyond
    :data:`BLOWUP_FACTOR` times the best, or a singular trajectory) ends the stage at the round
    before it, and a final stage that ends violating a limit falls back to its fastest feasible
    round.
    """

    def __init__(
        self,
        problem: TrajectoryProblem,
        check_set: ConstraintSet,
        opts: PlannerOptions,
        stage_log: list[StageInfo],
        label: str,
        on_progress=None,
    ):
        assert isinstance(opts.solver, AlmOptions)
        self.problem, self.check_set, self.label = problem, check_set, label
        self.alm, self.sampling = opts.solver, opts.sampling
        self.stage_log, self.on_progress = stage_log, on_progress
        self.iterates: list[tuple[float, np.ndarray]] = []  # (lap, x) of every round, for a fallback

    def solve(self, x: np.ndarray, *, final: bool, refine: bool) -> tuple[np.ndarray, PolyTrajectory, Checks]:
        """Solve from ``x``: the last (or fallback) point, its trajectory and its dense checks."""
        problem, alm = self.problem, self.alm
        weights = {nm: 1.0 for nm in problem.constraints.names}
        if not final and "gate_frame" in weights:
            # a coarse stage (one piece per segment) cannot bank into a gate; it only allocates time
            # and seeds the refinement, which sees where the frame misses (guess._detour_for_roll)
            weights["gate_frame"] = 0.0
        problem.set_weights(weights)
        problem.set_samples(self.sampling.samples_per_piece)  # same count: the multipliers start at 0
        rho, prev = alm.rho, np.inf
        memory = None
        decrease = alm.lbfgs.relative_decrease
        floor = alm.refine_relative_decrease if refine else decrease
        checks: Checks | None = None
        for _ in range(alm.rounds):
            problem.rho = rho
            if self.on_progress is not None:
                self.on_progress(f"{self.label}, rho {rho:.0e}")
            t0 = time.perf_counter()
            inner = replace(alm.lbfgs, relative_decrease=max(floor, decrease))
            decrease *= alm.decrease_factor
            step = self._round(x, inner, memory)
            if step is None:  # diverged: keep the last sane round
                x = self.iterates[-1][1]
                traj = problem.trajectory(x)
                checks = None
                break
            res, traj = step
            x, memory = res.x, res.memory
            self.iterates.append((traj.duration_s, x.copy()))
            worst = problem.update_multipliers()
            checks = None  # the dense check only where it decides something
            if final and not refine and len(self.iterates) <= self.sampling.resolve_rounds:
                s = self.sampling
                refine_samples(
                    problem,
                    underresolved(traj, self.check_set, problem, s.check_samples_per_piece, s.resolve_gap_factor),
                    s.check_samples_per_piece,
                )
            self.stage_log.append(_stage_info(problem, rho, res, traj, t0, worst))
            if worst <= alm.tolerance:
                if not final:  # a coarse stage only seeds the next one
                    break
                checks = self._dense_verdict(traj)
                if all(c.satisfied for c in checks):
                    break
                continue
            if worst > alm.progress * prev:
                rho = min(rho * alm.rho_growth, alm.rho_max)
            prev = worst
        if checks is None:
            checks = dense_check(traj, self.check_set, problem, self.sampling.check_samples_per_piece)
        if final and not all(c.satisfied for c in checks):
            fallback = self._feasible_round(checks)
            if fallback is not None:
                return fallback
        return x, traj, checks

    def _round(self, x: np.ndarray, inner, memory) -> tuple[LbfgsResult, PolyTrajectory] | None:
        """One inner solve from ``x``: its result and trajectory, or None when it diverged
        (raises when the stage's first round meets a singularity: there is no round to keep)."""
        problem = self.problem
        try:
            res = minimize_lbfgs(problem.cost_and_gradient, x, inner, memory)
            _log_optimizer(self.label, res)
            traj = problem.trajectory(res.x)  # the sampled h_i are those at res.x
            blown = None
            best = min((lap for lap, _ in self.iterates), default=np.inf)
            if self.iterates and not traj.duration_s <= BLOWUP_FACTOR * best:
                blown = f"the lap jumped to {traj.duration_s:.3g} s"
        except MorphquadError as exc:
            if not self.iterates:
                raise
            blown = str(exc)
        if blown is None:
            return res, traj
        # multipliers that grow round after round on a limit this stage cannot meet make the
        # problem ill-conditioned until a step leaves the trajectory space: keep the last sane
        # round (a coarse stage only seeds the refinement; a final one falls back after the loop)
        log.info("%s: augmented-Lagrangian round diverged (%s); keeping the previous round", self.label, blown)
        return None

    def _dense_verdict(self, traj: PolyTrajectory) -> Checks:
        """The dense checks once the samples hold; where they fail (a peak between samples) the
        pieces that violate get twice the samples, or, at the most samples, the violated limits
        tighten."""
        problem, most = self.problem, self.sampling.check_samples_per_piece
        flat, st = dense_samples(traj, problem.vehicle, problem.flat_options, most)
        checks = sample_checks(flat, st, traj, self.check_set, problem)
        violated = [c for c in checks if not c.satisfied]
        if violated:
            dense, tol = piece_excess(flat, st, traj, self.check_set)
            if not refine_samples(problem, np.asarray((dense > tol).any(axis=1)), most):
                for c in violated:
                    name = {"gate_clearance": "gate_frame", "map_clearance": "corridor"}.get(c.name, c.name)
                    if name in problem.constraints.names:
                        problem.tighten(name, self.alm.tighten_factor * c.excess)
        return checks

    def _feasible_round(self, checks: Checks) -> tuple[np.ndarray, PolyTrajectory, Checks] | None:
        """The fastest earlier round that holds every limit (the last one violates ``checks``)."""
        for _, xi in sorted(self.iterates, key=lambda it: it[0]):
            try:
                ti, ci = verdict(self.problem, xi, self.check_set, self.sampling.check_samples_per_piece)
            except MorphquadError:  # a round whose dense grid meets a flatness singularity
                continue
            if all(c.satisfied for c in ci):
                log.info(
                    "the last augmented-Lagrangian round violates %s; returning the fastest "
                    "feasible earlier round (%.3f s)",
                    ", ".join(c.name for c in checks if not c.satisfied),
                    ti.duration_s,
                )
                return xi, ti, ci
        return None


def _log_optimizer(label: str, res: LbfgsResult) -> None:
    """One log line per inner solve: debug when it converged or its decrease stalled (the normal end
    of an augmented-Lagrangian round), info when its line search failed or it ran out of iterations
    (the dense verdict still decides the plan)."""
    status = getattr(res.status, "value", str(res.status))
    level = logging.DEBUG if status in ("converged", "stalled") else logging.INFO
    log.log(level, "%s: L-BFGS %s after %d iterations, %d evaluations", label, status, res.iterations, res.evaluations)
