"""A real-time flight across processes: the companion here, the simulated vehicle in another process.

:func:`fly_realtime` starts the vehicle (:func:`~morphquad.link.endpoint.serve_vehicle`, our plant
and sensors behind the MAVLink link) in a child process when ``sim_vehicle`` is set, runs the
:class:`~morphquad.flight.companion.Companion` in this one against the wall clock, and puts the
two sides together: the true flight from the vehicle (from the companion's lap start), the
controller's trace and estimates from the companion, the same metrics and verdict as an
in-process flight (:func:`~morphquad.flight.run.fly_plan`) plus the real-time report.
Against a real vehicle (``sim_vehicle=False``) there is no true flight: ``flight`` is None and
only the report and the estimates are known.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from morphquad.flight.autopilot import EstimateLog, estimate_log
from morphquad.flight.companion import Companion
from morphquad.flight.metrics import flight_metrics
from morphquad.flight.realtime import CompanionResult, LinkError, RealtimeOptions, RealtimeReport, initial_state_for
from morphquad.flight.run import FlightOptions, FlightResult, FlightStatus, warn_arm_saturation
from morphquad.link.address import LinkAddress
from morphquad.link.endpoint import EndpointOptions, EndpointReport
from morphquad.model.params import VehicleParams
from morphquad.planning.result import PlanResult
from morphquad.sim.log import SimLog

GO_TIMEOUT_S = 600.0
"""The simulated vehicle waits this long for the companion to be ready, then serves anyway."""


@dataclass(frozen=True)
class RealtimeFlight:
    """A real-time flight: ``report`` always; ``flight`` (a :class:`FlightResult`) and ``vehicle``
    (the endpoint's report) with the simulated vehicle."""

    report: RealtimeReport
    flight: FlightResult | None
    vehicle: EndpointReport | None
    estimates: EstimateLog

    @property
    def passed(self) -> bool:
        """The lap completed and (with the simulated vehicle) every gate was passed."""
        return self.report.status == "completed" and (self.flight is None or self.flight.passed)


def _vehicle_main(plan, fopts, plant, address, endpoint, queue, stop, rt_priority=None, go=None) -> None:
    """The vehicle process: when ready, wait for ``go`` (the companion ready too: the vehicle's
    clock and timeout start then), then serve until the lap is over, ``stop`` is set, or the timeout."""
    from morphquad.link.endpoint import serve_vehicle

    try:
        vehicle = _vehicle(plan, fopts, plant, endpoint.timeout_s + 5.0)
        vehicle.warm_up()
        from morphquad.flight.realtime import use_realtime_scheduler

        queue.put(("ready", use_realtime_scheduler(rt_priority)[0]))
        if go is not None:
            go.wait(timeout=GO_TIMEOUT_S)
        queue.put(("ok", serve_vehicle(vehicle, address, endpoint, should_stop=stop.is_set)))
    except Exception as exc:  # reported to the parent, which raises it as a LinkError
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def _slice_log(log: SimLog, k0: int, n: int) -> SimLog:
    """``log`` from step ``k0`` for ``n`` steps, its time restarting at 0."""
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(log):
        v = getattr(log, f.name)
        kw[f.name] = v[k0 : k0 + n] if isinstance(v, np.ndarray) else v
    kw["time_s"] = kw["time_s"] - kw["time_s"][0]
    return SimLog(**kw)


def fly_realtime(
    plan: PlanResult,
    address: LinkAddress,
    options: FlightOptions | None = None,
    *,
    realtime: RealtimeOptions | None = None,
    sim_vehicle: bool = True,
    endpoint: EndpointOptions | None = None,
    plant_vehicle: VehicleParams | None = None,
    lockstep: bool = False,
    scenario=None,
) -> RealtimeFlight:
    """Fly ``plan`` in real time over the link (module docstring).

    ``lockstep=True`` runs the same companion and the same simulated vehicle, with the same
    packets and faults, in this process on simulated time (:class:`~morphquad.link.lockstep.LockstepLink`):
    repeatable, and independent of the machine's load (its tick timings are not real-time figures).

    ``scenario`` (the plan's): gate updates on the link are replanned (:mod:`morphquad.flight.replan`),
    in a planner process of their own (started and warmed up first when the simulated vehicle has
    gate moves scheduled, or against a real vehicle), at once in lock-step.

    Raises
    ------
    LinkError
        No vehicle answered, it refused OFFBOARD / ARM, or the simulated vehicle failed to start.
    """
    fopts = options or FlightOptions()
    if fopts.initial_disturbance_mps2 is None:
        fopts = dataclasses.replace(fopts, initial_disturbance_mps2=plan.flatness.external_acceleration_mps2)
    rt = realtime or RealtimeOptions()
    lap_s = rt.lap_s if rt.lap_s is not None else plan.lap_time_s + fopts.tail_s
    if lockstep:
        return _fly_lockstep(plan, address, fopts, rt, endpoint or EndpointOptions(), plant_vehicle, lap_s, scenario)
    replanner = None
    announced = endpoint is not None and bool(endpoint.gate_updates)
    if scenario is not None and (not sim_vehicle or announced or scenario.gate_moves):
        from morphquad.flight.replan import Replanner, warm_up_request

        prio = None if rt.rt_priority is None else max(rt.rt_priority - 10, 1)  # below the loops
        replanner = Replanner(plan.vehicle, fopts.controller, 1.0 / fopts.controller.inner_rate_hz, prio)
        replanner.start(warm_up=warm_up_request(plan, scenario))
    companion = Companion(plan, address, fopts, rt, scenario=scenario, replanner=replanner)
    proc = queue = stop = None
    if sim_vehicle:
        ep = endpoint or EndpointOptions()
        # the vehicle serves until the companion is done (``stop``); replans may lengthen the lap
        ep = dataclasses.replace(ep, timeout_s=min(ep.timeout_s, rt.connect_timeout_s + rt.warmup_s + 2 * lap_s + 15.0))
        ctx = mp.get_context("spawn")
        queue, stop, go = ctx.Queue(), ctx.Event(), ctx.Event()
        proc = ctx.Process(
            target=_vehicle_main,
            args=(plan, fopts, plant_vehicle or plan.vehicle, address, ep, queue, stop, rt.rt_priority, go),
            daemon=True,
        )
        proc.start()
        companion.warm_up()  # both sides load (or compile) their kernels at once ...
        _wait_ready(proc, queue)
        go.set()  # ... and the vehicle serves when both are ready
    wall = time.perf_counter()
    try:
        result: CompanionResult = companion.run(rt.lap_s)
    except BaseException:
        if proc is not None:
            stop.set()  # type: ignore[union-attr]
            proc.join(timeout=5.0)
            if proc.is_alive():
                proc.terminate()
        raise
    finally:
        if replanner is not None:
            replanner.close()
    wall = time.perf_counter() - wall
    if stop is not None:
        stop.set()
    vehicle = _collect(proc, queue) if proc is not None else None
    return _combine(plan, fopts, plant_vehicle, result, vehicle, wall)


def _vehicle(plan, fopts, plant, duration_s: float):
    from morphquad.link.vehicle import SimVehicle, SimVehicleOptions

    opts = SimVehicleOptions(sensors=fopts.sensor_suite, disturbance_mps2=fopts.disturbance_mps2, duration_s=duration_s)
    return SimVehicle(plant, initial_state_for(plan, fopts, plant), opts, seed=fopts.seed)


def _fly_lockstep(plan, address, fopts, rt, endpoint, plant_vehicle, lap_s, scenario) -> RealtimeFlight:
    from morphquad.flight.replan import SyncReplanner
    from morphquad.link.lockstep import LockstepLink

    vehicle = _vehicle(
        plan, fopts, plant_vehicle or plan.vehicle, rt.connect_timeout_s + rt.warmup_s + 2 * lap_s + 10.0
    )
    link = LockstepLink(vehicle, endpoint)
    wall = time.perf_counter()
    replanner = SyncReplanner(plan.vehicle, fopts.controller, 1.0 / fopts.controller.inner_rate_hz)
    if scenario is not None and (endpoint.gate_updates or scenario.gate_moves):
        from morphquad.flight.replan import warm_up_request

        replanner.start(warm_up=warm_up_request(plan, scenario))  # compile before, not inside, the lap
    result = Companion(plan, address, fopts, rt, link=link, scenario=scenario, replanner=replanner).run(rt.lap_s)
    return _combine(plan, fopts, plant_vehicle, result, link.report(), time.perf_counter() - wall)


def _wait_ready(proc, queue, timeout_s: float = 180.0) -> None:
    """Wait for the vehicle process to have started (imports and compiled kernels: seconds)."""
    try:
        kind, payload = queue.get(timeout=timeout_s)
    except Exception:
        kind, payload = "error", f"the simulated vehicle did not start within {timeout_s:g} s"
    if kind != "ready":
        proc.terminate()
        raise LinkError(f"simulated vehicle: {payload}")


def _collect(proc, queue) -> EndpointReport | None:
    try:
        kind, payload = queue.get(timeout=30.0)
    except Exception:
        kind, payload = "error", "the simulated vehicle did not report within 30 s"
    proc.join(timeout=5.0)
    if proc.is_alive():
        proc.terminate()
        proc.join(timeout=5.0)
    if kind != "ok":
        raise LinkError(f"simulated vehicle: {payload}")
    return payload


def _combine(plan, fopts, plant_vehicle, result: CompanionResult, vehicle: EndpointReport | None, wall: float):
    rep = result.report
    est = result.estimator
    elog = estimate_log(result.estimates, est, result.filter_lap_start_s)  # filter clock -> lap time
    if vehicle is None or rep.lap_start_s is None or vehicle.lap_start_s is None:
        return RealtimeFlight(rep, None, vehicle, elog)
    full = vehicle.log
    dt = float(full.time_s[1] - full.time_s[0]) if full.time_s.size > 1 else 1e-3
    k0 = max(int(round((rep.lap_start_s - vehicle.lap_start_s) / dt)), 0)
    n = int(round(rep.flown_s / dt)) + 1
    log = _slice_log(full, k0, max(min(n, full.time_s.size - k0), 2))
    plan = result.plan  # with any replans spliced in: the gates where they were when flown
    warn_arm_saturation(log, plant_vehicle or plan.vehicle)
    metrics = flight_metrics(log, plan, result.controller.trace, wall, elog)
    if rep.status != "completed" or log.aborted:
        status = FlightStatus.DIVERGED
    elif not metrics.all_gates_passed:
        status = FlightStatus.MISSED_GATE
    else:
        status = FlightStatus.PASSED
    flight = FlightResult(
        plan, log, result.controller.trace, elog, metrics, fopts, plant_vehicle or plan.vehicle, status
    )
    rep = dataclasses.replace(rep, lap_flown_s=metrics.lap_flown_s)  # one lap, measured as track measures it
    return RealtimeFlight(rep, flight, vehicle, elog)
