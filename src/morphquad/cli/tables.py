"""Tables printed by ``plan``, ``track`` and ``demo`` (rich, markup off: a name such as ``[/]``
prints as written)."""

from __future__ import annotations

import math
from typing import Any

from morphquad.cli.common import console, styled


def print_plan(result: Any) -> None:
    """Tables of a plan: summary, waypoints, dense check."""
    from rich.table import Table

    t = Table(title=f"plan '{(result.scenario_name)}' - {result.mode}, vehicle '{(result.vehicle.name)}'")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    t.add_row("lap time", f"{result.lap_time_s:.3f} s")
    t.add_row("path length", f"{result.path_length_m:.2f} m")
    t.add_row("arm length", f"{result.arm_length_min_m:.3f} .. {result.arm_length_max_m:.3f} m")
    t.add_row(
        "verdict",
        styled("feasible", "green")
        if result.feasible
        else styled("infeasible: " + ", ".join(c.name for c in result.violated), "red"),
    )
    t.add_row("pieces", str(result.trajectory.num_pieces))
    t.add_row("iterations / evaluations", f"{result.iterations} / {result.evaluations}")
    t.add_row("wall time", f"{result.wall_time_s * 1e3:.0f} ms")
    t.add_row("extra limits", (result.limits.describe()))
    if getattr(result, "map_clearance", None) is not None:  # a plan through a map
        t.add_row("map clearance", result.map_clearance.describe())
        s = result.map_stages
        t.add_row(
            "map stages",
            f"index {s.index_s * 1e3:.0f}, grid {s.grid_s * 1e3:.0f}, route {s.route_s * 1e3:.0f}, corridor "
            f"{s.corridor_s * 1e3:.0f}, optimise {s.optimise_s * 1e3:.0f}, verdict {s.verdict_s * 1e3:.0f} ms",
        )
    import math

    model = "centre only (TOGT's point model)" if result.point_gates else "the whole frame"
    w = Table(
        title=f"waypoints and gates ({model}; clearance > 0: passes; tilt of the body z axis to the "
        "gate's normal, bank in the gate's plane)"
    )
    for col in ("#", "shape", "t (s)", "arm (m)", "offset (m)", "tilt (deg)", "bank (deg)", "clearance (mm)"):
        w.add_column(col, justify="right")

    def deg(x: float) -> str:
        return "" if math.isnan(x) else f"{x:.1f}"

    for p in result.waypoints:
        w.add_row(
            (p.label[1:]),
            (p.shape),
            f"{p.time_s:.3f}",
            f"{p.arm_length_m:.4f}",
            f"{p.distance_m:.4f}",
            deg(p.tilt_to_normal_deg),
            deg(p.bank_in_plane_deg),
            f"{p.clearance_m * 1e3:.2f}",
        )
    c = Table(title="dense constraint check (violated when excess > tolerance)")
    for col in ("constraint", "limit", "worst", "excess", "tolerance", "ok"):
        c.add_column(col, justify="right")
    for ch in result.checks:
        c.add_row(
            (ch.name),
            (f"{ch.limit:.4g} {ch.unit}"),
            f"{ch.worst:.4g}",
            f"{ch.excess:+.4g}",
            f"{ch.tolerance:.3g}",
            styled("yes", "green") if ch.satisfied else styled("NO", "red"),
        )
    with console() as out:
        out.print(t)
        out.print(w)
        out.print(c)


def print_flight(result: Any) -> None:
    """Tables of a flight: metrics and the flown clearance per gate."""
    from rich.table import Table

    m = result.metrics
    o = result.options
    t = Table(
        title=f"flight '{(result.plan.scenario_name)}' - {o.controller.kind} dual-loop MPC, sensors "
        f"{(o.sensor_suite.name)}, plant {(o.plant)}: {result.status.value.upper()}"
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
    if getattr(result, "map_clearance", None) is not None:  # a plan through a map
        t.add_row("map clearance (flown)", result.map_clearance.describe())
    t.add_row(
        "lap flown / planned",
        f"{m.lap_flown_s:.2f} / {result.plan.lap_time_s:.2f} s (slowest pace {100 * m.time_scale_min:.0f} %)",
    )
    g = Table(title="flown gate clearance (the frame at the flown attitude and arm; > 0: passed)")
    for col in ("gate", "shape", "t (s)", "offset (mm)", "arm (m)", "bank (deg)", "clearance (mm)", "passed"):
        g.add_column(col, justify="right")
    for x in m.gates:
        label = f"{x.waypoint + 1}" + (f".{x.section + 1}" if x.section else "")
        bank = "" if math.isnan(x.bank_in_plane_deg) else f"{x.bank_in_plane_deg:.0f}"
        g.add_row(
            label,
            (x.shape),
            f"{x.time_s:.3f}",
            f"{1e3 * x.distance_m:.1f}",
            f"{x.arm_length_m:.4f}",
            bank,
            f"{1e3 * x.clearance_m:.2f}",
            styled("yes", "green") if x.clearance_m > 0 else styled("NO", "red"),
        )
    with console() as c:
        c.print(t)
        c.print(g)


def why_failed(result: Any) -> str:
    m = result.metrics
    if m.aborted:
        return f"stopped when the position error passed {result.options.divergence_m:g} m"
    if result.status.value == "collided":
        return "the flown frame hit the map: " + result.map_clearance.describe()
    missed = [f"{g.waypoint + 1}" + (f".{g.section + 1}" if g.section else "") for g in m.gates if g.clearance_m <= 0]
    return f"missed gate(s) {', '.join(map(str, missed))}"
