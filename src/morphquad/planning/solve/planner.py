"""Time-optimal morphing-aware planner (paper Sec. III) and its rigid (TOGT-style) baseline."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from typing import Any

import numba
import numpy as np

from morphquad.errors import InfeasibleProblemError, MorphquadError
from morphquad.flatness.map import FlatnessOptions
from morphquad.model.params import VehicleParams
from morphquad.planning.kernels.threads import ThreadTuner
from morphquad.planning.options import PlannerOptions
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.problem.check import (
    dense_check,
    dense_samples,
    path_summary,
    piece_excess,
    sample_checks,
    underresolved,
    waypoint_passes,
)
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.gates import BALL, GateSet, gate_set
from morphquad.planning.problem.guess import initial_guess, pieces_by_rotation, refined_guess
from morphquad.planning.problem.trajectory_problem import CostOptions, TrajectoryProblem, boundary_rows
from morphquad.planning.problem.validate import validate_problem
from morphquad.planning.result import ConstraintCheck, PlanResult, PlanStatus, StageInfo
from morphquad.planning.solve.lbfgs import minimize_lbfgs
from morphquad.scenarios.schema import Limits, Scenario

log = logging.getLogger(__name__)

BLOWUP_FACTOR = 5.0
"""An augmented-Lagrangian round whose lap exceeds this many times the stage's best has diverged."""

DEFAULT_CLEARANCE_M = 1e-3
"""Clearance kept at every hole when neither the options nor the scenario set one."""

SMALL_TRACK_WAYPOINTS = 2
"""A track with at most this many waypoints is refined from both coarse structures (1 and 2 pieces
per segment; ``coarse_pieces=None``) and the faster plan kept: cheap there (tens of ms), and the
hops differ (Fig. 2 (a): 0.987 s from one piece, 1.027 s from two; Fig. 2 (c): 1.385 / 1.361 s)."""


@dataclass(frozen=True)
class _Run:
    """One pass through the stages: pieces per segment of each stage, the last stage's problem,
    trajectory and checks, the coarse stage's lap and every round's log."""

    stage_pieces: tuple[int, ...]
    problem: TrajectoryProblem
    trajectory: PolyTrajectory
    checks: tuple[ConstraintCheck, ...]
    coarse_lap_s: float
    log: tuple[StageInfo, ...]


