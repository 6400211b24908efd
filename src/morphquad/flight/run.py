"""Closed-loop flights: a plan flown by the dual-loop MPC in a simulator, with its metrics."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from morphquad.control.dual_loop import ControllerOptions, ControllerTrace, DualLoopController
from morphquad.flatness.map import flat_state
from morphquad.model.params import VehicleParams
from morphquad.planning.result import PlanResult
from morphquad.flight.metrics import FlightMetrics, flight_metrics
from morphquad.sim.disturbance import UniformDisturbance
from morphquad.sim.log import SimLog
from morphquad.sim.simulator import SimOptions, Simulator

PLANTS = ("morphquad", "rotorpy", "rotorpy-aero")

@dataclass(frozen=True, kw_only=True)
class FlightOptions:
    """Closed-loop flight options.

    Parameters
    ----------
    controller : ControllerOptions
    disturbance_mps2 : float
        Amplitude of the paper's uniform random acceleration disturbance (default 0.01).
    seed : int
        Seed of the disturbance generator (default 0).
    initial_offset_m : tuple of 3 floats
        Initial position deviation from the plan (default (0.05, -0.05, 0.05) m: "minor
        initial deviations").
    tail_s : float
        Flight past the plan's end, hovering at the end point (default 0.5 s).
    plant : str
        ``"morphquad"`` (our simulator, default), ``"rotorpy"`` or ``"rotorpy-aero"`` (RotorPy with
        its aerodynamics; optional extra).
    sim : SimOptions
    """

    controller: ControllerOptions = field(default_factory=ControllerOptions)
    disturbance_mps2: float = 0.01
    seed: int = 0
    initial_offset_m: tuple[float, float, float] = (0.05, -0.05, 0.05)
    tail_s: float = 0.5
    plant: str = "morphquad"
    sim: SimOptions = field(default_factory=SimOptions)

    def __post_init__(self) -> None:
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be one of {PLANTS}, got {self.plant!r}")
        if not (self.tail_s >= 0 and self.disturbance_mps2 >= 0):
            raise ValueError(f"tail_s and disturbance_mps2 must be >= 0, got {self.tail_s}, {self.disturbance_mps2}")


@dataclass(frozen=True)
class FlightResult:
    """A flown plan: the simulator log, what the controller did, and the metrics."""

    plan: PlanResult
    log: SimLog
    trace: ControllerTrace
    metrics: FlightMetrics
    options: FlightOptions


def fly_plan(plan: PlanResult, options: FlightOptions | None = None, plant_vehicle: VehicleParams | None = None,
             on_progress=None, duration_s: float | None = None) -> FlightResult:
    """Fly ``plan`` with the dual-loop MPC in the nonlinear simulator.

    Parameters
    ----------
    duration_s : float, optional
        Stop earlier (default: the lap time plus ``tail_s``).
    plant_vehicle : VehicleParams, optional
        The simulated vehicle if it differs from the controller's model (parameter error).
    """
    opts = options or FlightOptions()
    model = plan.vehicle
    plant = plant_vehicle or model
    ctrl = DualLoopController(model, plan.trajectory, opts.controller)
    s0 = flat_state(model, plan.trajectory.sample([0.0])).plant_state(0)
    s0 = dataclasses.replace(s0, position_m=s0.position_m + np.asarray(opts.initial_offset_m, dtype=float))
    dist = UniformDisturbance(amplitude_mps2=opts.disturbance_mps2) if opts.disturbance_mps2 > 0 else None
    t0 = time.perf_counter()
    if opts.plant == "morphquad":
        sim = Simulator(plant, opts.sim)
    else:
        from morphquad.sim.rotorpy_plant import RotorPySimulator

        sim = RotorPySimulator(plant, aero=opts.plant == "rotorpy-aero", options=opts.sim)
    duration = plan.lap_time_s + opts.tail_s if duration_s is None else duration_s
    log = sim.run(ctrl, duration, s0, dist, np.random.default_rng(opts.seed), on_progress=on_progress)
    wall = time.perf_counter() - t0
    return FlightResult(plan, log, ctrl.trace, flight_metrics(log, plan, ctrl.trace, wall), opts)
