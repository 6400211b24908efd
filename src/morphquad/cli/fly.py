"""``morphquad fly``: fly a plan in real time over a MAVLink link (PX4's offboard protocol), against
the simulated vehicle in another process (``--sim-vehicle``) or a real autopilot.  The link string
and every flag are validated before anything heavy loads."""

from __future__ import annotations

import math
from enum import Enum
from pathlib import Path
from typing import Any

import typer

from morphquad.cli.common import (
    EXIT_FAILED,
    Controller,
    Progress,
    Sensors,
    check,
    console,
    fail,
    first_run_notice,
    handle_errors,
    mark_warm,
    print_json,
)
from morphquad.cli.flags import FLIGHT_FILES, PLAN_FILES, check_flight_flags, controller_options
from morphquad.cli.tables import print_flight
from morphquad.cli.track import warn_tilt


class Setpoint(str, Enum):
    """``--setpoint`` choices (:data:`morphquad.flight.realtime.SETPOINTS`)."""

    attitude = "attitude"
    actuator = "actuator"


def _faults(drop: float, reorder: float, delay: float, jitter: float, silent: float | None, pose_silent: float | None):
    from morphquad.link.transport import LinkFaults

    return LinkFaults(
        drop_fraction=drop,
        reorder_fraction=reorder,
        delay_s=delay,
        jitter_s=jitter,
        silent_after_s=silent,
        pose_silent_after_s=pose_silent,
    )


def parse_move(text: str) -> Any:
    """``K:DX,DY,DZ[@T]`` -> a :class:`~morphquad.scenarios.schema.GateMove` (0-based gate,
    displacement m, announcement lap time s or None); exit 2 naming it."""
    from morphquad.scenarios.file import MAX_GATE_MOVE_M
    from morphquad.scenarios.schema import GateMove

    bad = f"--move-gate {text!r}: expected K:DX,DY,DZ[@T] (gate number from 1, metres, lap time s)"
    try:
        gate, rest = text.split(":", 1)
        disp, _, when = rest.partition("@")
        d = tuple(float(x) for x in disp.split(","))
        k = int(gate)
        t = float(when) if when else None
    except ValueError:
        d, k, t = (), 0, None
    check(len(d) == 3 and k >= 1 and all(math.isfinite(x) for x in d), bad)
    check(t is None or (math.isfinite(t) and t >= 0), bad)
    check(math.hypot(*d) <= MAX_GATE_MOVE_M, f"--move-gate {text!r}: a move of more than 2 m is a different course")
    return GateMove(k - 1, d, t)  # type: ignore[arg-type]


def gate_schedule(plan: Any, scenario: Any, moves: list) -> tuple:
    """The endpoint's gate updates: ``(announce lap time, GateUpdate)`` per move (exit 2 for a gate
    the scenario does not have)."""
    from morphquad.flight.replan import gate_updates

    n = len(scenario.waypoints)
    for m in moves:
        check(m.gate_index < n, f"--move-gate: gate {m.gate_index + 1} does not exist (the scenario has {n})")
    return gate_updates(plan, scenario, moves)


def realtime_summary(rf: Any) -> dict:
    """The real-time report as plain JSON values."""
    import dataclasses

    rep = rf.report
    out = dataclasses.asdict(rep)
    out["loops"] = {x.name: {**dataclasses.asdict(x), "p99_fraction_of_period": x.p99_fraction} for x in rep.loops}
    out["events"] = [{"wall_s": t, "text": text} for t, text in rep.events]
    out["replan_latency_p95_s"] = rep.replan_latency_p95_s
    if rf.vehicle is not None:
        v = rf.vehicle
        out["vehicle"] = {
            "lap_start_s": v.lap_start_s,
            "failsafe_s": v.failsafe_s,
            "events": [{"time_s": t, "text": text} for t, text in v.events],
            "packets_sent": v.submitted,
            "dropped": v.dropped,
            "reordered": v.reordered,
            "silenced": v.silenced,
            "late_steps": v.late_steps,
            "setpoints_received": v.setpoints,
        }
    return out