class Planner:
    """Plans a scenario; reusable across scenarios.

    Parameters
    ----------
    options : PlannerOptions, optional
    """

    def __init__(self, options: PlannerOptions | None = None):
        self.options = options or PlannerOptions()

    def plan(
        self, scenario: Scenario, vehicle: VehicleParams, *, limits: Limits | None = None, on_progress=None
    ) -> PlanResult:
        """Plan ``scenario`` for ``vehicle``.

        Parameters
        ----------
        limits : Limits, optional
            Extra limits (default: the scenario's).
        on_progress : callable(str), optional
            Called with a short message at each stage.

        Returns
        -------
        PlanResult
            Status FEASIBLE or INFEASIBLE after the dense check (never raises for that).

        Raises
        ------
        InfeasibleProblemError
            A waypoint is impassable, or a boundary arm length is outside the vehicle's range.
        """
        opts = self.options
        t_start = time.perf_counter()
        limits = limits if limits is not None else scenario.limits
        morphing = not opts.rigid and not vehicle.is_rigid
        fixed_arm = opts.arm_length_m if opts.arm_length_m is not None else vehicle.arm_length_max_m
        if not morphing and not (vehicle.arm_length_min_m - 1e-12 <= fixed_arm <= vehicle.arm_length_max_m + 1e-12):
            raise InfeasibleProblemError(
                f"--arm-length {fixed_arm:g} m is outside the vehicle's range "
                f"[{vehicle.arm_length_min_m:g}, {vehicle.arm_length_max_m:g}] m"
            )
        margin = opts.clearance_margin_m
        if margin is None:
            margin = scenario.clearance_margin_m if scenario.clearance_margin_m is not None else DEFAULT_CLEARANCE_M
        gates = gate_set(
            scenario,
            vehicle,
            clearance_margin_m=margin,
            r_floor_m=opts.r_floor_m,
            morphing=morphing,
            fixed_arm=fixed_arm,
            clip_margin=opts.clip_clearance_margin,
            point_gates=opts.point_gates,
        )
        frame_fit = gates.frame and gates.any_planar
        final_k = opts.refine_max_pieces if opts.two_stage else opts.pieces_per_segment
        f_rng = vehicle.rotor_thrust_max_n - vehicle.rotor_thrust_min_n
        floor = opts.margin if opts.rotor_floor_margin is None else opts.rotor_floor_margin
        ceiling = opts.margin if opts.rotor_ceiling_margin is None else opts.rotor_ceiling_margin
        validate_problem(
            scenario,
            vehicle,
            limits,
            max_center_offset_m=_center_reach(scenario, gates),
            pieces=final_k * (gates.size + 1),
            rotor_floor_n=vehicle.rotor_thrust_min_n + floor * f_rng,
            rotor_ceiling_n=vehicle.rotor_thrust_max_n - ceiling * f_rng,
            external_acceleration_mps2=opts.external_acceleration_mps2,
        )
        s = opts.minco_order
        start_arm = fixed_arm if not morphing else (scenario.start.arm_length_m or vehicle.arm_length_max_m)
        end_arm = fixed_arm if not morphing else (scenario.end.arm_length_m or vehicle.arm_length_max_m)
        for label, arm in (("start", start_arm), ("end", end_arm)):
            if morphing and not (vehicle.arm_length_min_m <= arm <= vehicle.arm_length_max_m):
                raise InfeasibleProblemError(
                    f"{label} arm_length {arm:g} m is outside the vehicle's range "
                    f"[{vehicle.arm_length_min_m:g}, {vehicle.arm_length_max_m:g}] m"
                )
        head = boundary_rows(scenario.start, start_arm, s)
        tail = boundary_rows(scenario.end, end_arm, s)
        free_end = morphing and scenario.end.arm_length_m is None
        plan_yaw = opts.plan_yaw if opts.plan_yaw is not None else vehicle.max_body_rate_radps is not None
        constraints = ConstraintSet(
            vehicle,
            limits,
            morphing=morphing,
            margin=opts.margin,
            rotor_floor_margin=opts.rotor_floor_margin,
            rotor_ceiling_margin=opts.rotor_ceiling_margin,
            gate_frame=frame_fit,
        )
        check_set = ConstraintSet(vehicle, limits, morphing=morphing, margin=0.0)
        cost_opts = CostOptions(
            samples_per_piece=opts.samples_per_piece, smoothing=opts.smoothing, energy_weight=opts.energy_weight
        )
        flat_opts = FlatnessOptions(external_acceleration_mps2=opts.external_acceleration_mps2)

        tuner = ThreadTuner(numba.get_num_threads())  # one per planning run, adopted by every stage

        def make(k):
            return TrajectoryProblem(
                vehicle,
                constraints,
                head,
                tail,
                gates,
                pieces_per_segment=k,
                morphing=morphing,
                fixed_arm_m=fixed_arm,
                s=s,
                options=cost_opts,
                free_end_arm=free_end,
                plan_yaw=plan_yaw,
                flat_options=flat_opts,
                tuner=tuner,
            )

        runs = [
            self._stages(stages_k, make, scenario, gates, vehicle, check_set, flat_opts, on_progress)
            for stages_k in (
                [[coarse, opts.refine_pieces] for coarse in self._coarse_structures(gates)]
                if opts.two_stage
                else [[opts.pieces_per_segment]]
            )
        ]
        # several coarse structures (a small track): the fastest feasible refined plan, else the fastest
        run = min(runs, key=lambda r: (not all(c.satisfied for c in r.checks), r.trajectory.duration_s))
        problem, traj, checks = run.problem, run.trajectory, run.checks
        # (with gates that need the frame the coarse stage ignores the frame fit: slower is expected)
        if len(run.stage_pieces) > 1 and not frame_fit and traj.duration_s >= run.coarse_lap_s * (1.0 - 1e-4):
            log.warning(
                "%s: the refinement (%d pieces) did not shorten the coarse plan (%.3f s); with many pieces "
                "per segment the optimiser can stall at its start: fewer refine pieces may refine better",
                scenario.name,
                problem.M,
                run.coarse_lap_s,
            )
        wps, clearance = waypoint_passes(traj, gates, problem)
        checks = tuple(c for c in checks if c.name != "gate_clearance") + (clearance,)
        status = PlanStatus.FEASIBLE if all(c.satisfied for c in checks) else PlanStatus.INFEASIBLE
        if status is PlanStatus.INFEASIBLE:
            log.info(
                "%s: the plan violates %s after the dense check",
                scenario.name,
                ", ".join(
                    f"{c.name} (by {c.excess:.3g} {c.unit}, tolerance {c.tolerance:.3g})"
                    for c in checks
                    if not c.satisfied
                ),
            )
        path_len, arm_min, arm_max = path_summary(traj)
        return PlanResult(
            scenario_name=scenario.name,
            vehicle=vehicle,
            mode="morphing" if morphing else "rigid",
            trajectory=traj,
            lap_time_s=traj.duration_s,
            path_length_m=path_len,
            arm_length_min_m=arm_min,
            arm_length_max_m=arm_max,
            waypoints=wps,
            checks=checks,
            status=status,
            iterations=sum(si.iterations for r in runs for si in r.log),
            evaluations=sum(si.evaluations for r in runs for si in r.log),
            wall_time_s=time.perf_counter() - t_start,
            limits=limits,
            stages=tuple(run.log),
            flatness=flat_opts,
            point_gates=opts.point_gates,
        )

    def _coarse_structures(self, gates: GateSet) -> tuple[int, ...]:
        """Pieces per segment of the coarse stage, one refinement per entry (``coarse_pieces``)."""
        if self.options.coarse_pieces is not None:
            return (self.options.coarse_pieces,)
        return (1, 2) if gates.size <= SMALL_TRACK_WAYPOINTS else (2,)

    def _stages(self, stages_k, make, scenario, gates, vehicle, check_set, flat_opts, on_progress) -> _Run:
        """Solve the stages ``stages_k`` (pieces per segment; the second, if any, allocated by rotation
        or uniformly)."""
        opts = self.options
        stage_log: list[StageInfo] = []
        problem: Any = None
        x: Any = None
        checks: tuple[ConstraintCheck, ...] = ()
        traj: Any = None
        weight = opts.initial_weight
        coarse_lap = np.inf
        for si, k in enumerate(stages_k):
            if si > 0 and opts.refine_allocation == "rotation":
                new = make(
                    pieces_by_rotation(
                        traj,
                        vehicle,
                        opts.refine_rotation_per_piece_rad,
                        opts.refine_pieces,
                        opts.refine_max_pieces,
                        flat_opts,
                        problem.segment_pieces,
                    )
                )
            else:
                new = make(k)
            if problem is None:
                x = initial_guess(new, scenario, gates, opts, vehicle)
            else:
                x = refined_guess(problem, x, new)
            problem = new
            # only the final stage's verdict matters: a coarse stage is solved once (smoothed-L1)
            last = si == len(stages_k) - 1
            ks = problem.segment_pieces
            per = f"{ks.min()}" if ks.min() == ks.max() else f"{ks.min()}-{ks.max()}"
            label = f"stage {si + 1}/{len(stages_k)}: {problem.M} pieces ({per}/segment)"
            if opts.penalty == "alm":
                x, traj, checks = self._solve_alm(
                    problem, x, check_set, vehicle, stage_log, label, on_progress, final=last, refine=si > 0
                )
            else:
                x, traj, checks, weight = self._solve_l1(
                    problem,
                    x,
                    check_set,
                    vehicle,
                    stage_log,
                    label,
                    on_progress,
                    weight,
                    opts.max_weight_rounds if last else 1,
                )
            if si == 0:
                coarse_lap = traj.duration_s
        return _Run(tuple(stages_k), problem, traj, checks, coarse_lap, tuple(stage_log))

    def _solve_l1(self, problem, x, check_set, vehicle, stage_log, label, on_progress, weight, rounds):
        """Eq. (15) with a smoothed-L1 penalty; weight continuation while the dense check fails."""
        opts = self.options
        kappa = opts.samples_per_piece
        for rnd in range(rounds):
            problem.set_weights({nm: weight for nm in problem.constraints.names})
            problem.set_samples(kappa)
            if on_progress is not None:
                on_progress(f"{label}, weight {weight:.0e}")
            t0 = time.perf_counter()
            res = minimize_lbfgs(problem.cost_and_gradient, x, opts.lbfgs)
            _log_optimizer(label, res)
            x = res.x
            traj, checks = self._verdict(problem, x, check_set)
            stage_log.append(
                StageInfo(
                    problem.K,
                    weight,
                    res.iterations,
                    res.evaluations,
                    traj.duration_s,
                    res.status.value,
                    time.perf_counter() - t0,
                    num_pieces=problem.M,
                )
            )
            if all(c.satisfied for c in checks):
                break
            if rnd < opts.max_weight_rounds - 1:
                weight *= opts.weight_growth
                kappa = min(2 * kappa, opts.check_samples_per_piece)
        return x, traj, checks, weight

    def _solve_alm(self, problem, x, check_set, vehicle, stage_log, label, on_progress, *, final, refine):
        """PHR augmented Lagrangian on the sampled constraints of eq. (15).

        Each round minimises ``T_sum + sum_i w_i (max(0, lam_i + rho h_i)^2 - lam_i^2) / (2 rho)``
        (``h_i`` the normalised constraint at quadrature sample i, ``w_i`` its quadrature weight)
        with L-BFGS, then updates ``lam_i <- max(0, lam_i + rho h_i)``; ``rho`` grows when the
        worst violation did not shrink enough.  It stops when the sampled constraints hold to
        ``alm_tolerance`` and the dense check passes (a coarse stage stops at the first).  A
        dense-check failure with the samples satisfied means a peak between samples: the samples
        of the pieces that violate are doubled (multipliers interpolated) up to
        ``check_samples_per_piece``, after that the violated limit is tightened
        (``alm_tighten_factor``).  A one-shot plan refines the pieces whose samples miss a peak
        already after its first ``resolve_rounds`` rounds.  The L-BFGS curvature pairs carry over
        from round to round.
        """
        opts = self.options
        weights = {nm: 1.0 for nm in problem.constraints.names}
        if not final and "gate_frame" in weights:
            # a coarse stage (one piece per segment) cannot bank into a gate; it only allocates time
            # and seeds the refinement, which sees where the frame misses (guess._detour_for_roll)
            weights["gate_frame"] = 0.0
        problem.set_weights(weights)
        problem.set_samples(opts.samples_per_piece)  # same count: the multipliers start at 0
        rho, prev = opts.alm_rho, np.inf
        memory = None
        iterates = []  # (lap, x) of every round, for a feasible fallback
        decrease = opts.alm_lbfgs.relative_decrease
        floor = opts.refine_relative_decrease if refine else decrease
        for _ in range(opts.alm_rounds):
            problem.rho = rho
            if on_progress is not None:
                on_progress(f"{label}, rho {rho:.0e}")
            t0 = time.perf_counter()
            inner = replace(opts.alm_lbfgs, relative_decrease=max(floor, decrease))
            decrease *= opts.alm_decrease_factor
            try:
                res = minimize_lbfgs(problem.cost_and_gradient, x, inner, memory)
                _log_optimizer(label, res)
                blown = None
                new_traj = problem.trajectory(res.x)  # the sampled h_i are those at res.x
                if iterates and not new_traj.duration_s <= BLOWUP_FACTOR * min(lap for lap, _ in iterates):
                    blown = f"the lap jumped to {new_traj.duration_s:.3g} s"
            except MorphquadError as exc:
                if not iterates:
                    raise
                blown = str(exc)
            if blown is not None:
                # multipliers that grow round after round on a limit this stage cannot meet make the
                # problem ill-conditioned until a step leaves the trajectory space: keep the last
                # sane round (a coarse stage only seeds the refinement; a final one falls back below)
                log.info("%s: augmented-Lagrangian round diverged (%s); keeping the previous round", label, blown)
                x = iterates[-1][1]
                traj = problem.trajectory(x)
                checks = None
                break
            x, memory, traj = res.x, res.memory, new_traj
            iterates.append((traj.duration_s, x.copy()))
            worst = problem.update_multipliers()
            checks = None  # the dense check only where it decides something
            if final and not refine and len(iterates) <= opts.resolve_rounds:
                self._refine_samples(
                    problem,
                    underresolved(traj, check_set, problem, opts.check_samples_per_piece, opts.resolve_gap_factor),
                )
            stage_log.append(
                StageInfo(
                    problem.K,
                    rho,
                    res.iterations,
                    res.evaluations,
                    traj.duration_s,
                    res.status.value,
                    time.perf_counter() - t0,
                    worst,
                    problem.M,
                )
            )
            if worst <= opts.alm_tolerance:
                if not final:  # a coarse stage only seeds the next one
                    break
                flat, st = dense_samples(traj, vehicle, problem.flat_options, opts.check_samples_per_piece)
                checks = sample_checks(flat, st, traj, check_set, problem)
                violated = [c for c in checks if not c.satisfied]
                if not violated:
                    break
                # the samples hold but the dense grid does not: a peak between samples; the pieces
                # where it lies get twice the nodes (up to check_samples_per_piece), the others keep theirs
                dense, tol = piece_excess(flat, st, traj, check_set)
                if not self._refine_samples(problem, (dense > tol).any(axis=1)):
                    for c in violated:
                        name = "gate_frame" if c.name == "gate_clearance" else c.name
                        if name in problem.constraints.names:
                            problem.tighten(name, opts.alm_tighten_factor * c.excess)
                continue
            if worst > opts.alm_progress * prev:
                rho = min(rho * opts.alm_rho_growth, opts.alm_rho_max)
            prev = worst
        if checks is None:
            checks = dense_check(traj, check_set, problem, opts.check_samples_per_piece)
        if final and not all(c.satisfied for c in checks):
            # the last round violates a limit: fall back to the fastest earlier round that holds
            for _, xi in sorted(iterates, key=lambda it: it[0]):
                try:
                    ti, ci = self._verdict(problem, xi, check_set)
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
        return x, traj, checks

    def _verdict(self, problem, x, check_set):
        traj = problem.trajectory(x)
        return traj, dense_check(traj, check_set, problem, self.options.check_samples_per_piece)

    def _refine_samples(self, problem: TrajectoryProblem, mask: np.ndarray) -> bool:
        """Double the samples of the pieces in ``mask`` that stay within ``check_samples_per_piece``;
        False when none can."""
        pieces = np.flatnonzero(mask & (2 * problem.samples_per_piece <= self.options.check_samples_per_piece))
        problem.refine_samples(pieces)
        return pieces.size > 0


def _log_optimizer(label: str, res) -> None:
    """One log line per inner solve: debug when it converged or its decrease stalled (the normal end
    of an augmented-Lagrangian round), info when its line search failed or it ran out of iterations
    (the dense verdict still decides the plan)."""
    status = getattr(res.status, "value", str(res.status))
    level = logging.DEBUG if status in ("converged", "stalled") else logging.INFO
    log.log(level, "%s: L-BFGS %s after %d iterations, %d evaluations", label, status, res.iterations, res.evaluations)


def _center_reach(scenario: Scenario, gates: GateSet) -> np.ndarray:
    """Per scenario waypoint, the farthest the vehicle centre may be from its centre (m)."""
    reach = np.zeros(len(scenario.waypoints))
    for k in range(gates.size):
        i = int(gates.waypoint[k])
        r = (
            gates.r_max[k]
            if gates.kinds[k] == BALL
            else float(
                np.max(np.linalg.norm(gates.vertices[k, : gates.nvert[k]] - scenario.waypoints[i].center_m, axis=1))
            )
        )
        reach[i] = max(reach[i], float(r))
    return reach
