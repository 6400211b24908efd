"""``morphquad plan``, ``morphquad compare`` and ``morphquad scenarios``."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from morphquad.cli.common import EXIT_INFEASIBLE, print_json, stderr, stdout, user_errors
from morphquad.errors import InputFileError
from morphquad.model.vehicle_file import load_vehicle
from morphquad.planning import Planner, PlannerOptions, PlanResult
from morphquad.planning.options import PENALTIES
from morphquad.planning.bound import BoundOptions, point_mass_bound, reference_available
from morphquad.report.plan_report import plan_summary, write_plan_outputs
from morphquad.scenarios import describe_builtins, load_scenario


class LazyProgress:
    """A rich spinner on stderr that only appears once a run has lasted a second."""

    def __init__(self, enabled: bool = True):
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.progress = None
        self.task = None

    def __call__(self, message: str) -> None:
        if not self.enabled:
            return
        if self.progress is None and time.perf_counter() - self.t0 > 1.0:
            self.progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                                     console=stderr, transient=True)
            self.progress.start()
            self.task = self.progress.add_task(message)
        if self.progress is not None:
            self.progress.update(self.task, description=message)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()


def run_plan(scenario_ref: str, vehicle_ref: str | None, *, rigid: bool, arm_length: float | None,
             two_stage: bool, progress: LazyProgress | None = None, limits=None, minco_order: int = 4,
             penalty: str = "alm", refine_pieces: int = 3) -> PlanResult:
    """Load, plan and return (raises the library's typed errors)."""
    scenario = load_scenario(scenario_ref, vehicle=vehicle_ref)
    vehicle = load_vehicle(scenario.vehicle)
    if arm_length is not None and not rigid:
        raise InputFileError("--arm-length only applies to a rigid plan (add --rigid)")
    if minco_order not in (3, 4):
        raise InputFileError(f"--minco-order must be 3 or 4, got {minco_order}")
    if penalty not in PENALTIES:
        raise InputFileError(f"--penalty must be one of {', '.join(PENALTIES)}, got {penalty!r}")
    if refine_pieces < 1:
        raise InputFileError(f"--refine-pieces must be >= 1, got {refine_pieces}")
    opts = PlannerOptions(rigid=rigid, arm_length_m=arm_length, two_stage=two_stage, minco_order=minco_order,
                          penalty=penalty, refine_pieces=refine_pieces)
    return Planner(opts).plan(scenario, vehicle, limits=limits, on_progress=progress)


TWO_STAGE_HELP = "coarse solve, then refine: one piece per 0.5 rad of thrust-axis turn (3..8 per segment)"
REFINE_HELP = "least pieces per segment of the --two-stage refinement"
PENALTY_HELP = "constraint handling: alm (augmented Lagrangian) or smoothed-l1 (eq. 15 literally)"


def _print_plan(result: PlanResult) -> None:
    t = Table(title=f"plan '{result.scenario_name}' — {result.mode}, vehicle '{result.vehicle.name}'")
    t.add_column("quantity"), t.add_column("value", justify="right")
    t.add_row("lap time", f"{result.lap_time_s:.3f} s")
    t.add_row("path length", f"{result.path_length_m:.2f} m")
    t.add_row("arm length", f"{result.arm_length_min_m:.3f} .. {result.arm_length_max_m:.3f} m")
    t.add_row("verdict", "[green]feasible[/]" if result.feasible else
              "[red]infeasible: " + ", ".join(c.name for c in result.violated) + "[/]")
    t.add_row("iterations / evaluations", f"{result.iterations} / {result.evaluations}")
    t.add_row("wall time", f"{result.wall_time_s * 1e3:.0f} ms")
    t.add_row("extra limits", result.limits.describe())
    stdout.print(t)
    w = Table(title="waypoints")
    for col in ("#", "t (s)", "arm (m)", "hole (m)", "offset (m)", "allowed (m)", "clearance (mm)", "radius used"):
        w.add_column(col, justify="right")
    for p in result.waypoints:
        w.add_row(str(p.index + 1), f"{p.time_s:.3f}", f"{p.arm_length_m:.4f}", f"{p.radius_m:.3f}",
                  f"{p.distance_m:.4f}", f"{p.allowed_m:.4f}", f"{p.clearance_m * 1e3:.2f}",
                  f"{100 * p.radius_used_fraction:.0f} %")
    stdout.print(w)
    c = Table(title="dense constraint check (excess > 0 is a violation)")
    for col in ("constraint", "limit", "worst", "excess", "ok"):
        c.add_column(col, justify="right")
    for ch in result.checks:
        c.add_row(ch.name, f"{ch.limit:.4g} {ch.unit}", f"{ch.worst:.4g}", f"{ch.excess:+.4g}",
                  "[green]yes[/]" if ch.satisfied else "[red]NO[/]")
    stdout.print(c)


def plan(scenario: str = typer.Argument(..., help="built-in scenario name or scenario TOML path"),
         vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle TOML (overrides the scenario's)"),
         rigid: bool = typer.Option(False, "--rigid", help="fixed arm (the TOGT baseline)"),
         arm_length: float = typer.Option(None, "--arm-length", help="fixed arm length of --rigid, m (default: max)"),
         out: Path = typer.Option(None, "--out", help="write plan.json, trajectory.csv, plan.npz and figures here"),
         json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
         two_stage: bool = typer.Option(False, "--two-stage", help=TWO_STAGE_HELP),
         refine_pieces: int = typer.Option(3, "--refine-pieces", help=REFINE_HELP),
         penalty: str = typer.Option("alm", "--penalty", help=PENALTY_HELP),
         rate: float = typer.Option(200.0, "--rate", help="trajectory.csv sample rate, Hz"),
         minco_order: int = typer.Option(4, "--minco-order", help="MINCO order s: 4 (minimum snap) or 3 (jerk)")) -> None:
    """Plan a time-optimal trajectory. Exit 0 feasible, 3 solved but infeasible, 2 bad input."""
    progress = LazyProgress()
    try:
        with user_errors():
            if not rate > 0:
                raise InputFileError(f"--rate must be > 0 Hz, got {rate}")
            result = run_plan(scenario, vehicle, rigid=rigid, arm_length=arm_length, two_stage=two_stage,
                              progress=progress, minco_order=minco_order, penalty=penalty,
                              refine_pieces=refine_pieces)
            summary = plan_summary(result)
            if reference_available():
                sc = load_scenario(scenario, vehicle=vehicle)
                b = point_mass_bound(sc, result.vehicle, result.limits,
                                     BoundOptions(rigid=rigid, arm_length_m=arm_length))
                if b.success:
                    summary["lower_bound_s"] = b.lap_time_s
                    summary["optimality_gap_pct"] = 100.0 * (result.lap_time_s - b.lap_time_s) / b.lap_time_s
            if out is not None:
                write_plan_outputs(result, out, rate_hz=rate, summary=summary)
    finally:
        progress.close()
    if json_out:
        print_json(summary)
    else:
        _print_plan(result)
        if "lower_bound_s" in summary:
            stdout.print(f"point-mass lower bound {summary['lower_bound_s']:.3f} s: gap "
                         f"{summary['optimality_gap_pct']:.1f} %", highlight=False)
        if out is not None:
            stdout.print(f"outputs written to {out}/ (plan.json, trajectory.csv, plan.npz, figures)", highlight=False)
    if not result.feasible:
        raise typer.Exit(EXIT_INFEASIBLE)


def _pct(rigid: float, morph: float) -> float:
    return 100.0 * (rigid - morph) / rigid


PAPER_FIG2 = {"paper-fig2-a": (14.39, 19.77), "paper-fig2-b": (5.08, 2.23), "paper-fig2-c": (0.2, 0.08)}


def compare(scenario: str = typer.Argument(..., help="built-in scenario name or scenario TOML path"),
            vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle TOML"),
            json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
            two_stage: bool = typer.Option(False, "--two-stage", help="refine both plans"),
            refine_pieces: int = typer.Option(3, "--refine-pieces", help=REFINE_HELP),
            penalty: str = typer.Option("alm", "--penalty", help=PENALTY_HELP)) -> None:
    """Plan morphing and rigid (fixed arm at its maximum) and compare them (paper Fig. 2)."""
    progress = LazyProgress()
    common = dict(arm_length=None, two_stage=two_stage, progress=progress, penalty=penalty, refine_pieces=refine_pieces)
    try:
        with user_errors():
            morph = run_plan(scenario, vehicle, rigid=False, **common)
            if morph.mode != "morphing":
                raise InputFileError(f"vehicle '{morph.vehicle.name}' is rigid: nothing to compare")
            rig = run_plan(scenario, vehicle, rigid=True, **common)
    finally:
        progress.close()
    data = {"scenario": morph.scenario_name, "morphing": plan_summary(morph), "rigid": plan_summary(rig),
            "lap_time_reduction_pct": _pct(rig.lap_time_s, morph.lap_time_s),
            "path_length_reduction_pct": _pct(rig.path_length_m, morph.path_length_m)}
    paper = PAPER_FIG2.get(morph.scenario_name)
    if paper:
        data["paper_path_length_reduction_pct"], data["paper_lap_time_reduction_pct"] = paper
    if json_out:
        print_json(data)
    else:
        t = Table(title=f"'{morph.scenario_name}': morphing vs rigid (arm {rig.arm_length_max_m:.3f} m)")
        for col in ("", "morphing", "rigid", "reduction", "paper"):
            t.add_column(col, justify="right")
        t.add_row("lap time (s)", f"{morph.lap_time_s:.3f}", f"{rig.lap_time_s:.3f}",
                  f"{data['lap_time_reduction_pct']:.2f} %", f"{paper[1]:.2f} %" if paper else "-")
        t.add_row("path length (m)", f"{morph.path_length_m:.3f}", f"{rig.path_length_m:.3f}",
                  f"{data['path_length_reduction_pct']:.2f} %", f"{paper[0]:.2f} %" if paper else "-")
        t.add_row("feasible", str(morph.feasible), str(rig.feasible), "", "")
        stdout.print(t)
    if not (morph.feasible and rig.feasible):
        raise typer.Exit(EXIT_INFEASIBLE)


def bound(scenario: str = typer.Argument(..., help="built-in scenario name or scenario TOML path"),
          vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle TOML"),
          rigid: bool = typer.Option(False, "--rigid", help="centre radius with the fixed (maximum) arm"),
          no_thrust_floor: bool = typer.Option(False, "--no-thrust-floor", help="ignore the rotors' minimum thrust"),
          json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object")) -> None:
    """Point-mass minimum time through the same balls: a lower bound (needs the 'reference' extra)."""
    with user_errors():
        sc = load_scenario(scenario, vehicle=vehicle)
        v = load_vehicle(sc.vehicle)
        b = point_mass_bound(sc, v, sc.limits, BoundOptions(rigid=rigid, use_thrust_floor=not no_thrust_floor))
    data = {"scenario": sc.name, "vehicle": v.name, "lower_bound_s": b.lap_time_s, "path_length_m": b.path_length_m,
            "segment_times_s": b.segment_times_s, "status": b.status, "success": b.success,
            "wall_time_s": b.wall_time_s, "assumptions": list(b.assumptions)}
    if json_out:
        print_json(data)
    else:
        stdout.print(f"point-mass minimum time for '{sc.name}' ({v.name}): [bold]{b.lap_time_s:.3f} s[/], "
                     f"{b.path_length_m:.2f} m, IPOPT: {b.status}, {b.wall_time_s:.2f} s\n  " + "; ".join(b.assumptions))
    if not b.success:
        raise typer.Exit(EXIT_INFEASIBLE)


def scenarios() -> None:
    """List the built-in scenarios."""
    t = Table(title="built-in scenarios")
    t.add_column("name"), t.add_column("description")
    for name, desc in describe_builtins():
        t.add_row(name, desc)
    stdout.print(t)