def print_realtime(rf: Any) -> None:
    """Tables of the real-time report: step times per loop against their periods, and the link."""
    from rich.table import Table

    rep = rf.report
    t = Table(title=f"real time: {rep.status.upper()}" + (f" ({rep.reason})" if rep.reason else ""))
    t.add_column("loop")
    t.add_column("period (ms)", justify="right")
    t.add_column("steps", justify="right")
    t.add_column("p50 / p99 / max (ms)", justify="right")
    t.add_column("p99 / period", justify="right")
    for x in rep.loops:
        t.add_row(
            x.name,
            f"{x.period_us / 1e3:.1f}",
            str(x.steps),
            f"{x.p50_us / 1e3:.2f} / {x.p99_us / 1e3:.2f} / {x.max_us / 1e3:.2f}",
            f"{100 * x.p99_fraction:.0f} %",
        )
    j = rep.jitter_us
    p = rep.packets
    with console() as c:
        c.print(t)
        c.print(
            f"flown {rep.flown_s:.2f} s (lap {rep.lap_flown_s:.2f} s); deadline misses {rep.deadline_misses} "
            f"(skipped ticks {rep.skipped_ticks}); tick start jitter p50 {j['p50'] / 1e3:.2f} ms, "
            f"p99 {j['p99'] / 1e3:.2f} ms; "
            f"IMU samples {p.get('ImuSample', 0)} (filled {p['imu_filled']}, out of order {p['imu_discarded']}), "
            f"poses {p.get('PoseMeasurement', 0)}, bad packets {p['bad']}"
        )
        for wall, text in rep.events:
            c.print(f"  {wall:7.3f} s  {text}")


