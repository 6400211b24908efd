"""Time-optimal morphing-aware planner (paper Sec. III) and its rigid (TOGT-style) baseline.

A plan is set up once (:class:`~morphquad.planning.problem.setup.PlanSetup`: mode, crossings,
constraints, every input validated), solved stage by stage
(:mod:`morphquad.planning.solve.stages`: one-shot, or coarse then refined, possibly from two
coarse structures), and judged by the dense verdict (:mod:`morphquad.planning.problem.check`).
"""

from __future__ import annotations

import logging
import time

from morphquad.model.params import VehicleParams
from morphquad.planning.options import PlannerOptions
from morphquad.planning.problem.check import path_summary, waypoint_passes
from morphquad.planning.problem.setup import PlanSetup
from morphquad.planning.result import MapStages, PlanResult, PlanStatus
from morphquad.planning.solve.stages import Run, run_stages, stage_structures
from morphquad.scenarios.schema import Limits, Scenario

log = logging.getLogger(__name__)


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
        t_start = time.perf_counter()
        if scenario.map is not None and on_progress is not None:
            on_progress("map: grid, route and corridor")
        setup = PlanSetup.build(scenario, vehicle, limits if limits is not None else scenario.limits, self.options)
        t_solve = time.perf_counter()
        runs = [run_stages(setup, stages_k, on_progress) for stages_k in stage_structures(setup)]
        return plan_result(setup, runs, t_start, t_solve)


def plan_result(setup: PlanSetup, runs: list[Run], t_start: float, t_solve: float | None = None) -> PlanResult:
    """The result of the passes ``runs``: the fastest feasible one (else the fastest), with the
    crossings, the checks and the verdict; ``t_start`` is the plan's start and ``t_solve`` that
    of its first stage (``perf_counter``; a map plan's stage timings)."""
    t_verdict = time.perf_counter()
    # several coarse structures (a small track): the fastest feasible refined plan, else the fastest
    run = min(runs, key=lambda r: (not r.satisfied, r.trajectory.duration_s))
    problem, traj = run.problem, run.trajectory
    name = setup.scenario.name
    # (with gates that need the frame the coarse stage ignores the frame fit: slower is expected)
    if len(run.stage_pieces) > 1 and not setup.frame_fit and traj.duration_s >= run.coarse_lap_s * (1.0 - 1e-4):
        log.warning(
            "%s: the refinement (%d pieces) did not shorten the coarse plan (%.3f s); with many pieces "
            "per segment the optimiser can stall at its start: fewer refine pieces may refine better",
            name,
            problem.M,
            run.coarse_lap_s,
        )
    wps, clearance = waypoint_passes(traj, setup.gates, problem)
    checks = tuple(c for c in run.checks if c.name != "gate_clearance") + (clearance,)
    status = PlanStatus.FEASIBLE if all(c.satisfied for c in checks) else PlanStatus.INFEASIBLE
    if status is PlanStatus.INFEASIBLE:
        log.info(
            "%s: the plan violates %s after the dense check",
            name,
            ", ".join(
                f"{c.name} (by {c.excess:.3g} {c.unit}, tolerance {c.tolerance:.3g})" for c in checks if not c.satisfied
            ),
        )
    path_len, arm_min, arm_max = path_summary(traj)
    map_clearance = stages = None
    if setup.corridor is not None and setup.map_check is not None:
        map_clearance = _map_clearance(traj, setup)
        front = setup.corridor.stages
        stages = MapStages(
            front.index_s,
            front.grid_s,
            front.route_s,
            front.corridor_s,
            t_verdict - (t_solve if t_solve is not None else t_start),
            time.perf_counter() - t_verdict,
        )
    return PlanResult(
        scenario_name=name,
        vehicle=setup.vehicle,
        mode="morphing" if setup.morphing else "rigid",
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
        limits=setup.limits,
        stages=tuple(run.log),
        flatness=setup.flat_options,
        point_gates=setup.options.point_gates,
        map_stages=stages,
        map_clearance=map_clearance,
        corridor=setup.corridor,
        map_check=setup.map_check,
    )


def _map_clearance(traj, setup: PlanSetup):
    """The frame's distance to the raw points on the dense grid (:class:`~morphquad.maps.verdict.MapClearance`)."""
    from morphquad.model.rotation import quat_to_rotmat
    from morphquad.planning.problem.check import dense_samples

    flat, st = dense_samples(traj, setup.vehicle, setup.flat_options, setup.options.sampling.check_samples_per_piece)
    z = quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]
    assert setup.map_check is not None
    return setup.map_check.clearance(flat.time_s, flat.position_m, z, flat.arm_length_m)
