"""Plans a controller can track: the scenario's limits tightened to what the controller honours,
with explicit margins left to the feedback at both rotor limits, in tilt and thrust, in turning,
and at every hole.

Why these margins (the ``morphing`` preset, measured with ``benchmarks/robustness.py``): a
time-optimal plan rides the rotors' ceiling while it accelerates and spends their range on turning,
so that whatever the plant does differently (slower motors, a heavier frame, a harder frame to
turn) leaves the feedback nothing to catch up with.  The ceiling keeps 15 % of the rotor-thrust
range (motor lag x2 on the seven-stage corridor: diverged with 5 %, 1 cm RMSE with 15 %), and the
plan is made for a frame 30 % harder to turn than the model (inertia x1.3: diverged, 0.4 cm), so
that its turns leave a quarter of their torque to the feedback; the lap costs 2-3 % for both.
Hover needs only 7.9 % more rotor speed than the rotors' minimum (four rotors at minimum give
0.86 m g), so a plant 10 % lighter than the model, or an updraft of 1 m/s^2, needs ~0.9 m g of
thrust and the plan's descents must leave that much room above the floor.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from morphquad.control.dual_loop import ControllerOptions
from morphquad.errors import OptionsError
from morphquad.model.params import VehicleParams
from morphquad.planning.options import PlannerOptions
from morphquad.planning.result import PlanResult
from morphquad.planning.solve.planner import Planner
from morphquad.scenarios.schema import Limits, Scenario


@dataclass(frozen=True, kw_only=True)
class TrackingMargins:
    """What a trackable plan leaves to the feedback (documented defaults).

    Parameters
    ----------
    rotor_floor : float
        Fraction of the rotor-thrust range kept above the rotors' minimum (default 0.05), and at
        most half the room hover leaves there (a plan made for a steady updraft hovers close to
        the floor).
    rotor_ceiling : float
        Fraction kept below the maximum (default 0.15).
    other : float
        Fraction of every other limit's scale (servo rate, speed, ...; default 0.05).
    tilt_deg : float
        The plan's tilt stays this far below the controller's bound (default 0 deg).
    thrust_fraction : float
        The plan's total thrust stays below this fraction of the controller's bound (default 1).
    clearance_m : float
        Clearance kept at every hole, beyond the planner's; holes that cannot keep it get what
        they allow (default 1 cm, the tracking error of a refined plan with motion capture).
    inertia_scale : float
        The plan is made for the model's inertia times this (default 1.3) and flown on the model:
        its turns need that much more torque than the model's, which is left to the feedback.
    """

    rotor_floor: float = 0.05
    rotor_ceiling: float = 0.15
    other: float = 0.05
    tilt_deg: float = 0.0
    thrust_fraction: float = 1.0
    clearance_m: float = 0.01
    inertia_scale: float = 1.3

    @classmethod
    def for_sensors(cls, suite) -> TrackingMargins:
        """Margins whose clearance is sized to the tracking error these sensors give (the flown
        errors of ``benchmarks/robustness.py``): 1 cm with ideal sensors or motion capture (a refined plan
        passes its first gate before an initial offset has gone), 2 cm with the ``onboard``
        preset; a custom suite gets 1 cm plus twice its position noise."""
        name = getattr(suite, "name", "")
        clearance = {"ideal": 0.01, "mocap": 0.01, "onboard": 0.02}.get(
            name, 0.01 + 2.0 * float(getattr(getattr(suite, "pose", None), "position_noise_m", 0.0))
        )
        return cls(clearance_m=clearance)

    def planning_vehicle(self, vehicle: VehicleParams) -> VehicleParams:
        """The vehicle the plan is made for: the model with its inertia scaled by ``inertia_scale``."""
        if self.inertia_scale == 1:
            return vehicle
        k = self.inertia_scale
        jb, ja = vehicle.inertia_base_kgm2, vehicle.inertia_arm_kg
        return dataclasses.replace(
            vehicle,
            inertia_base_kgm2=(k * jb[0], k * jb[1], k * jb[2]),
            inertia_arm_kg=(k * ja[0], k * ja[1], k * ja[2]),
        )

    def __post_init__(self) -> None:
        for name in ("rotor_floor", "rotor_ceiling", "other"):
            v = getattr(self, name)
            if not 0 <= v < 0.5:
                raise OptionsError(f"tracking margin {name} must be in [0, 0.5), got {v!r}")
        if not (0 <= self.tilt_deg < 30 and 0.5 < self.thrust_fraction <= 1 and 0 <= self.clearance_m < 0.5):
            raise OptionsError(
                "tracking margins: need 0 <= tilt_deg < 30, 0.5 < thrust_fraction <= 1, 0 <= clearance_m < 0.5"
            )
        if not 1 <= self.inertia_scale <= 3:
            raise OptionsError(f"tracking margin inertia_scale must be in [1, 3], got {self.inertia_scale!r}")


TRACKING_ROTOR_MARGIN = TrackingMargins().other
"""The general constraint margin of a trackable plan (kept for scripts of earlier versions)."""


def tracking_limits(
    vehicle: VehicleParams,
    controller: ControllerOptions,
    scenario_limits: Limits | None = None,
    margins: TrackingMargins | None = None,
) -> Limits:
    """The scenario's limits tightened to what the controller honours, less the margins: tilt
    below its bound, total thrust below its bound (:meth:`ControllerOptions.resolve`)."""
    m = margins or TrackingMargins()
    base = scenario_limits or Limits()
    cs = controller.resolve(vehicle)
    tilt = math.degrees(cs.tilt_max_rad) - m.tilt_deg
    thrust = m.thrust_fraction * cs.thrust_max_n
    return dataclasses.replace(
        base,
        max_tilt_deg=min(tilt, base.max_tilt_deg or tilt),
        max_total_thrust_n=min(thrust, base.max_total_thrust_n or thrust),
    )


TRACKING_REFINEMENT = {"refine_pieces": 4, "refine_rotation_per_piece_rad": 0.3}
"""The refinement of a trackable plan when the caller keeps the planner's defaults."""


