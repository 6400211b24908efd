"""Plans a controller can track: the scenario's limits tightened to what the controller honours,
with margins left to the feedback."""

from __future__ import annotations

import dataclasses
import math

from morphquad.control.dual_loop import ControllerOptions
from morphquad.model.params import VehicleParams
from morphquad.planning.planner import Planner
from morphquad.planning.options import PlannerOptions
from morphquad.planning.result import PlanResult
from morphquad.scenarios.schema import Limits, Scenario

TRACKING_ROTOR_MARGIN = 0.05
"""Fraction of the rotor-thrust range a trackable plan leaves to the feedback (default 5 %)."""


def tracking_limits(vehicle: VehicleParams, controller: ControllerOptions, scenario_limits: Limits | None = None) -> Limits:
    """The scenario's limits tightened to what the controller honours: tilt <= its bound
    (pi/5), total thrust <= its bound (2 m g)."""
    base = scenario_limits or Limits()
    tilt = math.degrees(controller.tilt_max_rad)
    thrust = controller.thrust_max_factor * vehicle.weight_n
    return dataclasses.replace(
        base, max_tilt_deg=min(tilt, base.max_tilt_deg or tilt),
        max_total_thrust_n=min(thrust, base.max_total_thrust_n or thrust))


def plan_for_tracking(scenario: Scenario, vehicle: VehicleParams, controller: ControllerOptions | None = None,
                      planner_options: PlannerOptions | None = None, on_progress=None) -> PlanResult:
    """Plan with the controller's limits and a rotor margin for the feedback."""
    controller = controller or ControllerOptions()
    opts = planner_options or PlannerOptions(constraint_margin=TRACKING_ROTOR_MARGIN)
    return Planner(opts).plan(scenario, vehicle, limits=tracking_limits(vehicle, controller, scenario.limits),
                              on_progress=on_progress)
