"""``morphquad plan``, ``compare``, ``scenarios`` and ``bound``.

Only light modules are imported here: the planner, numba and matplotlib load inside the
commands, after every argument and file has been validated.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from morphquad.cli.common import (
    EXIT_FAILED,
    MincoOrder,
    Penalty,
    Progress,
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
    MAX_RATE_HZ,
    PENALTY_HELP,
    PLAN_FILES,
    POINT_GATES_HELP,
    REFINE_HELP,
    controller_options,
    planner_options,
)
from morphquad.cli.tables import print_plan


@handle_errors
def plan(
    scenario: str = typer.Argument(..., help="built-in scenario name, scenario TOML or TOGT race YAML"),
    vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle file (overrides the scenario's)"),
    rigid: bool = typer.Option(False, "--rigid", help="fixed arm (the TOGT baseline)"),
    arm_length: float = typer.Option(None, "--arm-length", help="fixed arm length of --rigid, m (default: max)"),
    fast: bool = typer.Option(False, "--fast", help=FAST_HELP),
    refine_pieces: int = typer.Option(3, "--refine-pieces", help=REFINE_HELP),
    penalty: Penalty = typer.Option(Penalty.alm, "--penalty", help=PENALTY_HELP),
    clearance_margin: float = typer.Option(None, "--clearance-margin", help=CLEARANCE_HELP),
    point_gates: bool = typer.Option(False, "--point-mass-gates", help=POINT_GATES_HELP),
    minco_order: MincoOrder = typer.Option(
        MincoOrder.snap,
        "--minco-order",
        help=(
            "MINCO order s: 4 (minimum snap) or 3 (minimum jerk: the jerk, i.e. the body rate, is free at "
            "both ends, so the plan starts and stops rotating with a step in body rate)"
        ),
    ),
    bound: bool = typer.Option(False, "--bound", help="also solve the point-mass lower bound ('reference' extra)"),
    full_bound: bool = typer.Option(
        False, "--full-bound", help="also solve the full-dynamics optimum ('reference' extra; minutes): full_gap_pct"
    ),
    for_tracking: bool = typer.Option(
        False,
        "--for-tracking",
        help="plan with the controller's limits and the tracking margins (a plan 'track PLAN_DIR' can fly)",
    ),
    max_tilt: float = typer.Option(
        None,
        "--max-tilt",
        help="with --for-tracking: the controller's tilt bound, deg (default: the vehicle's capability)",
    ),
    out: Path = typer.Option(None, "--out", help="write plan.json, trajectory.csv, plan.npz and figures here"),
    rate: float = typer.Option(200.0, "--rate", help=f"trajectory.csv sample rate, Hz (at most {MAX_RATE_HZ:g})"),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Plan a time-optimal trajectory (refined by default). Exit 0 feasible, 3 infeasible, 2 bad input.

    SCENARIO is a built-in name, a scenario TOML or a TOGT-Planner race file (.yaml)."""
    from morphquad.outputs import OutputDir

    check(0 < rate <= MAX_RATE_HZ, f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {rate:g}")
    opts = planner_options(
        rigid=rigid,
        arm_length=arm_length,
        fast=fast,
        refine_pieces=refine_pieces,
        penalty=penalty.value,
        minco_order=int(minco_order.value),
        clearance_margin=clearance_margin,
        point_gates=point_gates,
    )
    check(max_tilt is None or for_tracking, "--max-tilt applies to a plan made --for-tracking")
    controller = None
    if max_tilt is not None:
        controller = controller_options("improved", max_tilt)
    target = OutputDir(out, expected=PLAN_FILES) if out is not None else None
    from morphquad.scenarios import load_scenario

    sc = load_scenario(scenario, vehicle=vehicle)
    if bound or full_bound:
        from morphquad.planning.reference import require_reference

        require_reference()
    if full_bound and any(w.gate is not None for w in sc.waypoints):
        from morphquad.errors import OptionsError

        raise OptionsError("--full-bound handles ball waypoints only; this scenario has planar gates")
    result, summary = run_plan(
        sc, opts, bound=bound, progress=not json_out, for_tracking=for_tracking, controller=controller
    )
    if full_bound:
        ref = full_reference(sc, result.vehicle, rigid=result.mode == "rigid", progress=not json_out, plan=result)
        summary["full_optimum_s"] = ref["full_optimum_s"]
        summary["full_gap_pct"] = ref["full_gap_pct"]
        summary["full_optimum_status"] = ref["status"]
    if target is not None:
        from morphquad.report.plan_report import write_plan_outputs

        with target as staging:
            write_plan_outputs(result, staging, rate_hz=rate, summary=summary)
    if json_out:
        print_json(summary)
    else:
        print_plan(result)
        with console() as c:
            if "full_optimum_s" in summary:
                gap = summary["full_gap_pct"]
                c.print(
                    f"full-dynamics optimum {summary['full_optimum_s']:.3f} s ({summary['full_optimum_status']}): "
                    + (f"gap {gap:.2f} %" if gap is not None else "not a reference, no gap")
                )
            if "lower_bound_s" in summary:
                c.print(
                    f"point-mass lower bound {summary['lower_bound_s']:.3f} s: gap "
                    f"{summary['optimality_gap_pct']:.1f} %"
                )
            if out is not None:
                c.print(
                    f"outputs written to {out}/ (plan.json, trajectory.csv, plan.npz, plan.mcap for Foxglove, "
                    "interactive_3d.html, figures)"
                )
    if not result.feasible:
        fail(f"plan infeasible: {', '.join(c.name for c in result.violated)} beyond tolerance", EXIT_FAILED)


def run_plan(
    scenario: Any,
    opts: Any,
    *,
    bound: bool = False,
    progress: bool = True,
    for_tracking: bool = False,
    controller: Any = None,
) -> tuple[Any, dict]:
    """Plan ``scenario`` with its vehicle; the ``plan --json`` summary (with the bound if asked)."""
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.planning import Planner
    from morphquad.report.plan_report import plan_summary

    v = load_vehicle(scenario.vehicle)
    with Progress(enabled=progress) as prog:
        if first_run_notice(prog):
            from morphquad.precompile import compile_ahead

            with compile_ahead(True, flight=False, on_progress=prog):
                pass  # the planner's kernels compiled on two cores
        if for_tracking:
            from morphquad.flight.trackable import plan_for_tracking

            result = plan_for_tracking(scenario, v, controller, planner_options=opts, on_progress=prog)
        else:
            result = Planner(opts).plan(scenario, v, on_progress=prog)
        mark_warm()
        summary = plan_summary(result, scenario=scenario, options=opts)
        if bound:
            from morphquad.planning.reference import BoundOptions, point_mass_bound

            prog("point-mass lower bound (IPOPT)")
            b = point_mass_bound(
                scenario, result.vehicle, result.limits, BoundOptions(rigid=opts.rigid, arm_length_m=opts.arm_length_m)
            )
            if b.success:
                summary["lower_bound_s"] = b.lap_time_s
                summary["optimality_gap_pct"] = 100.0 * (result.lap_time_s - b.lap_time_s) / b.lap_time_s
    return result, summary


def _pct(rigid: float, morph: float) -> float:
    return 100.0 * (rigid - morph) / rigid


def _max_bank(result: Any) -> float:
    import math

    # the bank means something where the body z axis lies near the gate's plane (tilt to normal >= 60)
    banks = [
        abs(w.bank_in_plane_deg)
        for w in result.waypoints
        if not math.isnan(w.bank_in_plane_deg) and w.tilt_to_normal_deg >= 60
    ]
    return max(banks, default=float("nan"))


def _level_misfits(scenario: Any, reach_m: float) -> list[str]:
    """The gates a level frame of ``reach_m`` cannot pass (named, with the numbers)."""
    from morphquad.scenarios.crossings import crossings

    out = []
    for c in crossings(scenario):
        if c.is_ball:
            continue
        chord = c.level_chord_m()
        if 2.0 * reach_m > chord:
            out.append(
                f"{c.label} ({c.shape}): the full-arm frame level spans {2 * reach_m:.3f} m, more than the "
                f"opening's widest level chord {chord:.3f} m: it must bank (or contract) there"
            )
    return out


PAPER_FIG2 = {"paper-fig2-a": (14.39, 19.77), "paper-fig2-b": (5.08, 2.23), "paper-fig2-c": (0.2, 0.08)}


@handle_errors
def compare(
    scenario: str = typer.Argument(..., help="built-in scenario name or scenario TOML path"),
    vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle file"),
    fast: bool = typer.Option(False, "--fast", help=FAST_HELP),
    refine_pieces: int = typer.Option(3, "--refine-pieces", help=REFINE_HELP),
    penalty: Penalty = typer.Option(Penalty.alm, "--penalty", help=PENALTY_HELP),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Plan morphing and rigid (arm fixed at its maximum) and compare them (paper Fig. 2)."""
    from morphquad.errors import InputFileError
    from morphquad.scenarios import load_scenario

    common: dict[str, Any] = dict(fast=fast, refine_pieces=refine_pieces, penalty=penalty.value)
    m_opts, r_opts = planner_options(**common), planner_options(rigid=True, **common)
    sc = load_scenario(scenario, vehicle=vehicle)
    morph, m_sum = run_plan(sc, m_opts, progress=not json_out)
    if morph.mode != "morphing":
        raise InputFileError(f"vehicle '{morph.vehicle.name}' is rigid: nothing to compare")
    from morphquad.errors import InfeasibleProblemError

    try:
        rig, r_sum = run_plan(sc, r_opts, progress=not json_out)
    except InfeasibleProblemError as exc:  # the rigid frame cannot pass a gate: that is the answer
        rig, r_sum = None, {"feasible": False, "refused": str(exc)}
    data: dict[str, Any] = {"scenario": morph.scenario_name, "morphing": m_sum, "rigid": r_sum}
    if rig is not None:
        data["lap_time_reduction_pct"] = _pct(rig.lap_time_s, morph.lap_time_s)
        data["path_length_reduction_pct"] = _pct(rig.path_length_m, morph.path_length_m)
    misfits = _level_misfits(sc, morph.vehicle.arm_length_max_m + morph.vehicle.frame_margin_m)
    if misfits:
        data["rigid_level_misfits"] = misfits
    paper = PAPER_FIG2.get(morph.scenario_name)
    if paper:
        data["paper_path_length_reduction_pct"], data["paper_lap_time_reduction_pct"] = paper
    if json_out:
        print_json(data)
    else:
        from rich.table import Table

        t = Table(
            title=f"'{morph.scenario_name}': morphing vs rigid"
            + (f" (arm {rig.arm_length_max_m:.3f} m)" if rig is not None else "")
        )
        for col in ("", "morphing", "rigid", "reduction", "paper"):
            t.add_column(col, justify="right")
        if rig is not None:
            t.add_row(
                "lap time (s)",
                f"{morph.lap_time_s:.3f}",
                f"{rig.lap_time_s:.3f}",
                f"{data['lap_time_reduction_pct']:.2f} %",
                f"{paper[1]:.2f} %" if paper else "-",
            )
            t.add_row(
                "path length (m)",
                f"{morph.path_length_m:.3f}",
                f"{rig.path_length_m:.3f}",
                f"{data['path_length_reduction_pct']:.2f} %",
                f"{paper[0]:.2f} %" if paper else "-",
            )
            t.add_row("feasible", str(morph.feasible), str(rig.feasible), "", "")
            if any(w.shape != "ball" for w in morph.waypoints):
                t.add_row(
                    "shortest arm at a gate (m)",
                    f"{min(w.arm_length_m for w in morph.waypoints):.3f}",
                    f"{min(w.arm_length_m for w in rig.waypoints):.3f}",
                    "",
                    "",
                )
                t.add_row(
                    "largest |bank| in a standing gate (deg)",
                    f"{_max_bank(morph):.0f}",
                    f"{_max_bank(rig):.0f}",
                    "",
                    "",
                )
        else:
            t.add_row("lap time (s)", f"{morph.lap_time_s:.3f}", "impassable", "", "")
        with console() as c:
            c.print(t)
            if rig is None:
                c.print(f"rigid: {r_sum['refused']}")
            for line in data.get("rigid_level_misfits", []):
                c.print(f"rigid: {line}")
    if not morph.feasible or (rig is not None and not rig.feasible):
        fail("a plan is infeasible (see the table)", EXIT_FAILED)


FULL_HELP = (
    "the full-dynamics optimum instead (rigid body, single-rotor thrusts, arm states; CasADi/IPOPT "
    "warm-started from our refined plan; seconds to minutes, with its progress on stderr)"
)


@handle_errors
def bound(
    scenario: str = typer.Argument(..., help="built-in scenario name or scenario TOML path"),
    vehicle: str = typer.Option(None, "--vehicle", help="preset name or vehicle file"),
    rigid: bool = typer.Option(False, "--rigid", help="centre radius with the fixed (maximum) arm"),
    no_thrust_floor: bool = typer.Option(False, "--no-thrust-floor", help="ignore the rotors' minimum thrust"),
    full: bool = typer.Option(False, "--full", help=FULL_HELP),
    intervals: int = typer.Option(
        None, "--intervals", help="with --full: RK4 intervals per segment (2-200; default 16; more: finer, slower)"
    ),
    json_out: bool = typer.Option(False, "--json", help="print exactly one JSON object"),
) -> None:
    """Reference solutions through the same holes (the 'reference' extra): the point-mass lower
    bound, or with --full the full-dynamics optimum, with our plan's gap to it."""
    check(not (full and no_thrust_floor), "--no-thrust-floor applies to the point-mass bound, not to --full")
    check(intervals is None or full, "--intervals applies to --full")
    check(intervals is None or 2 <= intervals <= 200, f"--intervals must be in [2, 200], got {intervals}")
    from morphquad.scenarios import load_scenario

    sc = load_scenario(scenario, vehicle=vehicle)  # bad input answers before CasADi loads
    from morphquad.planning.reference import require_reference

    require_reference()
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.planning.reference import BoundOptions, point_mass_bound

    v = load_vehicle(sc.vehicle)
    if full:
        data = full_reference(sc, v, rigid=rigid, progress=not json_out, intervals=intervals)
        if json_out:
            print_json(data)
        else:
            with console() as c:
                c.print(
                    f"full-dynamics optimum for '{sc.name}' ({v.name}): {data['full_optimum_s']:.3f} s "
                    f"(IPOPT: {data['status']}, {data['iterations']} iterations, {data['wall_time_s']:.0f} s); "
                    f"our plan {data['plan_lap_time_s']:.3f} s, "
                    + (f"gap {data['full_gap_pct']:.2f} %" if data["full_gap_pct"] is not None else "no gap")
                    + "\n  "
                    + "; ".join(data["assumptions"])
                )
        if not data["success"]:
            fail(f"IPOPT did not converge: {data['status']}", EXIT_FAILED)
        return
    with Progress(enabled=not json_out) as prog:
        prog("point-mass minimum time (IPOPT)")
        b = point_mass_bound(sc, v, sc.limits, BoundOptions(rigid=rigid, use_thrust_floor=not no_thrust_floor))
    data = {
        "scenario": sc.name,
        "vehicle": v.name,
        "lower_bound_s": b.lap_time_s,
        "path_length_m": b.path_length_m,
        "segment_times_s": b.segment_times_s,
        "status": b.status,
        "success": b.success,
        "wall_time_s": b.wall_time_s,
        "assumptions": list(b.assumptions),
    }
    if json_out:
        print_json(data)
    else:
        with console() as c:
            c.print(
                f"point-mass minimum time for '{sc.name}' ({v.name}): {b.lap_time_s:.3f} s, "
                f"{b.path_length_m:.2f} m, IPOPT: {b.status}, {b.wall_time_s:.2f} s\n  " + "; ".join(b.assumptions)
            )
    if not b.success:
        fail(f"IPOPT did not converge: {b.status}", EXIT_FAILED)


FULL_PROGRESS_EVERY = 10
"""Off a terminal, ``bound --full`` logs every this many IPOPT iterations (and the first)."""
FULL_PROGRESS_SECONDS = 5.0
"""... and at least every this many seconds of solving."""


def full_progress(prog: Progress) -> Any:
    """An ``on_progress`` callback for the full-dynamics reference that feeds ``prog``: every
    iteration on a terminal, otherwise a line every few iterations or seconds."""
    last = {"t": -1e9}

    def report(p: Any) -> None:
        due = p.iteration % FULL_PROGRESS_EVERY == 0 or p.elapsed_s - last["t"] >= FULL_PROGRESS_SECONDS
        if prog.tty or due:
            last["t"] = p.elapsed_s
            prog(
                f"full-dynamics optimum (IPOPT, {p.phase}): iteration {p.iteration}, lap {p.lap_time_s:.3f} s, "
                f"constraint violation {p.constraint_violation:.1e}, {p.elapsed_s:.0f} s"
            )

    return report


def full_reference(
    scenario: Any, vehicle: Any, *, rigid: bool, progress: bool, plan: Any = None, intervals: int | None = None
) -> dict:
    """The full-dynamics optimum of ``scenario`` warm-started from ``plan`` (planned here if None),
    with ``intervals`` RK4 intervals per segment (None: the default)."""
    import dataclasses

    from morphquad.planning import Planner, PlannerOptions
    from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum

    with Progress(enabled=progress) as prog:
        if plan is None:
            prog("planning the warm start")
            first_run_notice(prog)
            plan = Planner(PlannerOptions(rigid=rigid)).plan(scenario, vehicle, on_progress=prog)
            mark_warm()
        prog("full-dynamics optimum (IPOPT): building the NLP")
        opts = FullBoundOptions(rigid=rigid or plan.mode == "rigid")
        if intervals is not None:
            opts = dataclasses.replace(opts, intervals_per_segment=intervals)
        r = full_dynamics_optimum(scenario, vehicle, plan, options=opts, on_progress=full_progress(prog))
    return {
        "scenario": scenario.name,
        "vehicle": vehicle.name,
        "full_optimum_s": r.lap_time_s,
        "plan_lap_time_s": plan.lap_time_s,
        # no gap to a solve that is not a reference (IPOPT failed, or slower than our plan)
        "full_gap_pct": 100.0 * (plan.lap_time_s - r.lap_time_s) / r.lap_time_s if r.success else None,
        "segment_times_s": r.segment_times_s,
        "status": r.status,
        "success": r.success,
        "iterations": r.iterations,
        "wall_time_s": r.wall_time_s,
        "assumptions": list(r.assumptions),
    }


@handle_errors
def scenarios() -> None:
    """List the built-in scenarios."""
    from rich.table import Table

    from morphquad.scenarios import describe_builtins

    t = Table(title="built-in scenarios")
    t.add_column("name")
    t.add_column("description")
    for name, desc in describe_builtins():
        t.add_row(name, desc)
    with console() as c:
        c.print(t)