def trackable_planner_options(
    planner_options: PlannerOptions | None = None,
    margins: TrackingMargins | None = None,
    vehicle: VehicleParams | None = None,
    controller: ControllerOptions | None = None,
) -> PlannerOptions:
    """``planner_options`` (default: the planner's defaults) with the tracking margins applied:
    the margins are *raised* to the tracking ones, never lowered (a caller's larger margin stays),
    except that the floor margin is capped by the room hover leaves above the rotors' minimum
    (``vehicle`` given), so a plan for a known updraft can still hover.  The cap is the
    controller's collective clip (``torque_reserve``) plus half the room left above it, or half
    the room when hover sits below the clip: a plan whose descents go below the clip asks for a
    collective the controller will not command.  A lower cap leaves a lighter frame's laps above
    their plan on every descent; a higher one lets them go fast enough for unmodelled lift to
    carry them over a gate (``benchmarks/robustness.py``, a 10 % lighter frame in RotorPy's air).

    A refinement left at the planner's defaults becomes :data:`TRACKING_REFINEMENT`: finer pieces
    win back the lap time the margins cost."""
    m = margins or TrackingMargins()
    base = planner_options or PlannerOptions()
    defaults = PlannerOptions().stages
    if (base.stages.refine_pieces, base.stages.refine_rotation_per_piece_rad) == (
        defaults.refine_pieces,
        defaults.refine_rotation_per_piece_rad,
    ):
        base = base.updated(**TRACKING_REFINEMENT)
    floor = m.rotor_floor
    if vehicle is not None:
        hover = vehicle.hover_rotor_thrust_n(base.external_acceleration_mps2)
        room = (hover - vehicle.rotor_thrust_min_n) / (vehicle.rotor_thrust_max_n - vehicle.rotor_thrust_min_n)
        clip = (controller or ControllerOptions()).torque_reserve
        cap = clip + 0.5 * (room - clip) if room > clip else 0.5 * room
        floor = min(floor, max(cap, 0.0))

    def at_least(value: float | None, floor: float) -> float:
        return floor if value is None else max(value, floor)

    mg = base.margins
    return base.updated(
        constraint_margin=at_least(mg.constraint_margin, m.other),
        rotor_floor_margin=at_least(mg.rotor_floor_margin, floor),
        rotor_ceiling_margin=at_least(mg.rotor_ceiling_margin, m.rotor_ceiling),
        clearance_margin_m=max(mg.clearance_margin_m or 0.0, m.clearance_m),
        clip_clearance_margin=True,
    )


def plan_for_tracking(
    scenario: Scenario,
    vehicle: VehicleParams,
    controller: ControllerOptions | None = None,
    planner_options: PlannerOptions | None = None,
    on_progress=None,
    *,
    margins: TrackingMargins | None = None,
) -> PlanResult:
    """Plan with the controller's limits and the tracking margins (module docstring): for the
    model with the margins' inertia (:meth:`TrackingMargins.planning_vehicle`); the result carries
    the model as its vehicle (the controller flies on it; the plan's constraint checks are those of
    the planning vehicle, which turns with more torque).

    ``planner_options`` sets everything else (refinement, penalty, ...); its margins are raised
    to the tracking margins, never dropped.
    """
    controller = controller or ControllerOptions()
    m = margins or TrackingMargins()
    opts = trackable_planner_options(planner_options, m, vehicle, controller)
    plan = Planner(opts).plan(
        scenario,
        m.planning_vehicle(vehicle),
        limits=tracking_limits(vehicle, controller, scenario.limits, m),
        on_progress=on_progress,
    )
    return plan if plan.vehicle is vehicle else dataclasses.replace(plan, vehicle=vehicle)
