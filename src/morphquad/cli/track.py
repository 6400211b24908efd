"""``morphquad track`` and the full ``morphquad demo``: plan, fly with the dual-loop MPC, report."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from morphquad.cli.common import print_json, stderr, stdout, user_errors
from morphquad.cli.plan import LazyProgress, _print_plan
from morphquad.control import ControllerOptions
from morphquad.errors import InputFileError
from morphquad.io_utils import atomic_write_text, to_json
from morphquad.model.vehicle_file import load_vehicle
from morphquad.report.flight_report import flight_summary, write_flight_outputs
from morphquad.report.plan_report import load_plan, plan_summary, write_plan_outputs
from morphquad.scenarios import load_scenario
from morphquad.flight import PLANTS, FlightOptions, FlightResult, fly_plan, plan_for_tracking


def _resolve_plan(target: str, vehicle: str | None, controller: ControllerOptions, progress):
    p = Path(target)
    if p.is_dir() or p.suffix == ".npz":
        return load_plan(p, load_vehicle(vehicle) if vehicle else None)
    scenario = load_scenario(target, vehicle=vehicle)
    return plan_for_tracking(scenario, load_vehicle(scenario.vehicle), controller, on_progress=progress)


def _fly(plan, options: FlightOptions, show_progress: bool) -> FlightResult:
    if not show_progress:
        return fly_plan(plan, options)
    with Progress(TextColumn("flying {task.fields[name]}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), console=stderr, transient=True) as prog:
        task = prog.add_task("fly", total=1.0, name=plan.scenario_name)
        return fly_plan(plan, options, on_progress=lambda f: prog.update(task, completed=f))


def _print_flight(result: FlightResult) -> None:
    m = result.metrics
    t = Table(title=f"flight '{result.plan.scenario_name}' — {result.options.controller.kind} dual-loop MPC, "
                    f"plant {result.options.plant}")
    t.add_column("metric"), t.add_column("value", justify="right")
    t.add_row("position RMSE / max", f"{100 * m.position_rmse_m:.2f} / {100 * m.position_max_error_m:.2f} cm")
    t.add_row("attitude RMSE", f"{m.attitude_rmse_rad:.4f} rad")
    t.add_row("arm-length RMSE", f"{1e3 * m.arm_length_rmse_m:.3f} mm")
    t.add_row("rotor saturation", f"{100 * m.rotor_saturation_fraction:.1f} % of inner steps")
    t.add_row("QP fallbacks", str(m.qp_fallbacks))
    us = m.controller_step_us
    t.add_row("controller step (outer+inner)", f"median {us['median']:.0f} us, p99 {us['p99']:.0f} us")
    t.add_row("  outer / inner median", f"{us['outer_median']:.0f} / {us['inner_median']:.0f} us")
    t.add_row("simulated / wall", f"{m.flight_time_s:.2f} s / {m.sim_wall_time_s:.2f} s "
                                  f"({m.flight_time_s / max(m.sim_wall_time_s, 1e-9):.1f}x real time)")
    t.add_row("max tilt", f"{__import__('math').degrees(m.max_tilt_rad):.1f} deg")
    stdout.print(t)
    g = Table(title="flown gate clearance (hole - arm - offset; > 0: passed)")
    for col in ("gate", "t (s)", "offset (mm)", "arm (m)", "clearance (mm)", "passed"):
        g.add_column(col, justify="right")
    for x in m.gates:
        g.add_row(str(x.index + 1), f"{x.time_s:.3f}", f"{1e3 * x.distance_m:.1f}", f"{x.arm_length_m:.4f}",
                  f"{1e3 * x.clearance_m:.2f}", "[green]yes[/]" if x.clearance_m > 0 else "[red]NO[/]")
    stdout.print(g)


def track(target: str = typer.Argument(..., metavar="PLAN_DIR|SCENARIO",
                                       help="a folder/plan.npz written by 'plan --out', or a scenario to plan first"),
          vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle TOML"),
          out: Path = typer.Option(None, "--out", help="write flight.json, flight.csv, flight.npz and figures"),
          json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
          seed: int = typer.Option(0, "--seed", help="disturbance seed"),
          disturbance: float = typer.Option(0.01, "--disturbance", help="uniform disturbance amplitude, m/s^2"),
          controller: str = typer.Option("improved", "--controller", help="paper | improved"),
          plant: str = typer.Option("morphquad", "--plant",
                                    help="morphquad | rotorpy | rotorpy-aero (RotorPy needs the 'rotorpy' extra)")) -> None:
    """Fly a plan with the dual-loop MPC (a scenario is planned first with the controller's limits)."""
    progress = LazyProgress(enabled=not json_out)
    with user_errors():
        if controller not in ("paper", "improved"):
            raise InputFileError(f"--controller must be 'paper' or 'improved', got {controller!r}")
        if not disturbance >= 0:
            raise InputFileError(f"--disturbance must be >= 0, got {disturbance}")
        if plant not in PLANTS:
            raise InputFileError(f"--plant must be one of {', '.join(PLANTS)}, got {plant!r}")
        copts = ControllerOptions(kind=controller)
        try:
            plan = _resolve_plan(target, vehicle, copts, progress)
        finally:
            progress.close()
        result = _fly(plan, FlightOptions(controller=copts, seed=seed, disturbance_mps2=disturbance, plant=plant),
                      show_progress=not json_out)
        if out is not None:
            write_flight_outputs(result, out)
    if json_out:
        print_json(flight_summary(result))
        return
    _print_flight(result)
    if out is not None:
        stdout.print(f"outputs written to {out}/ (flight.json, flight.csv, flight.npz, figures)", highlight=False)


def demo(out: Path = typer.Option(Path("morphquad-demo"), "--out", help="output folder")) -> None:
    """The main job: plan the seven-stage corridor, fly it with the dual-loop MPC, write figures and a summary."""
    t0 = time.perf_counter()
    progress = LazyProgress()
    with user_errors():
        scenario = load_scenario("paper-fig3-seven-stage")
        vehicle = load_vehicle(scenario.vehicle)
        copts = ControllerOptions(kind="improved")
        try:
            plan = plan_for_tracking(scenario, vehicle, copts, on_progress=progress)
        finally:
            progress.close()
        result = _fly(plan, FlightOptions(controller=copts), show_progress=True)
        out.mkdir(parents=True, exist_ok=True)
        write_plan_outputs(plan, out)
        write_flight_outputs(result, out)
        summary = {"plan": plan_summary(plan), "flight": flight_summary(result),
                   "wall_time_s": time.perf_counter() - t0}
        atomic_write_text(out / "summary.json", to_json(summary) + "\n")
        atomic_write_text(out / "summary.md", _markdown(plan, result))
    _print_plan(plan)
    _print_flight(result)
    stdout.print(f"\nfigures and summary in [bold]{out.resolve()}[/] (summary.md, summary.json, *.png, "
                 f"trajectory.csv, flight.csv); total {time.perf_counter() - t0:.1f} s")


def _markdown(plan, result) -> str:
    m = result.metrics
    lines = [f"# morphquad demo: {plan.scenario_name}", "",
             f"Plan ({plan.mode}, vehicle `{plan.vehicle.name}`, limits: {plan.limits.describe()}): "
             f"lap {plan.lap_time_s:.3f} s, path {plan.path_length_m:.2f} m, arm "
             f"{plan.arm_length_min_m:.3f}-{plan.arm_length_max_m:.3f} m, "
             f"{'feasible' if plan.feasible else 'INFEASIBLE'}, {1e3 * plan.wall_time_s:.0f} ms.", "",
             f"Flight ({result.options.controller.kind} dual-loop MPC, disturbance "
             f"{result.options.disturbance_mps2} m/s^2, initial offset {result.options.initial_offset_m} m):", "",
             "| metric | value |", "| --- | --- |",
             f"| position RMSE | {100 * m.position_rmse_m:.2f} cm |",
             f"| position max error | {100 * m.position_max_error_m:.2f} cm |",
             f"| attitude RMSE | {m.attitude_rmse_rad:.4f} rad |",
             f"| arm-length RMSE | {1e3 * m.arm_length_rmse_m:.3f} mm |",
             f"| rotor saturation | {100 * m.rotor_saturation_fraction:.1f} % |",
             f"| QP fallbacks | {m.qp_fallbacks} |",
             f"| controller step (outer+inner), median / p99 | {m.controller_step_us['median']:.0f} / "
             f"{m.controller_step_us['p99']:.0f} us |",
             f"| simulated / wall time | {m.flight_time_s:.2f} / {m.sim_wall_time_s:.2f} s |", "",
             "| gate | planned clearance (mm) | flown clearance (mm) |", "| --- | --- | --- |"]
    for w, g in zip(plan.waypoints, m.gates):
        lines.append(f"| {w.index + 1} | {1e3 * w.clearance_m:.2f} | {1e3 * g.clearance_m:.2f} |")
    return "\n".join(lines) + "\n"


def reproduce_cmd(out: Path = typer.Option(Path("morphquad-reproduce"), "--out", help="output folder"),
                  one_shot: bool = typer.Option(False, "--one-shot", help="one-shot plans instead of two-stage")) -> None:
    """Run the paper's experiments (Figs. 2-5, peers) and write report.md, report.html and the figures."""
    from morphquad.report.reproduce import ReproduceOptions, reproduce

    t0 = time.perf_counter()
    with user_errors():
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                      TimeElapsedColumn(), console=stderr, transient=True) as prog:
            task = prog.add_task("reproducing", total=1.0)
            md = reproduce(out, ReproduceOptions(two_stage=not one_shot),
                           on_progress=lambda msg, f: prog.update(task, completed=f, description=msg))
    stdout.print(f"report: {md.resolve()} and {md.with_suffix('.html').resolve()} "
                 f"({time.perf_counter() - t0:.0f} s)", highlight=False)
