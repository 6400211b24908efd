"""The flight procedure from a scenario: (optionally) hover at the start to measure the steady
disturbance, plan a trackable lap that accounts for it, fly the lap.

Why the hover: the ``morphing`` vehicle's rotors cannot go below 0.86 m g, so a persistent upward
push (an updraft of 1 m/s^2, a frame 10 % lighter than its model) leaves it almost no downward
authority; a plan made without knowing it descends faster than the vehicle then can.  And a plan
near the rotors' ceiling leaves a frame heavier than its model no thrust to catch up with.  One
second of hover lets the estimator's disturbance observer measure the push; when it exceeds
``min_bias_mps2`` the lap is planned for it (:func:`calibrated`: a downward push as a heavier
frame, the rest as a steady external acceleration, :class:`~morphquad.flatness.map.FlatnessOptions`),
and the controller rejects what remains.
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

from morphquad.constants import GRAVITY_MPS2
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
    push = est.accel_disturbance_mps2[late].mean(axis=0)
    if est.thrust_scale is not None:  # a thrust-scale error at hover is a vertical push
        push[2] += GRAVITY_MPS2 * float(est.thrust_scale[late].mean())
    return push


def calibrated(vehicle: VehicleParams, push_mps2: np.ndarray) -> tuple[VehicleParams, tuple[float, float, float]]:
    """The model and the steady push a hover measurement stands for: a downward push reads as a
    frame heavier than its model (mass or thrust coefficient: the vehicle needs more thrust for
    every acceleration, not only for hover), an upward or sideways one as an external
    acceleration.  Both readings are the more cautious at the rotors' ceiling, where a plan near
    the limit has least to spare.  Returns ``(vehicle, push)``."""
    bx, by, bz = (float(x) for x in push_mps2)
    if bz >= 0.0:
        return vehicle, (bx, by, bz)
    scale = (GRAVITY_MPS2 - bz) / GRAVITY_MPS2
    heavier = dataclasses.replace(
        vehicle,
        mass_kg=vehicle.mass_kg * scale,
        assumptions=tuple(vehicle.assumptions)
        + (f"mass x{scale:.3f} from a hover that needed {-bz:.2f} m/s^2 more thrust than the model",),
    )
    return heavier, (bx, by, 0.0)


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
        Called once, before the first flight: the calibration hover (with ``calibration``) or
        else the lap (the CLI waits there for the flight's kernels, compiling in the background
        on a cold cache: :mod:`morphquad.precompile`).
    """
    opts = options or FlightOptions()
    base = planner_options or PlannerOptions()
    margins = margins or TrackingMargins.for_sensors(opts.sensor_suite)
    bias = None
    replanned = False
    if calibration is not None:
        if before_flight is not None:
            before_flight()
            before_flight = None
        if on_progress is not None:
            on_progress("hover calibration")
        bias = measure_bias(scenario, vehicle, opts, plant_vehicle, calibration)
        push = (float(bias[0]), float(bias[1]), float(bias[2]))
        if float(np.linalg.norm(bias)) >= calibration.min_bias_mps2:
            plant_vehicle = plant_vehicle or vehicle  # the plant stays what it is
            vehicle, push = calibrated(vehicle, bias)
            base = base.updated(external_acceleration_mps2=push)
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


def track_scenario(
    scenario: Scenario,
    vehicle: VehicleParams,
    options: FlightOptions | None = None,
    *,
    fast: bool | None = None,
    rigid: bool = False,
    clearance_margin_m: float | None = None,
    calibrate: bool = True,
    planner_options: PlannerOptions | None = None,
    plant_vehicle: VehicleParams | None = None,
    on_progress=None,
    before_flight: Callable[[], None] | None = None,
) -> ScenarioFlight:
    """What ``morphquad track SCENARIO`` flies, with its defaults: the hover calibration, the
    refined trackable plan (one-shot with ``fast``, and for the paper's controller: the paper's
    setting), the lap (:func:`fly_scenario`).

    The paper's controller predicts a constant reference over its horizon (eq. 6's R_s), so it
    lags a moving plan by tens of centimetres; on the refined plans it misses the single gate of
    the Fig. 2 hops (b) and (c) (``benchmarks/robustness.py``, the ``paper, refined`` rows), on
    the one-shot plans it passes all three.

    Parameters
    ----------
    fast : bool or None
        ``--fast``: the one-shot plan (None: the command's default, refined for the improved
        controller and one-shot for the paper's).
    rigid : bool
        ``--rigid`` (arm fixed at its maximum).
    clearance_margin_m : float or None
        ``--clearance-margin``: the clearance kept at every hole instead of the sensors' default.
    calibrate : bool
        ``--calibrate`` (default): hover first and plan with the steady push it measures.
    planner_options : PlannerOptions, optional
        The planner's other settings (a sweep's ``planner.*`` keys); ``fast`` and ``rigid`` are
        applied on top.
    on_progress, before_flight : callable, optional
        As in :func:`fly_scenario`.
    """
    base = planner_options or PlannerOptions()
    opts = options or FlightOptions()
    if fast is None:
        fast = opts.controller.kind == "paper"
    popts = base.updated(two_stage=base.two_stage and not fast, rigid=base.rigid or rigid)
    margins = None
    if clearance_margin_m is not None:
        margins = TrackingMargins(clearance_m=clearance_margin_m)
        popts = popts.updated(clearance_margin_m=clearance_margin_m)
    return fly_scenario(
        scenario,
        vehicle,
        opts,
        planner_options=popts,
        margins=margins,
        plant_vehicle=plant_vehicle,
        calibration=CalibrationOptions() if calibrate else None,
        on_progress=on_progress,
        before_flight=before_flight,
    )
