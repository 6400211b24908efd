"""The planning problem of a scenario, set up once per plan: the mode (morphing or rigid), the
crossings, the boundary rows, the constraints to optimise and to check, and the problem of each
piece structure (:meth:`PlanSetup.problem`).  Every input is validated here, before any solve:
a problem no plan can satisfy raises, naming its cause.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from morphquad.errors import InfeasibleProblemError
from morphquad.flatness.map import FlatnessOptions
from morphquad.model.params import VehicleParams
from morphquad.planning.kernels.threads import ThreadTuner
from morphquad.planning.options import DEFAULT_CLEARANCE_M, PlannerOptions, SmoothedL1Options
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.gates import BALL, GateSet, gate_set
from morphquad.planning.problem.trajectory_problem import TrajectoryProblem, boundary_rows
from morphquad.planning.problem.validate import validate_problem
from morphquad.scenarios.schema import Limits, Scenario

if TYPE_CHECKING:  # pragma: no cover
    from morphquad.maps.pipeline import Corridor
    from morphquad.planning.problem.corridor import MapCheck


@dataclass(frozen=True)
class PlanSetup:
    """What every stage of one plan shares.

    Attributes
    ----------
    scenario, vehicle, limits, options : the inputs (``limits`` the extra limits in force)
    morphing : bool                 the arm is a decision variable
    fixed_arm_m : float             the arm of a rigid plan, m
    gates : GateSet                 the crossings
    frame_fit : bool                the frame-fit constraint of planar gates is in force
    head, tail : (s, 4)             MINCO boundary rows of the start and the end
    free_end_arm : bool             the end arm length is a decision variable
    plan_yaw : bool                 the yaw is the fifth flat output
    constraints : ConstraintSet     the constraints the optimiser sees (with the margins)
    check_set : ConstraintSet       the true limits, for the dense verdict
    flat_options : FlatnessOptions  the flatness map (its external acceleration)
    tuner : ThreadTuner             the thread count of the cost kernel, shared by every stage
    corridor : Corridor or None     a map scenario: the route and the polytopes
                                    (:func:`~morphquad.maps.pipeline.build_corridor`, for the
                                    smallest frame the plan may use)
    map_check : MapCheck or None    a map scenario: the frame's distance to the raw points
    """

    scenario: Scenario
    vehicle: VehicleParams
    limits: Limits
    options: PlannerOptions
    morphing: bool
    fixed_arm_m: float
    gates: GateSet
    frame_fit: bool
    head: np.ndarray
    tail: np.ndarray
    free_end_arm: bool
    plan_yaw: bool
    constraints: ConstraintSet
    check_set: ConstraintSet
    flat_options: FlatnessOptions
    tuner: ThreadTuner
    corridor: Corridor | None = None
    map_check: MapCheck | None = None

    @classmethod
    def build(cls, scenario: Scenario, vehicle: VehicleParams, limits: Limits, options: PlannerOptions) -> PlanSetup:
        """Set up (and validate) the problem of planning ``scenario`` for ``vehicle``.

        Raises
        ------
        InfeasibleProblemError
            A waypoint is impassable, a boundary arm length or the fixed arm is outside the
            vehicle's range, or the limits contradict the scenario
            (:func:`~morphquad.planning.problem.validate.validate_problem`).
        """
        import numba

        opts, mg = options, options.margins
        morphing = not opts.rigid and not vehicle.is_rigid
        fixed_arm = opts.arm_length_m if opts.arm_length_m is not None else vehicle.arm_length_max_m
        if not morphing:
            _in_range("--arm-length", fixed_arm, vehicle, slack=1e-12)
        clearance = mg.clearance_margin_m
        if clearance is None:
            clearance = scenario.clearance_margin_m if scenario.clearance_margin_m is not None else DEFAULT_CLEARANCE_M
        gates = gate_set(
            scenario,
            vehicle,
            clearance_margin_m=clearance,
            r_floor_m=mg.r_floor_m,
            morphing=morphing,
            fixed_arm=fixed_arm,
            clip_margin=mg.clip_clearance_margin,
            point_gates=opts.point_gates,
        )
        frame_fit = gates.frame and gates.any_planar
        corridor = map_check = None
        if scenario.map is not None:  # the front end first: a bad map is refused before the rest
            corridor, map_check = _corridor(scenario, vehicle, morphing, fixed_arm, clearance, gates)
        _validate(scenario, vehicle, limits, opts, gates, corridor)
        s = opts.minco_order
        start_arm = fixed_arm if not morphing else (scenario.start.arm_length_m or vehicle.arm_length_max_m)
        end_arm = fixed_arm if not morphing else (scenario.end.arm_length_m or vehicle.arm_length_max_m)
        if morphing:
            _in_range("start arm_length", start_arm, vehicle)
            _in_range("end arm_length", end_arm, vehicle)
        constraints = ConstraintSet(
            vehicle,
            limits,
            morphing=morphing,
            margin=opts.margin,
            rotor_floor_margin=mg.rotor_floor_margin,
            rotor_ceiling_margin=mg.rotor_ceiling_margin,
            gate_frame=frame_fit,
            corridor_clearance_m=None if corridor is None else corridor.clearance_m,
        )
        return cls(
            scenario=scenario,
            vehicle=vehicle,
            limits=limits,
            options=opts,
            morphing=morphing,
            fixed_arm_m=fixed_arm,
            gates=gates,
            frame_fit=frame_fit,
            head=boundary_rows(scenario.start, start_arm, s),
            tail=boundary_rows(scenario.end, end_arm, s),
            free_end_arm=morphing and scenario.end.arm_length_m is None,
            plan_yaw=opts.plan_yaw if opts.plan_yaw is not None else vehicle.max_body_rate_radps is not None,
            constraints=constraints,
            check_set=ConstraintSet(vehicle, limits, morphing=morphing, margin=0.0, map_check=map_check),
            flat_options=FlatnessOptions(external_acceleration_mps2=opts.external_acceleration_mps2),
            tuner=ThreadTuner(numba.get_num_threads()),  # one per plan, adopted by every stage
            corridor=corridor,
            map_check=map_check,
        )

    def problem(self, pieces_per_segment: int | np.ndarray) -> TrajectoryProblem:
        """The problem of one piece structure (pieces per segment: one number, or one per segment;
        a map scenario: pieces per corridor polytope, a segment per leg of the route)."""
        opts = self.options
        solver = opts.solver
        pieces = None
        if self.corridor is not None:
            from morphquad.planning.problem.corridor import corridor_pieces  # maps load for a map only

            k = int(np.max(pieces_per_segment))
            pieces = corridor_pieces(self.corridor, k, self.vehicle.frame_thickness_m)
            pieces_per_segment = k * np.asarray(self.corridor.legs, dtype=np.int64)
        return TrajectoryProblem(
            self.vehicle,
            self.constraints,
            self.head,
            self.tail,
            self.gates,
            pieces_per_segment=pieces_per_segment,
            morphing=self.morphing,
            fixed_arm_m=self.fixed_arm_m,
            s=opts.minco_order,
            samples_per_piece=opts.sampling.samples_per_piece,
            # the smoothed L1's width; the augmented Lagrangian never evaluates it (rho > 0)
            smoothing=solver.smoothing if isinstance(solver, SmoothedL1Options) else 0.0,
            energy_weight=opts.energy_weight,
            free_end_arm=self.free_end_arm,
            plan_yaw=self.plan_yaw,
            flat_options=self.flat_options,
            tuner=self.tuner,
            corridor=pieces,
        )


def _corridor(
    scenario: Scenario, vehicle: VehicleParams, morphing: bool, fixed_arm: float, margin: float, gates: GateSet
):
    """The corridor of a map scenario for the smallest frame the plan may use (the shortest arm
    of a morphing vehicle, the fixed one of a rigid plan), through every crossing's centre in
    order (one leg of the route, and one segment of the plan, between consecutive crossings),
    and the dense check of the frame's distance to the raw points (kept at least the points'
    spacing, and the clearance margin).

    Raises
    ------
    MapInputError, NoPassageError
        From :func:`~morphquad.maps.pipeline.build_corridor` (a bad map, a crossing the frame
        cannot be at, or no passage)."""
    from morphquad.maps.pipeline import build_corridor, map_clearance_m
    from morphquad.planning.problem.corridor import MapCheck

    spec = scenario.map
    assert spec is not None
    clearance = map_clearance_m(spec, margin)
    corridor = build_corridor(
        spec,
        scenario.start.position_m,
        scenario.end.position_m,
        arm_length_m=vehicle.arm_length_min_m if morphing else fixed_arm,
        frame_margin_m=vehicle.frame_margin_m,
        thickness_m=vehicle.frame_thickness_m,
        clearance_m=clearance,
        source=scenario.source or scenario.name,
        via_m=gates.centers,
        via_names=tuple(_crossing_name(scenario, gates, k) for k in range(gates.size)),
    )
    check = MapCheck(corridor.index, spec.bounds_m, vehicle.frame_margin_m, vehicle.frame_thickness_m, clearance)
    return corridor, check


def _crossing_name(scenario: Scenario, gates: GateSet, k: int) -> str:
    """How a message names crossing ``k``: ``waypoints.<i>`` (its name), a tunnel's section."""
    i = int(gates.waypoint[k])
    name = scenario.waypoints[i].name
    sec = int(gates.section[k])
    return f"waypoints.{i}" + (f" ({name})" if name else "") + (f" section {sec}" if sec else "")


