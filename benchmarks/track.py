"""Controller benchmark: step times per loop and both together, simulation speed, and the tracking
metrics of the demo flight (seven-stage, controller-limited plan, paper disturbance) for the
paper controller and the improved one.  Run: ``python benchmarks/track.py [--runs 3]``.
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
    ap.add_argument("--scenario", default="paper-fig3-seven-stage",
                    help="also try paper-fig2-a, where the paper controller holds")
    args = ap.parse_args()
    v = get_preset("morphing")
    plan = plan_for_tracking(load_scenario(args.scenario), v)
    con = Console(width=200)
    con.print(f"plan: {plan.scenario_name}, lap {plan.lap_time_s:.3f} s, feasible {plan.feasible}, "
              f"limits {plan.limits.describe()}")
    table = Table(title=f"dual-loop MPC on '{plan.scenario_name}' (median over {args.runs} seeds; RotorPy: seed 0)")
    for col in ("plant", "controller", "outer us (med/p99)", "inner us (med/p99)", "outer+inner us (med/p99)",
                "x real time", "pos RMSE cm", "max err cm", "att RMSE rad", "arm RMSE mm", "sat %", "fallbacks",
                "max tilt deg", "min flown clearance mm", "gates passed"):
        table.add_column(col, justify="right")
    cases = [("morphquad", "paper"), ("morphquad", "paper+preview"), ("morphquad", "improved")]
    if rotorpy_available():
        cases += [("rotorpy", "improved"), ("rotorpy-aero", "improved")]
    for plant, kind in cases:
        runs = args.runs if plant == "morphquad" else 1
        copts = ControllerOptions(kind=kind.split("+")[0], preview=True if kind.endswith("+preview") else None)
        rows = [fly_plan(plan, FlightOptions(controller=copts, seed=s, plant=plant)).metrics for s in range(runs)]

        def med(f):
            return statistics.median(f(m) for m in rows)

        table.add_row(
            plant, kind, f"{med(lambda m: m.controller_step_us['outer_median']):.0f}/{med(lambda m: m.controller_step_us['outer_p99']):.0f}",
            f"{med(lambda m: m.controller_step_us['inner_median']):.0f}/{med(lambda m: m.controller_step_us['inner_p99']):.0f}",
            f"{med(lambda m: m.controller_step_us['median']):.0f}/{med(lambda m: m.controller_step_us['p99']):.0f}",
            f"{med(lambda m: m.flight_time_s / m.sim_wall_time_s):.1f}", f"{100 * med(lambda m: m.position_rmse_m):.2f}",
            f"{100 * med(lambda m: m.position_max_error_m):.2f}", f"{med(lambda m: m.attitude_rmse_rad):.4f}",
            f"{1e3 * med(lambda m: m.arm_length_rmse_m):.3f}", f"{100 * med(lambda m: m.rotor_saturation_fraction):.1f}",
            f"{med(lambda m: m.qp_fallbacks):.0f}", f"{med(lambda m: math.degrees(m.max_tilt_rad)):.1f}",
            f"{1e3 * med(lambda m: min(g.clearance_m for g in m.gates)):.2f}",
            f"{med(lambda m: sum(g.clearance_m > 0 for g in m.gates)):.0f}/{len(plan.waypoints)}")
    con.print(table)
    con.print("peers (SPEC-NOTES): DAQP 5-9 us per outer QP; acados NMPC 240 us/step (C); CasADi+IPOPT 5 ms/step; "
              "uzh-rpg data_driven_mpc 0.24 m RMSE at 8 m/s")


if __name__ == "__main__":
    main()
