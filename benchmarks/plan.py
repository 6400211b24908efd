"""Planner benchmark: median wall time over N runs per built-in scenario and mode, beside the
peer figures of SPEC-NOTES.  Run: ``python benchmarks/plan.py [--runs 5] [--quick]``.

Columns: wall time (median over runs, after one warm-up run that pays numba's cache load),
iterations, lap time, path length, worst relative excess over all constraints, the smallest
share of the allowed ball radius used at a waypoint, and the verdict.
"""

from __future__ import annotations

import argparse
import statistics
import time

from _results import Run, col

from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.reference import BoundOptions, point_mass_bound, reference_available
from morphquad.scenarios import load_scenario

CASES = [
    # scenario, vehicle, rigid, two_stage, peer note
    ("paper-fig2-a", "morphing", False, False, "paper: -19.77 % time vs rigid"),
    ("paper-fig2-a", "morphing", True, False, ""),
    ("paper-fig2-b", "morphing", False, False, "paper: -2.23 % time vs rigid"),
    ("paper-fig2-b", "morphing", True, False, ""),
    ("paper-fig2-c", "morphing", False, False, "paper: -0.08 % time vs rigid"),
    ("paper-fig2-c", "morphing", True, False, ""),
    ("paper-fig3-seven-stage", "morphing", False, False, "paper 10.0168 s; point mass 10.04 s"),
    ("paper-fig3-seven-stage", "morphing", False, True, "target <= 11.0 s in <= 300 ms"),
    ("split-s", "cpc", True, False, "TOGT one-shot 22.0 s / 97 ms; GCOPTER-style 20.5 s / 34-41 ms"),
    ("split-s", "cpc", True, True, "TOGT two-stage 17.92 s / 6-7 s; CPC 17.56 s"),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="one-shot cases only")
    args = ap.parse_args()
    run = Run("plan", "Planner on the built-in scenarios", __doc__)
    timed = []
    for name, vname, rigid, two, note in CASES:
        if args.quick and two:
            continue
        sc = load_scenario(name)
        v = get_preset(vname)
        planner = Planner(PlannerOptions(rigid=rigid, two_stage=two))
        planner.plan(sc, v)  # warm-up
        walls, res = [], None
        for _ in range(args.runs):
            t0 = time.perf_counter()
            res = planner.plan(sc, v)
            walls.append(time.perf_counter() - t0)
        timed.append((sc, v, rigid, two, note, res, walls))
    # the bounds afterwards: IPOPT runs just before a timing slowed its first runs by up to 1.7x
    rows = []
    for sc, v, rigid, two, note, res, walls in timed:
        bound = gap = None
        if reference_available():
            b = point_mass_bound(sc, v, res.limits, BoundOptions(rigid=rigid))
            if b.success:
                bound, gap = b.lap_time_s, 100 * (res.lap_time_s / b.lap_time_s - 1)
        rows.append(
            {
                "scenario": sc.name,
                "mode": res.mode,
                "stages": "two" if two else "one",
                "wall_s": statistics.median(walls),
                "all_wall_s": walls,
                "iterations": res.iterations,
                "lap_s": res.lap_time_s,
                "path_length_m": res.path_length_m,
                "worst_relative_excess": max(c.relative_excess for c in res.checks if c.name != "gate_clearance"),
                "min_ball_use": min(w.radius_used_fraction for w in res.waypoints),
                "feasible": res.feasible,
                "point_mass_bound_s": bound,
                "gap_percent": gap,
                "published": note,
            }
        )
    run.table(
        f"Planner call, median of {args.runs} runs after one warm-up",
        [
            col("scenario"),
            col("mode"),
            col("stages"),
            col("wall_s", "wall (ms)", ".0f", 1e3),
            col("iterations", "iters"),
            col("lap_s", "lap (s)", ".3f"),
            col("path_length_m", "length (m)", ".2f"),
            col("worst_relative_excess", "worst rel. excess", "+.4f"),
            col("min_ball_use", "min ball use (%)", ".0f", 100),
            col("feasible"),
            col("point_mass_bound_s", "point-mass bound (s)", ".3f"),
            col("gap_percent", "gap to bound (%)", ".1f"),
            col("published", "published figures (not this run)"),
        ],
        rows,
        note="The point-mass bound needs the `reference` extra (CasADi); `-` without it.",
    )
    for r in rows:
        if r["scenario"] == "paper-fig3-seven-stage" and r["stages"] == "two" and r["point_mass_bound_s"]:
            run.headline(
                "Seven-stage corridor, refined plan: lap (planner wall time)",
                f"{r['lap_s']:.2f} s ({r['wall_s']:.2f} s)",
                peer=f"point-mass bound {r['point_mass_bound_s']:.2f} s",
                ratio=r["lap_s"] / r["point_mass_bound_s"],
            )
    run.print()
    run.write()


if __name__ == "__main__":
    main()
