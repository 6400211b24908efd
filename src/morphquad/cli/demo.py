"""``morphquad demo`` and ``reproduce``: the main job end to end, and the paper's experiments.
Heavy modules load inside the commands, after the arguments are validated."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from morphquad.cli.common import (
    EXIT_FAILED,
    Progress,
    Sensors,
    console,
    fail,
    first_run_notice,
    handle_errors,
    mark_warm,
)
from morphquad.cli.flags import DEMO_FILES, REPRODUCE_FILES
from morphquad.cli.tables import print_flight, print_plan, why_failed


@handle_errors
def demo(
    out: Path = typer.Option(Path("morphquad-demo"), "--out", help="output folder"),
    sensors: Sensors = typer.Option(Sensors.mocap, "--sensors", help="ideal (true state), mocap or onboard"),
) -> None:
    """The main job: plan the seven-stage corridor (refined, the controller's limits), fly it on the
    estimator with motion-capture sensors, write figures and a summary. Exit 3 if a gate is missed."""
    from morphquad.outputs import OutputDir

    t0 = time.perf_counter()
    out_dir = OutputDir(out, expected=DEMO_FILES)
    from morphquad.flight.procedure import track_scenario
    from morphquad.flight.run import FlightOptions
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.report.demo import write_demo_outputs
    from morphquad.scenarios import load_scenario

    scenario = load_scenario("paper-fig3-seven-stage")
    vehicle = load_vehicle(scenario.vehicle)
    fopts = FlightOptions(sensors=sensors.value)
    with Progress() as progress:
        from morphquad.precompile import compile_ahead

        cold = first_run_notice(progress)
        with compile_ahead(cold, flight=True, sensors=sensors.value, on_progress=progress) as ahead:
            done = track_scenario(scenario, vehicle, fopts, on_progress=progress, before_flight=ahead.wait)
        mark_warm()
        progress("writing outputs (figures)")
        with out_dir as staging:
            write_demo_outputs(done.plan, done.flight, scenario, staging, wall_time_s=time.perf_counter() - t0)
    print_plan(done.plan)
    print_flight(done.flight)
    with console() as c:
        c.print(
            f"\nfigures and summary in {out.resolve()} (summary.md, summary.json, *.png, "
            f"trajectory.csv, flight.csv); total {time.perf_counter() - t0:.1f} s"
        )
    if not done.flight.passed:
        fail(f"demo flight {done.flight.status.value}: " + why_failed(done.flight), EXIT_FAILED)


@handle_errors
def reproduce_cmd(
    out: Path = typer.Option(Path("morphquad-reproduce"), "--out", help="output folder"),
    one_shot: bool = typer.Option(False, "--one-shot", help="one-shot plans instead of refined ones"),
) -> None:
    """Run the paper's experiments (Figs. 2-5, peers) and write report.md, report.html and the figures."""
    from morphquad.outputs import OutputDir

    t0 = time.perf_counter()
    out_dir = OutputDir(out, expected=REPRODUCE_FILES)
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
