"""Controller benchmark: step times per loop and both together, simulation speed with the estimator on
(mocap, onboard) and off (ideal sensors) in the same run, and the tracking metrics of the demo flight
(seven-stage, refined controller-limited plan) for the paper controller and the improved one.

Run: ``python benchmarks/track.py [--runs 3] [--scenario paper-fig3-seven-stage]``.
"""

from __future__ import annotations

import argparse
import math
import statistics

from _results import Run, col, ratio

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
    run = Run("track", "Dual-loop MPC: step times and tracking", __doc__)
    v = get_preset("morphing")
    plan = plan_for_tracking(load_scenario(args.scenario), v)
    print(
        f"plan: {plan.scenario_name}, lap {plan.lap_time_s:.3f} s, feasible {plan.feasible}, "
        f"limits {plan.limits.describe()}"
    )
    fly_plan(plan, FlightOptions(), duration_s=0.5)  # warm the kernels
    cases = [
        ("morphquad", "improved", "ideal"),
        ("morphquad", "improved", "mocap"),
        ("morphquad", "improved", "onboard"),
        ("morphquad", "paper", "ideal"),
        ("morphquad", "paper+preview", "ideal"),
    ]
    if rotorpy_available():
        cases += [("rotorpy", "improved", "mocap")]
    rows = []
    for plant, kind, sensors in cases:
        runs = args.runs if plant == "morphquad" else 1
        copts = ControllerOptions(kind=kind.split("+")[0], preview=True if kind.endswith("+preview") else None)
        flown = [
            fly_plan(plan, FlightOptions(controller=copts, seed=s, plant=plant, sensors=sensors)).metrics
            for s in range(runs)
        ]

        def med(f, flown=flown):
            return statistics.median(f(m) for m in flown)

        us = lambda key: med(lambda m: m.controller_step_us[key])
        rows.append(
            {
                "plant": plant,
                "controller": kind,
                "sensors": sensors,
                "outer_us": f"{us('outer_median'):.0f}/{us('outer_p99'):.0f}",
                "inner_us": f"{us('inner_median'):.0f}/{us('inner_p99'):.0f}",
                "both_us": f"{us('median'):.0f}/{us('p99'):.0f}",
                "step_us": {k: us(k) for k in flown[0].controller_step_us},
                "real_time_factor": med(lambda m: m.flight_time_s / m.sim_wall_time_s),
                "rmse_m": med(lambda m: m.position_rmse_m),
                "rmse_settled_m": med(lambda m: m.position_rmse_settled_m),
                "max_error_m": med(lambda m: m.position_max_error_m),
                "estimation_rmse_m": med(lambda m: m.estimation_position_rmse_m),
                "saturation": med(lambda m: m.rotor_saturation_fraction),
                "fallbacks": med(lambda m: m.qp_fallbacks),
                "max_tilt_deg": med(lambda m: math.degrees(m.max_tilt_rad)),
                "min_clearance_m": med(lambda m: min(g.clearance_m for g in m.gates)),
                "gates": f"{med(lambda m: sum(g.clearance_m > 0 for g in m.gates)):.0f}/{len(plan.waypoints)}",
                "seeds": runs,
            }
        )
    run.data["plan"] = {"scenario": plan.scenario_name, "lap_s": plan.lap_time_s, "feasible": plan.feasible}
    run.table(
        f"Dual-loop MPC on {plan.scenario_name} (lap {plan.lap_time_s:.3f} s), median over seeds "
        f"({args.runs}; RotorPy: seed 0)",
        [
            col("plant"),
            col("controller"),
            col("sensors"),
            col("outer_us", "outer us (med/p99)"),
            col("inner_us", "inner us (med/p99)"),
            col("both_us", "outer+inner us (med/p99)"),
            col("real_time_factor", "x real time", ".1f"),
            col("rmse_m", "RMSE (cm)", ".2f", 100),
            col("rmse_settled_m", "RMSE >0.5 s (cm)", ".2f", 100),
            col("max_error_m", "max err (cm)", ".2f", 100),
            col("estimation_rmse_m", "est. err (mm)", ".2f", 1e3),
            col("saturation", "sat (%)", ".1f", 100),
            col("fallbacks", "fallbacks", ".0f"),
            col("max_tilt_deg", "max tilt (deg)", ".1f"),
            col("min_clearance_m", "min clearance (mm)", ".2f", 1e3),
            col("gates"),
        ],
        rows,
        note="Published peers (SPEC-NOTES, not this run): DAQP 5-9 us per outer QP; acados NMPC 240 us/step (C); "
        "CasADi+IPOPT 5 ms/step.",
    )
    off = next(r for r in rows if r["controller"] == "improved" and r["sensors"] == "ideal")["real_time_factor"]
    run.table(
        "Simulation speed with the estimator on / off (improved controller)",
        [
            col("sensors"),
            col("real_time_factor", "x real time, estimator on", ".1f"),
            col("ideal_real_time_factor", "x real time, ideal sensors", ".1f"),
            ratio("ratio", "on / off", ours="real_time_factor", peer="ideal_real_time_factor", fmt=".2f"),
        ],
        [
            {**r, "ideal_real_time_factor": off, "ratio": r["real_time_factor"] / off}
            for r in rows
            if r["plant"] == "morphquad" and r["controller"] == "improved" and r["sensors"] != "ideal"
        ],
    )
    mocap = next(r for r in rows if r["controller"] == "improved" and r["sensors"] == "mocap")
    run.headline(
        f"Demo flight ({plan.scenario_name}, mocap + ESKF): RMSE after 0.5 s",
        f"{100 * mocap['rmse_settled_m']:.2f} cm",
    )
    run.headline("Dual-loop MPC step, outer + inner (median / p99)", f"{mocap['both_us']} us")
    run.print()
    run.write()


if __name__ == "__main__":
    main()
