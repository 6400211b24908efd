"""Time-optimal morphing-aware planner (paper Sec. III) and its rigid (TOGT-style) baseline."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from morphquad.errors import InfeasibleProblemError
from morphquad.flatness.map import flat_state
from morphquad.model.params import VehicleParams
from morphquad.planning.constraints import ConstraintCheck, ConstraintSet
from morphquad.planning.lbfgs import LbfgsOptions, minimize_lbfgs
from morphquad.planning.guess import initial_guess, pieces_by_rotation, refined_guess
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.problem import DIM, CostOptions, TrajectoryProblem
from morphquad.planning.result import PlanResult, PlanStatus, StageInfo, WaypointPass
from morphquad.scenarios.schema import Limits, Scenario


PENALTIES = ("alm", "smoothed-l1")
ALLOCATIONS = ("rotation", "uniform")


@dataclass(frozen=True, kw_only=True)
class PlannerOptions:
    """Planner options (every default documented; unknown keywords raise ``TypeError``).

    Parameters
    ----------
    rigid : bool
        Plan with a fixed arm (the TOGT baseline). Default False (morphing).
    plan_yaw : bool or None
        Plan the yaw as a fifth flat output (start yaw 0, the rest free), so that a yaw-rate limit
        can be met by turning the heading.  None (default): when the vehicle limits the body rates
        (the ``cpc`` preset: |w_z| <= 3 rad/s); False keeps yaw at 0 as the paper's controller does.
    arm_length_m : float or None
        Fixed arm of a rigid plan (default: ``arm_length_max_m``).
    minco_order : int
        MINCO control order ``s`` (4: minimum snap, default; 3: minimum jerk).
    pieces_per_segment : int
        Polynomial pieces between consecutive waypoints (default 1).
    two_stage : bool
        Solve with one piece per segment first, then refine (default False).
    refine_allocation : str
        How the refinement stage splits the segments.  ``"rotation"`` (default): one piece per
        ``refine_rotation_per_piece_rad`` of thrust-axis turn in the coarse plan (the integral of
        the tilt rate ``|(w_x, w_y)|`` over the segment), ``refine_pieces`` to
        ``refine_max_pieces`` pieces, so flips get more pieces than straights.  ``"uniform"``:
        ``refine_pieces`` in every segment.
    refine_rotation_per_piece_rad : float
        Default 0.5 rad (about 29 deg).  Measured on the built-in scenarios (two-stage):
        seven-stage 10.78 s, Split-S 17.80 s; 0.6 gives 10.87 / 17.88 s a little faster;
        ``"uniform"`` with 3 pieces gives 10.97 / 18.07 s.
    refine_max_pieces : int
        Most pieces a segment gets under ``"rotation"`` (default 8).
    refine_pieces : int
        Pieces per segment under ``"uniform"``, the least a segment gets under ``"rotation"``
        (default 3).
    samples_per_piece : int
        Quadrature samples per piece in the cost, eq. (15) (default 16).
    check_samples_per_piece : int
        Samples per piece of the dense feasibility check (default 64, at least 64).
    r_floor_m : float
        Smallest centre radius a waypoint may have (SPEC-NOTES ``r_floor``, default 0.01 m).
    clearance_margin_m : float
        Kept between the frame and the hole at every waypoint (default 1 mm).
    constraint_margin : float or None
        Fraction of each constraint's scale kept free while optimising, so that the residual
        violation (and the one between samples) stays inside the true limits.  None (default):
        0.003 with ``penalty="alm"`` (which meets the sampled constraints almost exactly), 0.01
        with ``"smoothed-l1"``.
    penalty : str
        ``"alm"`` (default): the constraints of the quadrature of eq. (15), sample by sample,
        enforced by a PHR augmented Lagrangian (a smooth quadratic penalty plus multipliers
        updated between L-BFGS solves); it needs about 3x fewer iterations than the exact
        penalty on the built-in scenarios.  ``"smoothed-l1"``: eq. (15) literally, a weighted
        smoothed-L1 penalty with weight continuation (the paper's / GCOPTER's formulation).
    alm_rho : float
        Initial augmented-Lagrangian penalty ``rho`` (default 30, per second of normalised
        violation squared).
    alm_rho_growth : float
        ``rho`` is multiplied by this when a solve did not cut the worst sampled violation
        below ``alm_progress`` times the previous one (defaults 10 and 0.25).
    alm_progress : float
    alm_rho_max : float
        Cap on ``rho`` (default 1e6).
    alm_rounds : int
        Solves (multiplier updates) per stage at most (default 16).
    alm_tolerance : float
        Worst normalised violation at the quadrature samples accepted as converged (default
        1e-3, i.e. 0.1 % of a constraint's scale beyond the margined limit).
    alm_tighten_factor : float
        When the sampled constraints hold at the most samples but the dense check finds a peak
        between them, that constraint's optimising limit moves inward by this factor times the
        excess found (default 1.5) and the solve continues from the multipliers it has.
    alm_lbfgs : LbfgsOptions
        Optimiser options of each augmented-Lagrangian solve (default: relative decrease 1e-4,
        loose: the multiplier updates carry the accuracy).
    refine_relative_decrease : float
        In a refinement stage the inner relative-decrease tolerance tightens by
        ``alm_decrease_factor`` (default 0.1) per round from ``alm_lbfgs``'s down to this
        (default 1e-5): the refined plan is the accurate one.
    alm_decrease_factor : float
    initial_weight : float
        Smoothed-L1 only: penalty weight of the first solve (default 1e3).  While the dense check
        fails, the weight is multiplied by ``weight_growth`` and the quadrature samples are doubled
        (up to ``check_samples_per_piece``; narrow violations hide between samples), for at most
        ``max_weight_rounds`` solves per stage.
    weight_growth : float
        Smoothed-L1 continuation factor (default 10).
    max_weight_rounds : int
        Smoothed-L1 solves per stage at most (default 4).
    smoothing : float
        Smoothed-L1 width in normalised constraint units (default 0.1; wider converges faster).
    energy_weight : float
        Weight of the control effort regulariser (default 0: purely time-optimal).
    corner_cut_fraction : float
        Initial pass points sit this fraction of the allowed radius toward the inside of the
        corner (default 0.6), so the optimiser starts away from the ball centre.
    initial_accel_mps2 : float or None
        Acceleration used for the initial time allocation (default: ``0.5 g sqrt(TW^2 - 1)``).
    lbfgs : LbfgsOptions
        Optimiser options of the smoothed-L1 solves.
    """

    rigid: bool = False
    plan_yaw: bool | None = None
    arm_length_m: float | None = None
    minco_order: int = 4
    pieces_per_segment: int = 1
    two_stage: bool = False
    refine_pieces: int = 3
    refine_allocation: str = "rotation"
    refine_rotation_per_piece_rad: float = 0.5
    refine_max_pieces: int = 8
    samples_per_piece: int = 16
    check_samples_per_piece: int = 64
    r_floor_m: float = 0.01
    clearance_margin_m: float = 1e-3
    constraint_margin: float | None = None
    penalty: str = "alm"
    alm_rho: float = 30.0
    alm_rho_growth: float = 10.0
    alm_progress: float = 0.25
    alm_rho_max: float = 1e6
    alm_rounds: int = 16
    alm_tolerance: float = 1e-3
    alm_tighten_factor: float = 1.5
    alm_lbfgs: LbfgsOptions = field(default_factory=lambda: LbfgsOptions(relative_decrease=1e-4))
    refine_relative_decrease: float = 1e-5
    alm_decrease_factor: float = 0.1
    initial_weight: float = 1e3
    weight_growth: float = 10.0
    max_weight_rounds: int = 4
    smoothing: float = 0.1
    energy_weight: float = 0.0
    corner_cut_fraction: float = 0.6
    initial_accel_mps2: float | None = None
    lbfgs: LbfgsOptions = field(default_factory=LbfgsOptions)

    def __post_init__(self) -> None:
        if self.minco_order not in (3, 4):
            raise ValueError(f"minco_order must be 3 or 4, got {self.minco_order}")
        if self.pieces_per_segment < 1 or self.refine_pieces < 1:
            raise ValueError("pieces_per_segment and refine_pieces must be >= 1")
        if self.check_samples_per_piece < 64:
            raise ValueError(f"check_samples_per_piece must be >= 64, got {self.check_samples_per_piece}")
        if self.samples_per_piece < 2:
            raise ValueError("samples_per_piece must be >= 2")
        if self.refine_allocation not in ALLOCATIONS:
            raise ValueError(f"refine_allocation must be one of {ALLOCATIONS}, got {self.refine_allocation!r}")
        if not (self.refine_rotation_per_piece_rad > 0 and self.refine_max_pieces >= 1):
            raise ValueError("refine_rotation_per_piece_rad must be > 0 and refine_max_pieces >= 1")
        if self.penalty not in PENALTIES:
            raise ValueError(f"penalty must be one of {PENALTIES}, got {self.penalty!r}")
        if not (self.alm_rho > 0 and self.alm_rho_growth >= 1 and self.alm_rho_max >= self.alm_rho
                and self.alm_rounds >= 1 and self.alm_tolerance > 0 and 0 < self.alm_progress <= 1):
            raise ValueError("augmented-Lagrangian options: need alm_rho > 0, alm_rho_growth >= 1, "
                             "alm_rho_max >= alm_rho, alm_rounds >= 1, alm_tolerance > 0, 0 < alm_progress <= 1")

    @property
    def margin(self) -> float:
        """The constraint margin in force (see ``constraint_margin``)."""
        if self.constraint_margin is not None:
            return self.constraint_margin
        return 0.003 if self.penalty == "alm" else 0.01

    @classmethod
    def from_mapping(cls, values: dict) -> "PlannerOptions":
        """Build from a mapping, refusing unknown keys with the list of known ones."""
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f"unknown planner option(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**values)


@dataclass(frozen=True)
class _Gates:
    centers: np.ndarray
    radius: np.ndarray    # effective hole radius (minus the clearance margin)
    hole: np.ndarray      # true hole radius
    r_min: np.ndarray
    r_max: np.ndarray


def _gates(scenario: Scenario, vehicle: VehicleParams, opts: PlannerOptions, morphing: bool, fixed_arm: float) -> _Gates:
    centers = np.array([w.center_m for w in scenario.waypoints], dtype=float).reshape(-1, 3)
    hole = np.array([w.radius_m for w in scenario.waypoints], dtype=float)
    eff = hole - opts.clearance_margin_m
    if morphing:
        r_max = eff - vehicle.arm_length_min_m
        r_min = np.maximum(eff - vehicle.arm_length_max_m, opts.r_floor_m)
        need, arm_txt = vehicle.arm_length_min_m, f"the shortest arm {vehicle.arm_length_min_m:g} m"
    else:
        r_max = eff - fixed_arm
        r_min = r_max.copy()
        need, arm_txt = fixed_arm, f"the fixed arm {fixed_arm:g} m"
    bad = np.flatnonzero(r_max < opts.r_floor_m)
    if bad.size:
        i = int(bad[0])
        raise InfeasibleProblemError(
            f"waypoint {i} (centre ({', '.join(f'{c:g}' for c in centers[i])}), hole radius {hole[i]:g} m) is impassable "
            f"with {arm_txt}: hole - arm - clearance margin = {r_max[i]:.4f} m < r_floor {opts.r_floor_m:g} m "
            f"(needs a hole of at least {need + opts.r_floor_m + opts.clearance_margin_m:.4f} m)"
            + (f"; {bad.size} of {hole.size} waypoints are impassable" if bad.size > 1 else ""))
    r_min = np.minimum(r_min, r_max)
    return _Gates(centers, eff, hole, r_min, r_max)


def _boundary(b, arm: float, s: int) -> np.ndarray:
    out = np.zeros((s, DIM))
    out[0, :3] = b.position_m
    out[1, :3] = b.velocity_mps
    if s > 2:
        out[2, :3] = b.acceleration_mps2
    out[0, 3] = arm
    return out


class Planner:
    """Plans a scenario; reusable across scenarios.

    Parameters
    ----------
    options : PlannerOptions, optional
    """

    def __init__(self, options: PlannerOptions | None = None):
        self.options = options or PlannerOptions()

    def plan(self, scenario: Scenario, vehicle: VehicleParams, *, limits: Limits | None = None,
             on_progress=None) -> PlanResult:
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
                f"[{vehicle.arm_length_min_m:g}, {vehicle.arm_length_max_m:g}] m")
        gates = _gates(scenario, vehicle, opts, morphing, fixed_arm)
        s = opts.minco_order
        start_arm = fixed_arm if not morphing else (scenario.start.arm_length_m or vehicle.arm_length_max_m)
        end_arm = fixed_arm if not morphing else (scenario.end.arm_length_m or vehicle.arm_length_max_m)
        for label, arm in (("start", start_arm), ("end", end_arm)):
            if morphing and not (vehicle.arm_length_min_m <= arm <= vehicle.arm_length_max_m):
                raise InfeasibleProblemError(
                    f"{label} arm_length {arm:g} m is outside the vehicle's range "
                    f"[{vehicle.arm_length_min_m:g}, {vehicle.arm_length_max_m:g}] m")
        head = _boundary(scenario.start, start_arm, s)
        tail = _boundary(scenario.end, end_arm, s)
        free_end = morphing and scenario.end.arm_length_m is None
        plan_yaw = opts.plan_yaw if opts.plan_yaw is not None else vehicle.max_body_rate_radps is not None
        constraints = ConstraintSet(vehicle, limits, morphing=morphing, margin=opts.margin)
        check_set = ConstraintSet(vehicle, limits, morphing=morphing, margin=0.0)
        cost_opts = CostOptions(samples_per_piece=opts.samples_per_piece, smoothing=opts.smoothing,
                                energy_weight=opts.energy_weight)

        def make(k):
            return TrajectoryProblem(vehicle, constraints, head, tail, gates.centers, gates.r_min, gates.r_max,
                                     gates.radius, pieces_per_segment=k, morphing=morphing, fixed_arm_m=fixed_arm,
                                     s=s, options=cost_opts, free_end_arm=free_end, plan_yaw=plan_yaw)

        stages_k = [1, opts.refine_pieces] if opts.two_stage else [opts.pieces_per_segment]
        stage_log: list[StageInfo] = []
        problem = x = None
        checks = ()
        traj = None
        weight = opts.initial_weight
        for si, k in enumerate(stages_k):
            if si > 0 and opts.refine_allocation == "rotation":
                new = make(pieces_by_rotation(traj, vehicle, opts.refine_rotation_per_piece_rad, opts.refine_pieces,
                                               opts.refine_max_pieces))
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
                x, traj, checks = self._solve_alm(problem, x, check_set, vehicle, stage_log, label, on_progress,
                                                  final=last, refine=si > 0)
            else:
                x, traj, checks, weight = self._solve_l1(problem, x, check_set, vehicle, stage_log, label,
                                                         on_progress, weight, opts.max_weight_rounds if last else 1)
        wps, clearance = self._waypoint_passes(traj, gates, problem.waypoint_rows)
        checks = checks + (clearance,)
        status = PlanStatus.FEASIBLE if all(c.satisfied for c in checks) else PlanStatus.INFEASIBLE
        dense_t = np.linspace(0.0, traj.duration_s, max(2000, 64 * traj.num_pieces))
        d = traj.derivatives(dense_t, 1)
        speed = np.linalg.norm(d[1, :, :3], axis=1)
        path_len = float(np.trapezoid(speed, dense_t))
        return PlanResult(
            scenario_name=scenario.name, vehicle=vehicle, mode="morphing" if morphing else "rigid",
            trajectory=traj, lap_time_s=traj.duration_s, path_length_m=path_len,
            arm_length_min_m=float(d[0, :, 3].min()), arm_length_max_m=float(d[0, :, 3].max()),
            waypoints=wps, checks=checks, status=status,
            iterations=sum(si.iterations for si in stage_log), evaluations=sum(si.evaluations for si in stage_log),
            wall_time_s=time.perf_counter() - t_start, limits=limits, stages=tuple(stage_log))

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
            x = res.x
            traj, checks = self._verdict(problem, x, check_set, vehicle)
            stage_log.append(StageInfo(problem.K, weight, res.iterations, res.evaluations, traj.duration_s,
                                       res.status.value, time.perf_counter() - t0, num_pieces=problem.M))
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
        are doubled (multipliers interpolated) up to ``check_samples_per_piece``, after that the
        violated limit is tightened (``alm_tighten_factor``).  The L-BFGS curvature pairs carry
        over from round to round.
        """
        opts = self.options
        problem.set_weights({nm: 1.0 for nm in problem.constraints.names})
        problem.set_samples(opts.samples_per_piece)  # same count: the multipliers start at 0
        rho, prev = opts.alm_rho, np.inf
        memory = None
        decrease = opts.alm_lbfgs.relative_decrease
        floor = opts.refine_relative_decrease if refine else decrease
        for _ in range(opts.alm_rounds):
            problem.rho = rho
            if on_progress is not None:
                on_progress(f"{label}, rho {rho:.0e}")
            t0 = time.perf_counter()
            inner = replace(opts.alm_lbfgs, relative_decrease=max(floor, decrease))
            decrease *= opts.alm_decrease_factor
            res = minimize_lbfgs(problem.cost_and_gradient, x, inner, memory)
            x, memory = res.x, res.memory
            traj = self._trajectory(problem, x)  # also refreshes the sampled h_i
            worst = problem.update_multipliers()
            checks = None  # the dense check only where it decides something
            stage_log.append(StageInfo(problem.K, rho, res.iterations, res.evaluations, traj.duration_s,
                                       res.status.value, time.perf_counter() - t0, worst, problem.M))
            if worst <= opts.alm_tolerance:
                if not final:  # a coarse stage only seeds the next one
                    break
                checks = self._dense_check(traj, check_set, vehicle, problem)
                violated = [c for c in checks if not c.satisfied]
                if not violated:
                    break
                # the samples hold but the dense grid does not: a peak between samples
                if problem.kappa < opts.check_samples_per_piece:
                    problem.set_samples(min(2 * problem.kappa, opts.check_samples_per_piece))
                else:
                    for c in violated:
                        problem.tighten(c.name, opts.alm_tighten_factor * c.excess)
                continue
            if worst > opts.alm_progress * prev:
                rho = min(rho * opts.alm_rho_growth, opts.alm_rho_max)
            prev = worst
        if checks is None:
            checks = self._dense_check(traj, check_set, vehicle, problem)
        return x, traj, checks

    def _trajectory(self, problem, x) -> PolyTrajectory:
        ev = problem.evaluate(x, need_grad=False)[2]
        return PolyTrajectory(ev.coefficients, ev.durations_s)

    def _verdict(self, problem, x, check_set, vehicle):
        traj = self._trajectory(problem, x)
        return traj, self._dense_check(traj, check_set, vehicle, problem)

    def _dense_check(self, traj: PolyTrajectory, check_set: ConstraintSet, vehicle: VehicleParams,
                     problem: TrajectoryProblem) -> tuple[ConstraintCheck, ...]:
        k = self.options.check_samples_per_piece
        local = np.linspace(0.0, 1.0, k)
        t = (traj.start_times_s[:, None] + local[None, :] * traj.durations_s[:, None]).ravel()
        flat = traj.sample(t)
        st = flat_state(vehicle, flat)
        return check_set.check(flat, st)

    def _waypoint_passes(self, traj: PolyTrajectory, gates: _Gates, rows: np.ndarray):
        n = gates.centers.shape[0]
        ends = np.cumsum(traj.durations_s)
        t_wp = ends[rows]
        d = traj.derivatives(t_wp, 0)[0]
        out = []
        worst = -np.inf
        for i in range(n):
            p, ell = d[i, :3], float(d[i, 3])
            dist = float(np.linalg.norm(p - gates.centers[i]))
            allowed = float(gates.hole[i] - ell)
            clear = allowed - dist
            worst = max(worst, -clear)
            out.append(WaypointPass(i, float(t_wp[i]), p, ell, gates.centers[i], float(gates.hole[i]), dist, allowed,
                                    clear, dist / allowed if allowed > 0 else float("inf")))
        check = ConstraintCheck("gate_clearance", "m", 0.0, -worst, worst, worst, 1e-3)
        return tuple(out), check