@handle_errors
def fly(
    target: str = typer.Argument(
        ...,
        metavar="PLAN_DIR|SCENARIO",
        help="a folder or plan.npz written by 'plan --out', or a scenario to plan first",
    ),
    link: str = typer.Option(
        "udp:127.0.0.1:14540",
        "--link",
        help="udp:HOST:PORT (listen there, as PX4 SITL's offboard port 14540) or udpout:HOST:PORT (send there)",
    ),
    sim_vehicle: bool = typer.Option(
        False,
        "--sim-vehicle",
        help="start the simulated vehicle (our plant and sensors) on the link, in its own process",
    ),
    lockstep: bool = typer.Option(
        False, "--lockstep", help="with --sim-vehicle: the same messages on simulated time, in one process (repeatable)"
    ),
    vehicle: str = typer.Option(None, "--vehicle", help="the controller's vehicle: preset name or vehicle file"),
    plant_vehicle: str = typer.Option(
        None, "--plant-vehicle", help="--sim-vehicle: the simulated vehicle if it differs from the controller's"
    ),
    sensors: Sensors = typer.Option(Sensors.mocap, "--sensors", help="the estimator's sensor model: mocap or onboard"),
    controller: Controller = typer.Option(Controller.improved, "--controller", help="improved or paper"),
    max_tilt: float = typer.Option(
        None, "--max-tilt", help="the controller's tilt bound, deg (default: the vehicle's capability)"
    ),
    seed: int = typer.Option(0, "--seed", help="flight seed (sensor noise, disturbance, link faults), >= 0"),
    disturbance: float = typer.Option(
        0.01, "--disturbance", help="simulated vehicle: uniform disturbance U[0, X], m/s^2"
    ),
    drop: float = typer.Option(0.0, "--drop", help="simulated vehicle: lose this fraction of packets each way (0..1)"),
    reorder: float = typer.Option(0.0, "--reorder", help="simulated vehicle: fraction of its packets sent late"),
    delay: float = typer.Option(0.0, "--delay", help="simulated vehicle: delay of everything it sends, s"),
    jitter: float = typer.Option(0.0, "--jitter", help="simulated vehicle: plus a uniform random delay up to this, s"),
    silent_after: float = typer.Option(
        None, "--silent-after", help="simulated vehicle: stop sending at this lap time, s"
    ),
    pose_silent_after: float = typer.Option(
        None, "--pose-silent-after", help="simulated vehicle: stop sending pose at this lap time, s"
    ),
    rt_priority: int = typer.Option(
        50,
        "--rt-priority",
        help="run the loops under SCHED_FIFO at this priority, as flight stacks do (1-99, 0: the normal "
        "scheduler; without root or CAP_SYS_NICE the flight runs normally and says so)",
    ),
    setpoint: Setpoint = typer.Option(
        Setpoint.actuator,
        "--setpoint",
        help="attitude: SET_ATTITUDE_TARGET + the arm servo by MAV_CMD_DO_SET_ACTUATOR (PX4 >= 1.14); "
        "actuator: SET_ACTUATOR_CONTROL_TARGET rotor speeds + servo (PX4 < 1.14)",
    ),
    move_gate: list[str] = typer.Option(
        [],
        "--move-gate",
        help="simulated vehicle: announce that gate K moved by DX,DY,DZ m, as K:DX,DY,DZ[@T] (T: lap time of the "
        "announcement, default 1 s before the plan reaches the gate); repeatable; SCENARIO only",
    ),
    out: Path = typer.Option(None, "--out", help="write flight.json, flight.csv, realtime.json and figures here"),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Fly a plan in real time over MAVLink: estimator and MPC here, the vehicle on the link. Exit 0
    lap completed (and, with --sim-vehicle, every gate passed), 3 failsafe / gate missed / no vehicle, 2 bad input."""
    from morphquad.link.address import parse_link
    from morphquad.outputs import OutputDir

    address = parse_link(link)
    check_flight_flags(seed, disturbance)
    check(sensors.value != "ideal", "--sensors ideal has no measurements to send over a link: use mocap or onboard")
    check(not lockstep or sim_vehicle, "--lockstep needs --sim-vehicle")
    check(0 <= rt_priority <= 99, f"--rt-priority must be in 0..99, got {rt_priority}")
    faulty = (
        (drop, reorder, delay, jitter) != (0.0, 0.0, 0.0, 0.0)
        or silent_after is not None
        or pose_silent_after is not None
    )
    check(sim_vehicle or not faulty, "--drop/--reorder/--delay/--jitter/--silent-after are injected by --sim-vehicle")
    check(sim_vehicle or not move_gate, "--move-gate is announced by --sim-vehicle")
    check(sim_vehicle or plant_vehicle is None, "--plant-vehicle is the simulated vehicle: it needs --sim-vehicle")
    moves = [parse_move(text) for text in move_gate]
    faults = _faults(drop, reorder, delay, jitter, silent_after, pose_silent_after)
    copts = controller_options(controller.value, max_tilt)
    p = Path(target)
    planned_here = not (p.is_dir() or p.suffix == ".npz")
    out_dir = None
    if out is not None:
        files = (*FLIGHT_FILES, "realtime.json") if not planned_here else (*PLAN_FILES, *FLIGHT_FILES, "realtime.json")
        out_dir = OutputDir(out, expected=files)
    scenario = None
    if planned_here:
        from morphquad.scenarios import load_scenario

        scenario = load_scenario(target, vehicle=vehicle)
    from morphquad.flight.run import FlightOptions
    from morphquad.model.vehicle_file import load_vehicle

    plant_v = load_vehicle(plant_vehicle) if plant_vehicle else None
    fopts = FlightOptions(controller=copts, sensors=sensors.value, seed=seed, disturbance_mps2=disturbance)
    with Progress(enabled=not json_out) as progress:
        first_run_notice(progress)
        if scenario is not None:
            from morphquad.flight.trackable import plan_for_tracking

            plan = plan_for_tracking(scenario, load_vehicle(scenario.vehicle), copts, on_progress=progress)
        else:
            check(not moves, "--move-gate needs a SCENARIO (the gates' geometry), not a stored plan")
            from morphquad.report.plan_report import load_plan

            plan = load_plan(p, load_vehicle(vehicle) if vehicle else None)
            warn_tilt(plan, copts)
        from morphquad.flight.realtime_run import fly_realtime
        from morphquad.link.endpoint import EndpointOptions

        progress(f"flying {plan.scenario_name} over {address} ({plan.lap_time_s:.1f} s lap)")
        both = EndpointOptions(
            downlink=faults,
            uplink=faults.__class__(drop_fraction=drop),
            seed=seed,
            gate_updates=gate_schedule(plan, scenario, moves) if moves else (),
        )
        from morphquad.flight.realtime import RealtimeOptions

        rf = fly_realtime(
            plan,
            address,
            fopts,
            realtime=RealtimeOptions(rt_priority=rt_priority or None, setpoint=setpoint.value),
            sim_vehicle=sim_vehicle,
            lockstep=lockstep,
            endpoint=both,
            scenario=scenario,
            plant_vehicle=plant_v,
        )
        mark_warm()
        summary = _summary(rf, scenario)
        if out_dir is not None:
            _write(rf, out_dir, summary, progress, planned_here)
    if json_out:
        print_json(summary)
    else:
        if rf.flight is not None:
            print_flight(rf.flight)
        print_realtime(rf)
    if not rf.passed:
        why = rf.report.reason or (f"flight {rf.flight.status.value}" if rf.flight is not None else "")
        fail(f"real-time flight {rf.report.status}: {why}", EXIT_FAILED)


def _summary(rf: Any, scenario: Any) -> dict:
    from morphquad.report.flight_report import flight_summary

    out = flight_summary(rf.flight, scenario=scenario) if rf.flight is not None else {}
    out["realtime"] = realtime_summary(rf)
    out["passed"] = bool(rf.passed)
    return out


def _write(rf: Any, out_dir: Any, summary: dict, progress: Any, planned_here: bool) -> None:
    import json

    progress("writing outputs")
    with out_dir as staging:
        if rf.flight is not None:
            from morphquad.report.flight_report import write_flight_outputs

            if planned_here:
                from morphquad.report.plan_report import plan_summary, write_plan_outputs

                write_plan_outputs(rf.flight.plan, staging, summary=plan_summary(rf.flight.plan))
            write_flight_outputs(rf.flight, staging, summary=summary)
        (staging / "realtime.json").write_text(json.dumps(summary["realtime"], indent=2, default=float) + "\n")
