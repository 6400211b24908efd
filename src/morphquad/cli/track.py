"""``morphquad track``, ``demo`` and ``reproduce``: plan, fly with the dual-loop MPC on the
estimator, report.  Heavy modules load inside the commands, after the arguments are validated."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import typer

from morphquad.cli.common import (
    EXIT_FAILED,
    Controller,
    Plant,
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
from morphquad.cli.plan import CLEARANCE_HELP, FAST_HELP, print_plan

MAX_DISTURBANCE_MPS2 = 50.0
"""Cap on ``--disturbance`` (5 g per axis): beyond it no multirotor flies, and the flight would only
measure the divergence detector."""


def print_flight(result: Any) -> None:
    """Tables of a flight: metrics and the flown clearance per gate."""
    from rich.table import Table

    m = result.metrics
    o = result.options
    t = Table(
        title=f"flight '{result.plan.scenario_name}' - {o.controller.kind} dual-loop MPC, sensors "
        f"{o.sensor_suite.name}, plant {o.plant}: {result.status.value.upper()}"
    )
    t.add_column("metric")
    t.add_column("value", justify="right")
    t.add_row(
        "position RMSE / after 0.5 s / max",
        f"{100 * m.position_rmse_m:.2f} / {100 * m.position_rmse_settled_m:.2f} / "
        f"{100 * m.position_max_error_m:.2f} cm",
    )
    t.add_row("attitude RMSE", f"{m.attitude_rmse_rad:.4f} rad")
    t.add_row("arm-length RMSE", f"{1e3 * m.arm_length_rmse_m:.3f} mm")
    if not o.sensor_suite.ideal:
        t.add_row(
            "estimation error RMSE (pos / vel / att)",
            f"{1e3 * m.estimation_position_rmse_m:.1f} mm / {m.estimation_velocity_rmse_mps:.3f} m/s / "
            f"{math.degrees(m.estimation_attitude_rmse_rad):.2f} deg",
        )
        t.add_row("pose-update NIS mean (6 if consistent)", f"{m.nis_mean:.2f}")
    t.add_row("rotor saturation", f"{100 * m.rotor_saturation_fraction:.1f} % of inner steps")
    t.add_row("QP fallbacks", str(m.qp_fallbacks))
    us = m.controller_step_us
    t.add_row("controller step (outer+inner)", f"median {us['median']:.0f} us, p99 {us['p99']:.0f} us")
    t.add_row(
        "simulated / wall",
        f"{m.flight_time_s:.2f} s / {m.sim_wall_time_s:.2f} s "
        f"({m.flight_time_s / max(m.sim_wall_time_s, 1e-9):.1f}x real time)",
    )
    t.add_row("max tilt", f"{math.degrees(m.max_tilt_rad):.1f} deg")
    g = Table(title="flown gate clearance (the frame at the flown attitude and arm; > 0: passed)")
    for col in ("gate", "shape", "t (s)", "offset (mm)", "arm (m)", "bank (deg)", "clearance (mm)", "passed"):
        g.add_column(col, justify="right")
    for x in m.gates:
        label = f"{x.waypoint + 1}" + (f".{x.section + 1}" if x.section else "")
        bank = "" if math.isnan(x.bank_in_plane_deg) else f"{x.bank_in_plane_deg:.0f}"
        g.add_row(
            label,
            x.shape,
            f"{x.time_s:.3f}",
            f"{1e3 * x.distance_m:.1f}",
            f"{x.arm_length_m:.4f}",
            bank,
            f"{1e3 * x.clearance_m:.2f}",
            "[green]yes[/]" if x.clearance_m > 0 else "[red]NO[/]",
        )
    with console() as c:
        c.print(t)
        c.print(g)


MAX_TILT_HELP = (
    "the controller's tilt bound, deg (default 36, the paper's pi/5; at most 80); a plan made for "
    "tracking stays below it"
)


def controller_options(kind: str, max_tilt_deg: float | None) -> Any:
    """:class:`~morphquad.control.ControllerOptions` of the ``--controller`` / ``--max-tilt`` flags."""
    from morphquad.control import ControllerOptions

    if max_tilt_deg is None:
        return ControllerOptions(kind=kind)
    check(
        math.isfinite(max_tilt_deg) and 5 <= max_tilt_deg <= 80,
        f"--max-tilt must be in [5, 80] deg, got {max_tilt_deg:g}",
    )
    return ControllerOptions(kind=kind, tilt_max_rad=math.radians(max_tilt_deg))


def warn_tilt(plan: Any, copts: Any) -> None:
    """Log a warning when a stored plan tilts beyond the controller's bound."""
    import logging

    import numpy as np

    from morphquad.flatness.map import flat_state

    t = np.linspace(0.0, plan.lap_time_s, 2000)
    tilt = float(np.degrees(flat_state(plan.vehicle, plan.trajectory.sample(t), plan.flatness).tilt_rad.max()))
    bound = math.degrees(copts.tilt_max_rad)
    if tilt > bound + 0.5:
        logging.getLogger("morphquad").warning(
            "the plan tilts to %.0f deg, beyond the controller's %.0f deg bound: "
            "pass --max-tilt (and plan with --for-tracking --max-tilt)",
            tilt,
            bound,
        )


