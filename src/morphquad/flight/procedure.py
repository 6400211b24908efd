"""The flight procedure from a scenario: (optionally) hover at the start to measure the steady
disturbance, plan a trackable lap that accounts for it, fly the lap.

Why the hover: the ``morphing`` vehicle's rotors cannot go below 0.86 m g, so a persistent upward
push (an updraft of 1 m/s^2, a frame 10 % lighter than its model) leaves it almost no downward
authority; a plan made without knowing it descends faster than the vehicle then can.  One second
of hover lets the estimator's disturbance observer measure the push; when it exceeds
``min_bias_mps2`` the lap is planned with it as a steady external acceleration
(:class:`~morphquad.flatness.map.FlatnessOptions`), and the controller rejects what remains.
The lap continues the hover, so its estimator starts from the measured push
(``FlightOptions.initial_disturbance_mps2``) instead of learning it again while the lap begins:
starting from zero, the controller first asks for no tilt against a 1 m/s^2 sideways push, and
at the rotor floor the torque left cannot make up the lag.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from morphquad.errors import OptionsError
from morphquad.flight.run import FlightOptions, FlightResult, fly_plan
from morphquad.flight.trackable import TrackingMargins, plan_for_tracking
from morphquad.model.params import VehicleParams
from morphquad.planning.options import PlannerOptions
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.result import PlanResult, PlanStatus
from morphquad.scenarios.schema import Limits, Scenario


@dataclass(frozen=True, kw_only=True)
class CalibrationOptions:
    """The hover before the lap (documented defaults).

    Parameters
    ----------
    hover_s : float
        Hover time at the start (default 1.5 s; the estimate is averaged over its second half).
    min_bias_mps2 : float
        A measured steady acceleration below this is ignored (default 0.15 m/s^2; the paper's
        disturbance has a mean of 0.005 m/s^2 per axis).
    """

    hover_s: float = 1.5
    min_bias_mps2: float = 0.15

    def __post_init__(self) -> None:
        if not (math.isfinite(self.hover_s) and 0.2 <= self.hover_s <= 30):
            raise OptionsError(f"calibration hover_s must be in [0.2, 30] s, got {self.hover_s}")
        if not (math.isfinite(self.min_bias_mps2) and self.min_bias_mps2 >= 0):
            raise OptionsError(f"calibration min_bias_mps2 must be >= 0, got {self.min_bias_mps2}")


@dataclass(frozen=True)
class ScenarioFlight:
    """A planned and flown scenario.

    Attributes
    ----------
    plan : PlanResult                 the lap that was flown
    flight : FlightResult
    measured_bias_mps2 : (3,) or None the steady acceleration the hover measured (None: no hover)
    replanned : bool                  the lap was planned with the measured bias
    """

    plan: PlanResult
    flight: FlightResult
    measured_bias_mps2: np.ndarray | None
    replanned: bool


def hover_plan(scenario: Scenario, vehicle: VehicleParams, duration_s: float) -> PlanResult:
    """A plan that holds the scenario's start (position, arm) for ``duration_s``."""
    arm = scenario.start.arm_length_m or vehicle.arm_length_max_m
    c = np.zeros((1, 8, 4))
    c[0, 0, :3] = scenario.start.position_m
    c[0, 0, 3] = arm
    traj = PolyTrajectory(c, np.array([duration_s]))
    return PlanResult(
        scenario_name=f"{scenario.name}:hover",
        vehicle=vehicle,
        mode="hover",
        trajectory=traj,
        lap_time_s=duration_s,
        path_length_m=0.0,
        arm_length_min_m=arm,
        arm_length_max_m=arm,
        waypoints=(),
        checks=(),
        status=PlanStatus.FEASIBLE,
        iterations=0,
        evaluations=0,
        wall_time_s=0.0,
        limits=Limits(),
    )


def measure_bias(
    scenario: Scenario,
    vehicle: VehicleParams,
    options: FlightOptions,
    plant_vehicle: VehicleParams | None = None,
    calibration: CalibrationOptions | None = None,
) -> np.ndarray:
    """Hover at the start and return the mean acceleration disturbance the estimator measured
    over the second half (world frame, m/s^2)."""
    cal = calibration or CalibrationOptions()
    hover = hover_plan(scenario, vehicle, cal.hover_s)
    opts = dataclasses.replace(options, seed=options.seed + 1_000_003, initial_offset_m=(0.0, 0.0, 0.0), tail_s=0.0)
    res = fly_plan(hover, opts, plant_vehicle=plant_vehicle)
    est = res.estimates
    late = est.time_s >= 0.5 * cal.hover_s
    if not np.any(late):
        return np.zeros(3)
    return est.accel_disturbance_mps2[late].mean(axis=0)


def fly_scenario(
    scenario: Scenario,
    vehicle: VehicleParams,
    options: FlightOptions | None = None,
    *,
    planner_options: PlannerOptions | None = None,
    margins: TrackingMargins | None = None,
    plant_vehicle: VehicleParams | None = None,
    calibration: CalibrationOptions | None = None,
    on_progress=None,
    before_flight: Callable[[], None] | None = None,
) -> ScenarioFlight:
    """Plan a trackable lap of ``scenario`` and fly it (module docstring).

    Parameters
    ----------
    calibration : CalibrationOptions or None
        None (default): no hover, the lap is planned for the model as it is.
    on_progress : callable(message, fraction=None), optional
        Called at each stage (calibration, planner stages, the flight with its fraction flown).
    before_flight : callable(), optional
        Called between the plan and the flight (the CLI waits there for the flight's kernels,
        compiling in the background on a cold cache: :mod:`morphquad.precompile`).
    """
    opts = options or FlightOptions()
    base = planner_options or PlannerOptions()
    margins = margins or TrackingMargins.for_sensors(opts.sensor_suite)
    bias = None
    replanned = False
    if calibration is not None:
        if on_progress is not None:
            on_progress("hover calibration")
        bias = measure_bias(scenario, vehicle, opts, plant_vehicle, calibration)
        push = (float(bias[0]), float(bias[1]), float(bias[2]))
        if float(np.linalg.norm(bias)) >= calibration.min_bias_mps2:
            base = dataclasses.replace(base, external_acceleration_mps2=push)
            replanned = True
        # the lap continues the hover: the estimator starts from what the hover measured
        opts = dataclasses.replace(opts, initial_disturbance_mps2=push)
    plan = plan_for_tracking(
        scenario,
        vehicle,
        opts.controller,
        base,
        margins=margins,
        on_progress=(lambda m: on_progress(m)) if on_progress is not None else None,
    )
    fly_progress = None
    if before_flight is not None:
        before_flight()
    if on_progress is not None:
        on_progress(f"flying {scenario.name} ({plan.lap_time_s:.1f} s lap)")

        def fly_progress(fraction: float) -> None:
            on_progress(f"flying {scenario.name} ({plan.lap_time_s:.1f} s lap)", fraction)

    flight = fly_plan(plan, opts, plant_vehicle=plant_vehicle, on_progress=fly_progress)
    return ScenarioFlight(plan, flight, bias, replanned)