def _in_range(label: str, arm_m: float, vehicle: VehicleParams, slack: float = 0.0) -> None:
    if not (vehicle.arm_length_min_m - slack <= arm_m <= vehicle.arm_length_max_m + slack):
        raise InfeasibleProblemError(
            f"{label} {arm_m:g} m is outside the vehicle's range "
            f"[{vehicle.arm_length_min_m:g}, {vehicle.arm_length_max_m:g}] m"
        )


def _validate(
    scenario: Scenario, vehicle: VehicleParams, limits: Limits, opts: PlannerOptions, gates: GateSet, corridor=None
) -> None:
    """:func:`~morphquad.planning.problem.validate.validate_problem` with the margins in force."""
    mg = opts.margins
    if corridor is None:
        pieces = opts.final_pieces_per_segment * (gates.size + 1)
    else:
        from morphquad.planning.problem.corridor import MAP_PIECES_PER_POLYTOPE

        pieces = MAP_PIECES_PER_POLYTOPE * len(corridor.polytopes)
    f_rng = vehicle.rotor_thrust_max_n - vehicle.rotor_thrust_min_n
    floor = opts.margin if mg.rotor_floor_margin is None else mg.rotor_floor_margin
    ceiling = opts.margin if mg.rotor_ceiling_margin is None else mg.rotor_ceiling_margin
    validate_problem(
        scenario,
        vehicle,
        limits,
        max_center_offset_m=_center_reach(scenario, gates),
        pieces=pieces,
        rotor_floor_n=vehicle.rotor_thrust_min_n + floor * f_rng,
        rotor_ceiling_n=vehicle.rotor_thrust_max_n - ceiling * f_rng,
        external_acceleration_mps2=opts.external_acceleration_mps2,
    )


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
