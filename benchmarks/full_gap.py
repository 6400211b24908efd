"""Gap of our refined plans to the full-dynamics optimum (``morphquad bound --full``).

Run: ``python benchmarks/full_gap.py [--cases fig2,seven-stage,split-s,random] [--only NAMES] [--intervals 16]
[--whole-process]`` (needs the ``reference`` extra; minutes: IPOPT on the full rigid-body model).

Per case: our default (refined) plan's lap time and wall time, the full-dynamics optimum
warm-started from it, the gap ``(plan - full) / full``, IPOPT's status and time, and the
point-mass bound for comparison.  ``--whole-process`` also times the command a user runs,
``morphquad bound --full split-s --json`` (a fresh process: imports, the plan from the kernel
cache, the NLP and IPOPT), once, after the cases above.  The full optimum lets the four rotor thrusts step from
RK4 interval to interval (no rotor dynamics, as CPC), which a smooth polynomial cannot.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from _cli import morphquad_command
from _results import Run, col

from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.reference import BoundOptions, FullBoundOptions, full_dynamics_optimum, point_mass_bound
from morphquad.scenarios.random import scenario_or_random_track

CPC_REPORTED_S = 17.56  # CPC's Split-S lap (Foehn et al., Science Robotics 2021)

GROUPS = {
    "fig2": [(f"paper-fig2-{c}", "morphing", rigid) for c in "abc" for rigid in (False, True)],
    "seven-stage": [("paper-fig3-seven-stage", "morphing", False)],
    "split-s": [("split-s", "cpc", True)],
    "random": [(f"random-{seed}", "morphing", False) for seed in range(1, 9)],
}


def whole_process() -> dict:
    """One wall time of ``morphquad bound --full split-s --json`` in a fresh process, and its answer."""
    cmd = [*morphquad_command(), "bound", "split-s", "--full", "--json"]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    data = json.loads(out.stdout) if out.returncode == 0 else {}
    row = {
        "command": "morphquad bound --full split-s --json",
        "exit_code": out.returncode,
        "wall_s": wall,
        "full_lap_s": data.get("full_optimum_s"),
        "iterations": data.get("iterations"),
        "ipopt_wall_s": data.get("wall_time_s"),
        "vs_cpc_percent": 100.0 * (data["full_optimum_s"] - CPC_REPORTED_S) / CPC_REPORTED_S if data else None,
    }
    print(f"whole process: {wall:.1f} s, exit {out.returncode}", file=sys.stderr, flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cases", default="fig2,seven-stage,split-s", help=f"comma list of {sorted(GROUPS)}")
    ap.add_argument("--intervals", type=int, default=16, help="RK4 intervals per segment")
    ap.add_argument("--only", default=None, help="comma list of scenario names within the groups")
    ap.add_argument(
        "--barrier",
        default=",".join(FullBoundOptions().barrier_updates),
        help="IPOPT's barrier updates tried in turn (FullBoundOptions.barrier_updates)",
    )
    ap.add_argument("--whole-process", action="store_true", help="also time `morphquad bound --full split-s --json`")
    a = ap.parse_args()
    run = Run("full_gap", "Gap of the refined plans to the full-dynamics optimum", __doc__)
    rows = []
    for group in a.cases.split(","):
        for name, veh, rigid in GROUPS[group]:
            if a.only and name not in a.only.split(","):
                continue
            sc, v = scenario_or_random_track(name), get_preset(veh)
            t0 = time.perf_counter()
            plan = Planner(PlannerOptions(rigid=rigid)).plan(sc, v)
            t_plan = time.perf_counter() - t0
            full = full_dynamics_optimum(
                sc,
                v,
                plan,
                options=FullBoundOptions(
                    rigid=rigid, intervals_per_segment=a.intervals, barrier_updates=tuple(a.barrier.split(","))
                ),
            )
            pm = point_mass_bound(sc, v, options=BoundOptions(rigid=rigid))
            gap = 100.0 * (plan.lap_time_s - full.lap_time_s) / full.lap_time_s
            rows.append(
                {
                    "scenario": name,
                    "mode": "rigid" if rigid else "morphing",
                    "plan_lap_s": plan.lap_time_s,
                    "plan_wall_s": t_plan,
                    "full_lap_s": full.lap_time_s,
                    "full_success": full.success,
                    "gap_percent": gap if full.success else None,
                    "ipopt_status": full.status,
                    "ipopt_wall_s": full.wall_time_s,
                    "ipopt_iterations": full.iterations,
                    "point_mass_lap_s": pm.lap_time_s,
                }
            )
            print(f"{name} {'rigid' if rigid else 'morphing'}: gap {gap:.1f} %", file=sys.stderr, flush=True)
    run.table(
        f"Refined plan vs the full-dynamics optimum warm-started from it ({a.intervals} RK4 intervals per segment)",
        [
            col("scenario"),
            col("mode"),
            col("plan_lap_s", "plan (s)", ".3f"),
            col("plan_wall_s", "plan wall (s)", ".2f"),
            col("full_lap_s", "full optimum (s)", ".3f"),
            col("gap_percent", "gap (%)", ".1f"),
            col("ipopt_status", "IPOPT"),
            col("ipopt_wall_s", "IPOPT (s)", ".0f"),
            col("ipopt_iterations", "iterations"),
            col("point_mass_lap_s", "point mass (s)", ".3f"),
        ],
        rows,
        note="`-` in the gap column: IPOPT did not converge, so its lap is not a reference.",
    )
    whole = whole_process() if a.whole_process else None
    if whole is not None:
        run.table(
            "The command, whole process (CLI defaults: 16 intervals/segment)",
            [
                col("command"),
                col("exit_code", "exit"),
                col("wall_s", "wall (s)", ".1f"),
                col("ipopt_wall_s", "reference (s)", ".1f"),
                col("iterations", "iterations"),
                col("full_lap_s", "lap (s)", ".3f"),
                col("vs_cpc_percent", "vs CPC 17.56 s (%)", "+.2f"),
            ],
            [whole],
            note="reference (s): the plan's warm start excluded (NLP build + IPOPT), as the command reports it.",
        )
    if whole is not None and whole["full_lap_s"] is not None:
        run.headline(
            "Split-S `bound --full`, whole process (lap)",
            f"{whole['wall_s']:.0f} s ({whole['full_lap_s']:.3f} s)",
            peer=f"CPC {CPC_REPORTED_S:.2f} s (reported lap)",
            ratio=whole["full_lap_s"] / CPC_REPORTED_S,
        )
    run.print()
    run.write()


if __name__ == "__main__":
    main()
