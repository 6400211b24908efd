"""The outputs of ``morphquad demo``: the plan's and the flight's files and figures, and a summary
(``summary.json``, ``summary.md``) that records how it was made."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from morphquad.io_utils import atomic_write_text, to_json
from morphquad.report.flight_report import flight_summary, write_flight_outputs
from morphquad.report.plan_report import plan_summary, write_plan_outputs


def summary_markdown(plan: Any, result: Any) -> str:
    """A one-page Markdown summary of a planned and flown scenario."""
    m = result.metrics
    o = result.options
    lines = [
        f"# morphquad demo: {plan.scenario_name}",
        "",
        f"Plan ({plan.mode}, vehicle `{plan.vehicle.name}`, limits: {plan.limits.describe()}): "
        f"lap {plan.lap_time_s:.3f} s, path {plan.path_length_m:.2f} m, arm "
        f"{plan.arm_length_min_m:.3f}-{plan.arm_length_max_m:.3f} m, "
        f"{'feasible' if plan.feasible else 'INFEASIBLE'}, {1e3 * plan.wall_time_s:.0f} ms.",
        "",
        f"Flight ({o.controller.kind} dual-loop MPC on the estimator, sensors `{o.sensor_suite.name}`, disturbance "
        f"{o.disturbance_mps2} m/s^2, initial offset {o.initial_offset_m} m): **{result.status.value}**",
        "",
        "| metric | value |",
        "| --- | --- |",
        f"| position RMSE (after 0.5 s) | {100 * m.position_rmse_m:.2f} cm "
        f"({100 * m.position_rmse_settled_m:.2f} cm) |",
        f"| position max error | {100 * m.position_max_error_m:.2f} cm |",
        f"| attitude RMSE | {m.attitude_rmse_rad:.4f} rad |",
        f"| arm-length RMSE | {1e3 * m.arm_length_rmse_m:.3f} mm |",
        f"| estimation error RMSE (position) | {1e3 * m.estimation_position_rmse_m:.2f} mm |",
        f"| rotor saturation | {100 * m.rotor_saturation_fraction:.1f} % |",
        f"| QP fallbacks | {m.qp_fallbacks} |",
        f"| controller step (outer+inner), median / p99 | {m.controller_step_us['median']:.0f} / "
        f"{m.controller_step_us['p99']:.0f} us |",
        f"| simulated / wall time | {m.flight_time_s:.2f} / {m.sim_wall_time_s:.2f} s |",
        "",
        "| gate | planned clearance (mm) | flown clearance (mm) |",
        "| --- | --- | --- |",
    ]
    for w, g in zip(plan.waypoints, m.gates, strict=True):
        lines.append(f"| {w.index + 1} | {1e3 * w.clearance_m:.2f} | {1e3 * g.clearance_m:.2f} |")
    return "\n".join(lines) + "\n"


def write_demo_outputs(plan: Any, result: Any, scenario: Any, out_dir: str | Path, *, wall_time_s: float) -> None:
    """Write every output of the demo into ``out_dir``."""
    out = Path(out_dir)
    p_sum = plan_summary(plan, scenario=scenario)
    f_sum = flight_summary(result, scenario=scenario)
    write_plan_outputs(plan, out, summary=p_sum)
    write_flight_outputs(result, out, summary=f_sum)
    atomic_write_text(
        out / "summary.json", to_json({"plan": p_sum, "flight": f_sum, "wall_time_s": wall_time_s}) + "\n"
    )
    atomic_write_text(out / "summary.md", summary_markdown(plan, result))
