"""Closed-loop flights: a plan flown by the dual-loop MPC on an estimator fed by the simulated
sensors, in our simulator or RotorPy, with its metrics and a verdict.

Realistic by default: the ``mocap`` sensors (a lab's motion capture, an IMU, an arm encoder and
rotor telemetry) and the error-state filter; ``sensors="ideal"`` flies on the true state.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from morphquad.control.dual_loop import ControllerOptions, ControllerTrace, DualLoopController
from morphquad.errors import OptionsError
from morphquad.estimation.estimator import EstimatorOptions, StateEstimator, TruthEstimator
from morphquad.flatness.map import flat_state
from morphquad.flight.autopilot import Autopilot, EstimateLog
from morphquad.flight.metrics import FlightMetrics, flight_metrics
from morphquad.model.params import VehicleParams
from morphquad.planning.result import PlanResult
from morphquad.sim.disturbance import UniformDisturbance
from morphquad.sim.log import SimLog
from morphquad.sim.sensors import SensorStream, SensorSuite, sensor_preset
from morphquad.sim.simulator import SimOptions, Simulator, arm_saturation_s

PLANTS = ("morphquad", "rotorpy", "rotorpy-aero")


class FlightStatus(str, Enum):
    """Verdict of a flight."""

    PASSED = "passed"  # every gate passed with positive flown clearance
    MISSED_GATE = "missed_gate"
    DIVERGED = "diverged"  # stopped: the position error exceeded ``divergence_m``
    COLLIDED = "collided"  # a plan through a map: a raw point inside the flown frame, or out of bounds


def _vec3(name: str, raw) -> tuple[float, float, float]:
    """``raw`` as 3 finite floats, or an :class:`OptionsError` naming ``name``."""
    try:
        vec = tuple(float(x) for x in raw)
    except (TypeError, ValueError):
        vec = ()
    if len(vec) != 3 or not all(math.isfinite(x) for x in vec):
        raise OptionsError(f"{name} must be 3 finite numbers, got {raw!r}")
    return vec


@dataclass(frozen=True, kw_only=True)
class FlightOptions:
    """Closed-loop flight options (keyword-only, documented defaults, unknown keywords raise).

    Parameters
    ----------
    controller : ControllerOptions
    sensors : SensorSuite or str
        A preset name (``ideal``, ``mocap``, ``onboard``; default ``mocap``) or a suite.
    estimator : EstimatorOptions
    disturbance_mps2 : float
        Amplitude of the paper's uniform random acceleration disturbance, each axis U[0, a] every
        step (default 0.01; 2.0 has a mean of 1 m/s^2 on every axis, upward included).
    seed : int
        Seed of the flight (>= 0): disturbance, sensor noise and the initial estimation error are
        drawn from independent streams of it (default 0).
    initial_offset_m : tuple of 3 floats
        Initial position deviation from the plan (default (0.05, -0.05, 0.05) m: "minor
        initial deviations").
    initial_disturbance_mps2 : tuple of 3 floats or None
        The estimator's acceleration-disturbance estimate at the start (world frame). None
        (default): the steady push the plan was made for (``plan.flatness``; zero unless the plan
        was made for a measured push). :func:`~morphquad.flight.procedure.fly_scenario` sets it
        to what the hover before the lap measured: on a vehicle the lap continues that hover with
        the same estimator.  ``FlightResult.options`` holds the value used.
    tail_s : float
        Flight past the plan's end, hovering at the end point (default 0.5 s).
    plant : str
        ``"morphquad"`` (our simulator, default), ``"rotorpy"`` or ``"rotorpy-aero"`` (RotorPy with
        its aerodynamics; optional extra).
    divergence_m : float
        The flight is stopped, and judged diverged, when the position error exceeds this
        (default 2 m).
    sim : SimOptions
    """

    controller: ControllerOptions = field(default_factory=ControllerOptions)
    sensors: SensorSuite | str = "mocap"
    estimator: EstimatorOptions = field(default_factory=EstimatorOptions)
    disturbance_mps2: float = 0.01
    seed: int = 0
    initial_offset_m: tuple[float, float, float] = (0.05, -0.05, 0.05)
    initial_disturbance_mps2: tuple[float, float, float] | None = None
    tail_s: float = 0.5
    plant: str = "morphquad"
    divergence_m: float = 2.0
    sim: SimOptions = field(default_factory=SimOptions)

    def __post_init__(self) -> None:
        if isinstance(self.sensors, str):
            object.__setattr__(self, "sensors", sensor_preset(self.sensors))
        if self.plant not in PLANTS:
            raise OptionsError(f"plant must be one of {', '.join(PLANTS)}, got {self.plant!r}")
        for name in ("tail_s", "disturbance_mps2", "divergence_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise OptionsError(f"{name} must be finite and >= 0, got {v!r}")
        if self.divergence_m <= 0:
            raise OptionsError(f"divergence_m must be > 0, got {self.divergence_m}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise OptionsError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "initial_offset_m", _vec3("initial_offset_m", self.initial_offset_m))
        if self.initial_disturbance_mps2 is not None:
            object.__setattr__(
                self, "initial_disturbance_mps2", _vec3("initial_disturbance_mps2", self.initial_disturbance_mps2)
            )

    @property
    def sensor_suite(self) -> SensorSuite:
        """The sensors as a :class:`SensorSuite`."""
        assert isinstance(self.sensors, SensorSuite)
        return self.sensors


@dataclass(frozen=True)
class FlightResult:
    """A flown plan: the simulator log, what the controller did, its estimates, the metrics and the
    verdict; ``map_clearance`` the flown frame's clearance from the map of a plan through one
    (:mod:`morphquad.flight.map_check`), else None."""

    plan: PlanResult
    log: SimLog
    trace: ControllerTrace
    estimates: EstimateLog
    metrics: FlightMetrics
    options: FlightOptions
    plant_vehicle: VehicleParams
    status: FlightStatus
    map_clearance: Any = None

    @property
    def passed(self) -> bool:
        """Every gate passed and no divergence."""
        return self.status is FlightStatus.PASSED


def plant_start(plan: PlanResult, plant: VehicleParams, s0):
    """The plant's initial state: ``s0`` (the plan's first state, from the controller's model)
    with the arm the plant really has.  A rigid plant keeps its own arm; a morphing plant starting
    outside its arm range starts at the nearest end, held there by its own servo angle.  Logs a
    warning when the plan moves the arm outside what the plant can do (the arm commands the
    plant cannot follow are ignored)."""
    if plant is plan.vehicle:
        return s0
    arm = plan.trajectory.sample(np.linspace(0.0, plan.trajectory.duration_s, 201)).arm_length_m
    lo, hi = float(np.min(arm)), float(np.max(arm))
    tol = 1e-3
    if lo < plant.arm_length_min_m - tol or hi > plant.arm_length_max_m + tol:
        logging.getLogger(__name__).warning(
            "the plan moves the arm over %.3f..%.3f m; the simulated vehicle '%s' is %s (arm %.3f..%.3f m): "
            "it flies with its own arm, the arm commands it cannot follow are ignored%s",
            lo,
            hi,
            plant.name,
            "rigid" if plant.is_rigid else "morphing",
            plant.arm_length_min_m,
            plant.arm_length_max_m,
            "" if plant.is_rigid else " (its servo saturates at the ends of the range)",
        )
    if plant.is_rigid or plant.arm is None:
        return dataclasses.replace(s0, arm_length_m=plant.arm_length_max_m, arm_rate_mps=0.0, servo_angle_rad=0.0)
    ell = float(np.clip(s0.arm_length_m, plant.arm_length_min_m, plant.arm_length_max_m))
    if ell == s0.arm_length_m:
        return s0
    servo = float(plant.arm.dynamics.servo_angle_for(ell, 0.0, 0.0))
    return dataclasses.replace(s0, arm_length_m=ell, arm_rate_mps=0.0, servo_angle_rad=servo)


def warn_arm_saturation(log: SimLog, plant: VehicleParams) -> float:
    """Log a warning when the simulated vehicle's servo was held at the end of its arm range
    (:func:`~morphquad.sim.simulator.arm_saturation_s`) and return that time in s."""
    held = arm_saturation_s(log, plant)
    if held > 0:
        logging.getLogger(__name__).warning(
            "the simulated vehicle '%s' held its arm at the end of its range (%.3f..%.3f m) for %.2f s of the "
            "flight: its servo saturated, the arm did not follow the commands beyond it",
            plant.name,
            plant.arm_length_min_m,
            plant.arm_length_max_m,
            held,
        )
    return held


def fly_plan(
    plan: PlanResult,
    options: FlightOptions | None = None,
    plant_vehicle: VehicleParams | None = None,
    on_progress=None,
    duration_s: float | None = None,
) -> FlightResult:
    """Fly ``plan`` with the dual-loop MPC on the estimator, in the nonlinear simulator.

    Parameters
    ----------
    plan : PlanResult
        Its vehicle is the controller's (and the estimator's) model.
    options : FlightOptions, optional
    plant_vehicle : VehicleParams, optional
        The simulated vehicle if it differs from the model (model error).
    on_progress : callable(fraction), optional
    duration_s : float, optional
        Fly this long (default: until the controller's reference has run the lap plus
        ``tail_s``; a flight whose reference slowed takes longer than the lap).

    Returns
    -------
    FlightResult
        Never raises for a failed flight: ``status`` says diverged, collided with the map or
        missed a gate.
    """
    opts = options or FlightOptions()
    model = plan.vehicle
    plant = plant_vehicle or model
    suite = opts.sensor_suite
    seeds = np.random.SeedSequence(opts.seed).spawn(3)
    rng_dist, rng_sens, rng_est = (np.random.default_rng(s) for s in seeds)
    ctrl = DualLoopController(
        model, plan.trajectory, opts.controller, plan.flatness, gate_times_s=[w.time_s for w in plan.waypoints]
    )
    s0 = plant_start(plan, plant, flat_state(model, plan.trajectory.sample([0.0]), plan.flatness).plant_state(0))
    s0 = dataclasses.replace(s0, position_m=s0.position_m + np.asarray(opts.initial_offset_m, dtype=float))
    dt = opts.sim.dt_s
    done_at = plan.lap_time_s + opts.tail_s  # on the reference's clock
    cs = ctrl.settings
    slowest = cs.time_scale_min if cs.time_scaling else 1.0
    duration = done_at / slowest if duration_s is None else duration_s
    steps = int(round(duration / dt))
    if opts.initial_disturbance_mps2 is None:  # resolved here, so the result records what was used
        opts = dataclasses.replace(opts, initial_disturbance_mps2=plan.flatness.external_acceleration_mps2)
    d0 = opts.initial_disturbance_mps2
    if suite.ideal:
        estimator: StateEstimator | TruthEstimator = TruthEstimator(model, opts.estimator, initial_disturbance_mps2=d0)
        stream = None
    else:
        estimator = StateEstimator(model, suite, dt, s0, rng_est, opts.estimator, initial_disturbance_mps2=d0)
        stream = SensorStream(suite, steps, dt, rng_sens)
    autopilot = Autopilot(ctrl, estimator)
    dist = UniformDisturbance(amplitude_mps2=opts.disturbance_mps2) if opts.disturbance_mps2 > 0 else None
    check_t = np.minimum(np.arange(int(round(done_at / dt)) // 10 + 2) * 10 * dt, plan.trajectory.duration_s)
    check_ref = plan.trajectory.position_at(check_t)  # the stop test runs every 10 steps

    def diverged(t: float, pos: np.ndarray) -> bool:
        tau = ctrl.reference_time_s
        ref = check_ref[min(int(round(tau / (10 * dt))), check_ref.shape[0] - 1)]
        d = pos - ref
        return bool(d @ d > opts.divergence_m**2)

    t0 = time.perf_counter()
    if opts.plant == "morphquad":
        sim = Simulator(plant, opts.sim)
    else:
        from morphquad.sim.rotorpy_plant import RotorPySimulator

        sim = RotorPySimulator(plant, aero=opts.plant == "rotorpy-aero", options=opts.sim)

    def finished(t: float) -> bool:  # the reference's clock has run the lap and the tail
        return duration_s is None and ctrl.reference_time_s >= done_at

    progress = None if on_progress is None else (lambda f: on_progress(min(ctrl.reference_time_s / done_at, f, 1.0)))
    log = sim.run(
        autopilot, duration, s0, dist, rng_dist, sensors=stream, on_progress=progress, stop=diverged, finish=finished
    )
    wall = time.perf_counter() - t0
    warn_arm_saturation(log, plant)
    est_log = autopilot.estimate_log()
    metrics = flight_metrics(log, plan, ctrl.trace, wall, est_log)
    flown_map = None
    if plan.map_check is not None:  # a plan through a map: the flown frame against its raw points
        from morphquad.flight.map_check import with_map_clearance

        metrics, flown_map = with_map_clearance(metrics, log, plan, plant)
    if metrics.qp_fallbacks:
        logging.getLogger(__name__).warning(
            "%s: %d QP fallbacks in flight (outer %d, inner %d, arm %d): the controller held its last safe "
            "command there",
            plan.scenario_name,
            metrics.qp_fallbacks,
            ctrl.trace.fallbacks_outer,
            ctrl.trace.fallbacks_inner,
            ctrl.trace.fallbacks_arm,
        )
    if log.aborted:
        status = FlightStatus.DIVERGED
    elif flown_map is not None and flown_map.collides:
        status = FlightStatus.COLLIDED
    elif not metrics.all_gates_passed:
        status = FlightStatus.MISSED_GATE
    else:
        status = FlightStatus.PASSED
    return FlightResult(plan, log, ctrl.trace, est_log, metrics, opts, plant, status, flown_map)