def _check_flight_flags(seed: int, disturbance: float) -> None:
    check(seed >= 0, f"--seed must be an integer >= 0, got {seed}")
    check(
        math.isfinite(disturbance) and 0 <= disturbance <= MAX_DISTURBANCE_MPS2,
        f"--disturbance must be in [0, {MAX_DISTURBANCE_MPS2:g}] m/s^2, got {disturbance:g}",
    )


def _fly_progress(progress: Progress, name: str):
    return lambda f: progress(f"flying {name}", f)


@handle_errors
def track(
    target: str = typer.Argument(
        ...,
        metavar="PLAN_DIR|SCENARIO",
        help="a folder or plan.npz written by 'plan --out', or a scenario to plan first",
    ),
    vehicle: str = typer.Option(
        None,
        "--vehicle",
        help="the controller's vehicle: preset name or vehicle file (default: the plan's or the scenario's)",
    ),
    plant_vehicle: str = typer.Option(
        None, "--plant-vehicle", help="the simulated vehicle if it differs from the controller's (model error)"
    ),
    sensors: Sensors = typer.Option(Sensors.mocap, "--sensors", help="ideal (true state), mocap or onboard"),
    controller: Controller = typer.Option(Controller.improved, "--controller", help="improved or paper"),
    plant: Plant = typer.Option(
        Plant.morphquad, "--plant", help="morphquad, rotorpy or rotorpy-aero (RotorPy needs the 'rotorpy' extra)"
    ),
    seed: int = typer.Option(0, "--seed", help="flight seed (disturbance, sensor noise), >= 0"),
    disturbance: float = typer.Option(
        0.01, "--disturbance", help="uniform disturbance U[0, X] per axis, m/s^2 (the paper's 0.01)"
    ),
    max_tilt: float = typer.Option(None, "--max-tilt", help=MAX_TILT_HELP),
    clearance_margin: float = typer.Option(None, "--clearance-margin", help=CLEARANCE_HELP + "; scenario only"),
    fast: bool = typer.Option(False, "--fast", help=FAST_HELP + "; scenario only"),
    rigid: bool = typer.Option(False, "--rigid", help="plan with the arm fixed at its maximum; scenario only"),
    calibrate: bool = typer.Option(
        True,
        "--calibrate/--no-calibrate",
        help="hover at the start first and plan with the steady push it measures (scenario only)",
    ),
    out: Path = typer.Option(None, "--out", help="write flight.json, flight.csv, flight.npz and figures here"),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Fly a plan with the dual-loop MPC on the estimator. Exit 0 every gate passed, 3 a gate missed
    or diverged, 2 bad input."""
    from morphquad.io_utils import OutputDir

    _check_flight_flags(seed, disturbance)
    check(
        clearance_margin is None or (math.isfinite(clearance_margin) and 0 <= clearance_margin < 0.5),
        f"--clearance-margin must be in [0, 0.5) m, got {clearance_margin}",
    )
    out_dir = OutputDir(out) if out is not None else None
    if plant.value != "morphquad":
        from morphquad.extras import require

        require("rotorpy")
    # the inputs are validated before numpy and the controller stack load (a bad name answers at once)
    p = Path(target)
    planned_here = not (p.is_dir() or p.suffix == ".npz")
    if planned_here:
        from morphquad.scenarios import load_scenario

        scenario = load_scenario(target, vehicle=vehicle)
    from morphquad.model.vehicle_file import load_vehicle

    plant_v = load_vehicle(plant_vehicle) if plant_vehicle else None
    from morphquad.flight.run import FlightOptions

    copts = controller_options(controller.value, max_tilt)
    fopts = FlightOptions(
        controller=copts, sensors=sensors.value, seed=seed, disturbance_mps2=disturbance, plant=plant.value
    )
    with Progress(enabled=not json_out) as progress:
        first_run_notice(progress)
        if not planned_here:
            from morphquad.flight.run import fly_plan
            from morphquad.report.plan_report import load_plan

            check(
                clearance_margin is None and not fast and not rigid,
                "--clearance-margin, --fast and --rigid apply to a scenario, not to a stored plan",
            )
            plan = load_plan(p, load_vehicle(vehicle) if vehicle else None)
            warn_tilt(plan, copts)
            result = fly_plan(
                plan, fopts, plant_vehicle=plant_v, on_progress=_fly_progress(progress, plan.scenario_name)
            )
            scenario = None
        else:
            from morphquad.flight.procedure import CalibrationOptions, fly_scenario
            from morphquad.planning.options import PlannerOptions

            model = load_vehicle(scenario.vehicle)
            popts = PlannerOptions(two_stage=not fast, rigid=rigid)
            if clearance_margin is not None:
                import dataclasses

                from morphquad.flight.trackable import TrackingMargins

                margins = TrackingMargins(clearance_m=clearance_margin)
                popts = dataclasses.replace(popts, clearance_margin_m=clearance_margin)
            else:
                margins = None
            done = fly_scenario(
                scenario,
                model,
                fopts,
                planner_options=popts,
                margins=margins,
                plant_vehicle=plant_v,
                calibration=CalibrationOptions() if calibrate else None,
                on_progress=progress,
            )
            plan, result = done.plan, done.flight
        mark_warm()
        summary = flight_summary_with(result, scenario)
        if out_dir is not None:
            from morphquad.report.flight_report import write_flight_outputs

            progress("writing outputs")
            with out_dir as staging:
                if planned_here:
                    from morphquad.report.plan_report import plan_summary, write_plan_outputs

                    write_plan_outputs(plan, staging, summary=plan_summary(plan, scenario=scenario))
                write_flight_outputs(result, staging, summary=summary)
    if json_out:
        print_json(summary)
    else:
        print_flight(result)
        if out is not None:
            with console() as c:
                c.print(
                    f"outputs written to {out}/ (flight.json, flight.csv, flight.npz, flight.mcap for Foxglove, "
                    "interactive_3d.html, figures)"
                )
    if not result.passed:
        fail(f"flight {result.status.value}: " + _why(result), EXIT_FAILED)


def _why(result: Any) -> str:
    m = result.metrics
    if m.aborted:
        return f"stopped when the position error passed {result.options.divergence_m:g} m"
    missed = [f"{g.waypoint + 1}" + (f".{g.section + 1}" if g.section else "") for g in m.gates if g.clearance_m <= 0]
    return f"missed gate(s) {', '.join(map(str, missed))}"


def flight_summary_with(result: Any, scenario: Any) -> dict:
    """The ``track --json`` object with its provenance."""
    from morphquad.report.flight_report import flight_summary

    return flight_summary(result, scenario=scenario)


@handle_errors
def demo(
    out: Path = typer.Option(Path("morphquad-demo"), "--out", help="output folder"),
    sensors: Sensors = typer.Option(Sensors.mocap, "--sensors", help="ideal (true state), mocap or onboard"),
) -> None:
    """The main job: plan the seven-stage corridor (refined, the controller's limits), fly it on the
    estimator with motion-capture sensors, write figures and a summary. Exit 3 if a gate is missed."""
    from morphquad.io_utils import OutputDir

    t0 = time.perf_counter()
    out_dir = OutputDir(out)
    from morphquad.control import ControllerOptions
    from morphquad.flight.procedure import fly_scenario
    from morphquad.flight.run import FlightOptions
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.report.demo import write_demo_outputs
    from morphquad.scenarios import load_scenario

    scenario = load_scenario("paper-fig3-seven-stage")
    vehicle = load_vehicle(scenario.vehicle)
    fopts = FlightOptions(controller=ControllerOptions(kind="improved"), sensors=sensors.value)
    with Progress() as progress:
        first_run_notice(progress)
        done = fly_scenario(scenario, vehicle, fopts, on_progress=progress)
        mark_warm()
        progress("writing outputs (figures)")
        with out_dir as staging:
            write_demo_outputs(done.plan, done.flight, scenario, staging, wall_time_s=time.perf_counter() - t0)
    print_plan(done.plan)
    print_flight(done.flight)
    with console() as c:
        c.print(
            f"\nfigures and summary in [bold]{out.resolve()}[/] (summary.md, summary.json, *.png, "
            f"trajectory.csv, flight.csv); total {time.perf_counter() - t0:.1f} s"
        )
    if not done.flight.passed:
        fail(f"demo flight {done.flight.status.value}: " + _why(done.flight), EXIT_FAILED)


@handle_errors
def reproduce_cmd(
    out: Path = typer.Option(Path("morphquad-reproduce"), "--out", help="output folder"),
    one_shot: bool = typer.Option(False, "--one-shot", help="one-shot plans instead of refined ones"),
) -> None:
    """Run the paper's experiments (Figs. 2-5, peers) and write report.md, report.html and the figures."""
    from morphquad.io_utils import OutputDir

    t0 = time.perf_counter()
    out_dir = OutputDir(out)
    from morphquad.report.reproduce import ReproduceOptions, reproduce

    with Progress() as progress:
        first_run_notice(progress)
        with out_dir as staging:
            reproduce(staging, ReproduceOptions(two_stage=not one_shot), on_progress=lambda m, f: progress(m, f))
        mark_warm()
    with console() as c:
        c.print(
            f"report: {(out / 'report.md').resolve()} and {(out / 'report.html').resolve()} "
            f"({time.perf_counter() - t0:.0f} s)"
        )
