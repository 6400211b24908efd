"""``morphquad track``: plan (or load a plan), fly it with the dual-loop MPC on the estimator,
report.  Heavy modules load inside the commands, after the arguments are validated."""

from __future__ import annotations

import math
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
from morphquad.cli.flags import (
    CLEARANCE_HELP,
    FAST_HELP,
    FLIGHT_FILES,
    MAX_TILT_HELP,
    PLAN_FILES,
    check_flight_flags,
    controller_options,
)
from morphquad.cli.tables import print_flight, why_failed


def warn_tilt(plan: Any, copts: Any) -> None:
    """Log a warning when a stored plan tilts beyond the controller's bound."""
    import logging

    import numpy as np

    from morphquad.flatness.map import flat_state

    t = np.linspace(0.0, plan.lap_time_s, 2000)
    tilt = float(np.degrees(flat_state(plan.vehicle, plan.trajectory.sample(t), plan.flatness).tilt_rad.max()))
    bound = math.degrees(copts.tilt_bound_rad(plan.vehicle))
    if tilt > bound + 0.5:
        logging.getLogger("morphquad").warning(
            "the plan tilts to %.0f deg, beyond the controller's %.0f deg bound: "
            "pass --max-tilt (and plan with --for-tracking --max-tilt)",
            tilt,
            bound,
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
    from morphquad.outputs import OutputDir

    check_flight_flags(seed, disturbance)
    check(
        clearance_margin is None or (math.isfinite(clearance_margin) and 0 <= clearance_margin < 0.5),
        f"--clearance-margin must be in [0, 0.5) m, got {clearance_margin}",
    )
    # the inputs are validated before numpy and the controller stack load (a bad name answers at once)
    p = Path(target)
    from morphquad.input_files import is_dir

    planned_here = not (is_dir(p) or p.suffix == ".npz")
    out_dir = None
    if out is not None:
        # a flight added to the folder of the plan it flies keeps that plan's files (prune=False)
        plan_folder = None if planned_here else (p if is_dir(p) else p.parent).resolve()
        adds = plan_folder is not None and out.resolve() == plan_folder
        files = FLIGHT_FILES if not planned_here else (*PLAN_FILES, *FLIGHT_FILES)
        out_dir = OutputDir(out, prune=not adds, expected=files)
    if plant.value != "morphquad":
        from morphquad.extras import require

        require("rotorpy")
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
        cold = first_run_notice(progress)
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
            from morphquad.flight.procedure import track_scenario
            from morphquad.precompile import compile_ahead

            ahead = compile_ahead(
                cold,
                flight=plant.value == "morphquad",
                sensors=sensors.value,
                controller=controller.value,
                on_progress=progress,
            )
            with ahead as background:
                done = track_scenario(
                    scenario,
                    load_vehicle(scenario.vehicle),
                    fopts,
                    fast=True if fast else None,
                    rigid=rigid,
                    clearance_margin_m=clearance_margin,
                    calibrate=calibrate,
                    plant_vehicle=plant_v,
                    on_progress=progress,
                    before_flight=background.wait,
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
        fail(f"flight {result.status.value}: " + why_failed(result), EXIT_FAILED)


def flight_summary_with(result: Any, scenario: Any) -> dict:
    """The ``track --json`` object with its provenance."""
    from morphquad.report.flight_report import flight_summary

    return flight_summary(result, scenario=scenario)
