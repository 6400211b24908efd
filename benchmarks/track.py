"""Controller benchmark: step times per loop and both together, simulation speed with the estimator on
(mocap, onboard) and off (ideal sensors) in the same run, and the tracking metrics of the demo flight
(seven-stage, refined controller-limited plan) for the paper controller and the improved one.

Run: ``python benchmarks/track.py [--runs 3] [--scenario paper-fig3-seven-stage]``.
"""

from __future__ import annotations

import argparse
import math
import statistics

from rich.console import Console
from rich.table import Table

from morphquad.control import ControllerOptions
from morphquad.flight import FlightOptions, fly_plan, plan_for_tracking
from morphquad.model import get_preset
from morphquad.scenarios import load_scenario
from morphquad.sim.rotorpy_plant import rotorpy_available


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--scenario", default="paper-fig3-seven-stage")
    args = ap.parse_args()
    v = get_preset("morphing")
    plan = plan_for_tracking(load_scenario(args.scenario), v)
    con = Console(width=220)
    con.print(
        f"plan: {plan.scenario_name}, lap {plan.lap_time_s:.3f} s, feasible {plan.feasible}, "
        f"limits {plan.limits.describe()}"
    )
    fly_plan(plan, FlightOptions(), duration_s=0.5)  # warm the kernels
    table = Table(title=f"dual-loop MPC on '{plan.scenario_name}' (median over {args.runs} seeds; RotorPy: seed 0)")
    for col in (
        "plant",
        "controller",
        "sensors",
        "outer us (med/p99)",
        "inner us (med/p99)",
        "outer+inner us (med/p99)",
        "x real time",
        "RMSE cm",
        "RMSE >0.5 s cm",
        "max err cm",
        "est. err mm",
        "sat %",
        "fallbacks",
        "max tilt deg",
        "min clearance mm",
        "gates",
    ):
        table.add_column(col, justify="right")
    cases = [
        ("morphquad", "improved", "ideal"),
        ("morphquad", "improved", "mocap"),
        ("morphquad", "improved", "onboard"),
        ("morphquad", "paper", "ideal"),
        ("morphquad", "paper+preview", "ideal"),
    ]
    if rotorpy_available():
        cases += [("rotorpy", "improved", "mocap")]
    speed = {}
    for plant, kind, sensors in cases:
        runs = args.runs if plant == "morphquad" else 1
        copts = ControllerOptions(kind=kind.split("+")[0], preview=True if kind.endswith("+preview") else None)
        rows = [
            fly_plan(plan, FlightOptions(controller=copts, seed=s, plant=plant, sensors=sensors)).metrics
            for s in range(runs)
        ]

        def med(f, rows=rows):
            return statistics.median(f(m) for m in rows)

        us = lambda key: med(lambda m: m.controller_step_us[key])
        rt = med(lambda m: m.flight_time_s / m.sim_wall_time_s)
        speed[(plant, kind, sensors)] = rt
        table.add_row(
            plant,
            kind,
            sensors,
            f"{us('outer_median'):.0f}/{us('outer_p99'):.0f}",
            f"{us('inner_median'):.0f}/{us('inner_p99'):.0f}",
            f"{us('median'):.0f}/{us('p99'):.0f}",
            f"{rt:.1f}",
            f"{100 * med(lambda m: m.position_rmse_m):.2f}",
            f"{100 * med(lambda m: m.position_rmse_settled_m):.2f}",
            f"{100 * med(lambda m: m.position_max_error_m):.2f}",
            f"{1e3 * med(lambda m: m.estimation_position_rmse_m):.2f}",
            f"{100 * med(lambda m: m.rotor_saturation_fraction):.1f}",
            f"{med(lambda m: m.qp_fallbacks):.0f}",
            f"{med(lambda m: math.degrees(m.max_tilt_rad)):.1f}",
            f"{1e3 * med(lambda m: min(g.clearance_m for g in m.gates)):.2f}",
            f"{med(lambda m: sum(g.clearance_m > 0 for g in m.gates)):.0f}/{len(plan.waypoints)}",
        )
    con.print(table)
    off = speed[("morphquad", "improved", "ideal")]
    for sens in ("mocap", "onboard"):
        con.print(
            f"estimator on ({sens}) / off (ideal): {speed[('morphquad', 'improved', sens)]:.1f}x / {off:.1f}x "
            f"real time, ratio {speed[('morphquad', 'improved', sens)] / off:.2f}"
        )
    con.print("peers (SPEC-NOTES): DAQP 5-9 us per outer QP; acados NMPC 240 us/step (C); CasADi+IPOPT 5 ms/step")


if __name__ == "__main__":
    main()
