"""Robustness matrix: flight conditions x scenarios x seeds, each flight what ``morphquad track
SCENARIO`` flies with the condition's flags.

Run: ``python benchmarks/robustness.py [--seeds 3] [--jobs 2] [--scenarios ...] [--conditions ...]
[--extras] [--out FILE] [--set OPTION=VALUE ...]``; ``--report`` only prints the table of what
``--out`` holds.

Every flight goes through :func:`morphquad.flight.conditions.fly_condition`, i.e. the CLI's
:func:`~morphquad.flight.procedure.track_scenario`: a 1.5 s hover at the start (the steady push it
measures is planned for), the refined trackable plan with the controller's default bounds, the lap
with the improved dual-loop MPC on the estimator, the scenario's own vehicle.  The default
conditions are the matrix (:data:`~morphquad.flight.conditions.CONDITIONS`: single changes use
ideal sensors so each shows its own effect; RotorPy's aerodynamics are flown without an
identification flight; ``all at once`` combines mocap sensors, the aerodynamics and a 10 % lighter
plant).  ``--extras`` adds the variants of :data:`~morphquad.flight.conditions.EXTRA_CONDITIONS` on
the scenarios they concern (mocap in the aerodynamics on the seven-stage corridor and the random
tracks, the one-shot plan, an identification lap first, the paper's controller on the Fig. 2 hops).

Incremental and resumable: each finished flight is appended to ``--out`` (JSON lines, default
``benchmarks/results/robustness-flights.jsonl``, not committed) as it ends, and a flight already
there (same scenario, condition, seed and ``--set`` overrides) is not flown again; run a subset with
``--scenarios`` and ``--conditions``.  The last step writes the summary of the flights asked for
(per cell: seeds passing every gate, RMSE after 0.5 s median / worst, attitude RMSE, smallest
clearance, saturation, QP fallbacks, divergences, the plan's and the flown lap; per timed scenario:
the plan's lap over the full-limit time-optimal plan's, ``morphquad plan SCENARIO``) through
``benchmarks/_results.py`` (``robustness.json``; ``robustness-study.json`` with ``--set``).  The
targets a cell is held to: every gate in every seed, no divergence, no QP fallback, RMSE after
0.5 s <= 2 cm with motion capture and <= 5 cm otherwise, attitude RMSE <= 0.1 rad.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from _results import Run, col

BUILTINS = (
    "paper-fig2-a",
    "paper-fig2-b",
    "paper-fig2-c",
    "paper-fig3-seven-stage",
    "slot",
    "narrow-multigate",
    "togt-7g-multiprisma",
)
RANDOM = ("random-1", "random-2", "random-3")
SCENARIOS = BUILTINS + RANDOM
FIG2 = ("paper-fig2-a", "paper-fig2-b", "paper-fig2-c")
EXTRAS = {
    "mocap+aero": ("paper-fig3-seven-stage",) + RANDOM,
    "one-shot": SCENARIOS,
    "aero, identified": ("paper-fig3-seven-stage",) + RANDOM,
    "paper": FIG2,
    "paper, refined": FIG2,
}
"""The extra conditions and the scenarios each is flown on."""

RESULTS = Path(__file__).resolve().parent / "results"
MOCAP_RMSE_M, OTHER_RMSE_M, ATTITUDE_RMSE_RAD = 0.02, 0.05, 0.1
"""The matrix's targets: RMSE after 0.5 s with motion capture and elsewhere, attitude RMSE."""


def cell_key(row: dict) -> str:
    """The identity of a flight in the results file."""
    return json.dumps([row["scenario"], row["condition"], row["seed"], row.get("overrides", {})], sort_keys=True)


def run_cell(args: tuple[str, str, int, dict]) -> dict:
    """One flight: (scenario, condition, seed, controller option overrides) -> its numbers."""
    name, cond_name, seed, overrides = args
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from morphquad.control import ControllerOptions
    from morphquad.flight.conditions import condition, fly_condition
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.scenarios.random import scenario_or_random_track

    t0 = time.perf_counter()
    row: dict = {"scenario": name, "condition": cond_name, "seed": seed, "overrides": overrides}
    cond = condition(cond_name)
    try:
        sc = scenario_or_random_track(name)
        ctrl = ControllerOptions(**{"kind": cond.controller, **overrides}) if overrides else None
        done = fly_condition(sc, load_vehicle(sc.vehicle), cond, seed=seed, controller=ctrl)
    except Exception as exc:  # a failed case is a row, never a lost matrix
        row.update(status="error", passed=False, error=f"{type(exc).__name__}: {exc}", wall_s=time.perf_counter() - t0)
        return row
    f = done.flight
    m = f.metrics
    worst = min(m.gates, key=lambda g: g.clearance_m) if m.gates else None
    row.update(
        status=f.status.value,
        passed=f.passed,
        sensors=cond.sensors,
        rmse_settled_m=m.position_rmse_settled_m,
        max_error_m=m.position_max_error_m,
        attitude_rmse_rad=m.attitude_rmse_rad,
        min_clearance_m=worst.clearance_m if worst else float("nan"),
        worst_gate=worst.index + 1 if worst else 0,
        saturation=m.rotor_saturation_fraction,
        fallbacks=m.qp_fallbacks,
        aborted=m.aborted,
        lap_s=done.plan.lap_time_s,
        lap_flown_s=m.lap_flown_s,
        time_scale_min=m.time_scale_min,
        max_tilt_deg=math.degrees(m.max_tilt_rad),
        plan_limits=done.plan.limits.describe(),
        replanned=done.replanned,
        wall_s=time.perf_counter() - t0,
    )
    return row


def time_optimal_lap(name: str) -> float:
    """The full-limit time-optimal lap of a scenario (``morphquad plan SCENARIO``), s."""
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.planning import Planner, PlannerOptions
    from morphquad.scenarios.random import scenario_or_random_track

    sc = scenario_or_random_track(name)
    return float(Planner(PlannerOptions()).plan(sc, load_vehicle(sc.vehicle)).lap_time_s)


def load_rows(path: Path) -> dict[str, dict]:
    """The flights already in the results file (the last one of each key)."""
    rows: dict[str, dict] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                rows[cell_key(r)] = r
    return rows


def planned_cells(args, overrides: dict) -> list[tuple[str, str, int, dict]]:
    """The flights asked for, longest first (RotorPy flights, then by scenario)."""
    cells = [(s, c, k, overrides) for s in args.scenarios for c in args.conditions for k in range(args.seeds)]
    if args.extras:
        for c, names in EXTRAS.items():
            cells += [(s, c, k, overrides) for s in names if s in args.scenarios for k in range(args.seeds)]
    from morphquad.flight.conditions import condition

    return sorted(cells, key=lambda x: (not condition(x[1]).plant.startswith("rotorpy"), x[0] not in RANDOM))


def summarize(rows: list[dict], laps: dict[str, float]) -> dict:
    """Per cell and per scenario figures, and the targets met (module docstring)."""
    cells = []
    keys = sorted({(r["scenario"], r["condition"]) for r in rows})
    for s, c in keys:
        cell = [r for r in rows if r["scenario"] == s and r["condition"] == c]
        ok = [r for r in cell if r["status"] != "error"]
        rm = [r["rmse_settled_m"] for r in ok]
        limit = MOCAP_RMSE_M if all(r.get("sensors") == "mocap" for r in ok) and ok else OTHER_RMSE_M
        entry = {
            "scenario": s,
            "condition": c,
            "flights": len(cell),
            "passed": sum(bool(r["passed"]) for r in cell),
            "gates": f"{sum(bool(r['passed']) for r in cell)}/{len(cell)}",
            "errors": len(cell) - len(ok),
            "rmse_settled_median_m": statistics.median(rm) if rm else None,
            "rmse_settled_worst_m": max(rm) if rm else None,
            "attitude_rmse_worst_rad": max((r["attitude_rmse_rad"] for r in ok), default=None),
            "min_clearance_m": min((r["min_clearance_m"] for r in ok), default=None),
            "saturation_mean": statistics.mean(r["saturation"] for r in ok) if ok else None,
            "fallbacks": sum(r["fallbacks"] for r in ok),
            "diverged": sum(bool(r["aborted"]) for r in ok),
            "lap_s": statistics.median(r["lap_s"] for r in ok) if ok else None,
            "lap_flown_s": statistics.median(r.get("lap_flown_s", float("nan")) for r in ok) if ok else None,
            "rmse_limit_m": limit,
        }
        entry["lap_over_time_optimal"] = entry["lap_s"] / laps[s] if s in laps and entry["lap_s"] is not None else None
        entry["meets_targets"] = bool(
            ok
            and entry["passed"] == entry["flights"]
            and entry["fallbacks"] == 0
            and entry["diverged"] == 0
            and entry["rmse_settled_worst_m"] <= limit
            and entry["attitude_rmse_worst_rad"] <= ATTITUDE_RMSE_RAD
        )
        cells.append(entry)
    return {
        "flights": len(rows),
        "passed": sum(bool(r["passed"]) for r in rows),
        "cells": cells,
        "cells_meeting_targets": sum(c["meets_targets"] for c in cells),
        "time_optimal_lap_s": laps,
    }


CELL_COLUMNS = [
    col("scenario"),
    col("condition"),
    col("gates", "gates passed"),
    col("rmse_settled_median_m", "RMSE >0.5 s median (cm)", ".2f", 100),
    col("rmse_settled_worst_m", "RMSE >0.5 s worst (cm)", ".2f", 100),
    col("attitude_rmse_worst_rad", "attitude RMSE worst (rad)", ".3f"),
    col("min_clearance_m", "min clearance (mm)", ".1f", 1e3),
    col("saturation_mean", "saturation (%)", ".1f", 100),
    col("fallbacks"),
    col("diverged"),
    col("lap_s", "plan lap (s)", ".2f"),
    col("lap_flown_s", "flown lap (s)", ".2f"),
    col("lap_over_time_optimal", "plan lap / time-optimal", ".3f"),
    col("meets_targets", "every target"),
]


def main() -> None:
    from morphquad.flight.conditions import CONDITIONS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--conditions", nargs="*", default=[c.name for c in CONDITIONS])
    ap.add_argument("--extras", action="store_true", help="also the extra conditions on their scenarios")
    ap.add_argument(
        "--out", type=Path, default=RESULTS / "robustness-flights.jsonl", help="flights, one JSON line each"
    )
    ap.add_argument("--report", action="store_true", help="only summarise what --out holds")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="OPTION=VALUE",
        help="controller option overrides for an A/B study, values as JSON (e.g. gate_weight=1 torque_reserve=0.02)",
    )
    args = ap.parse_args()
    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set takes OPTION=VALUE, got {item!r}")
        overrides[key] = json.loads(value)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = load_rows(args.out)
    wanted = planned_cells(args, overrides)
    todo = [
        c
        for c in wanted
        if cell_key({"scenario": c[0], "condition": c[1], "seed": c[2], "overrides": c[3]}) not in done
    ]
    t0 = time.perf_counter()
    if todo and not args.report:
        print(f"{len(wanted)} flights asked for, {len(wanted) - len(todo)} already in {args.out}, flying {len(todo)}")
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool, args.out.open("a") as out:
            futures = [pool.submit(run_cell, c) for c in todo]
            for i, fut in enumerate(as_completed(futures), 1):
                row = fut.result()
                out.write(json.dumps(row) + "\n")
                out.flush()
                done[cell_key(row)] = row
                print(
                    f"[{i}/{len(todo)} {time.perf_counter() - t0:.0f} s] {row['scenario']} / {row['condition']} / "
                    f"seed {row['seed']}: {row['status']}"
                    + (
                        f", {100 * row['rmse_settled_m']:.2f} cm" if "rmse_settled_m" in row else f" {row.get('error')}"
                    ),
                    flush=True,
                )
    keys = {cell_key({"scenario": c[0], "condition": c[1], "seed": c[2], "overrides": c[3]}) for c in wanted}
    rows = [r for k, r in done.items() if k in keys]
    timing = ("paper-fig3-seven-stage",) + RANDOM
    laps = {s: time_optimal_lap(s) for s in args.scenarios if s in timing}
    summary = summarize(rows, laps)
    # an A/B study (--set) is written beside the default matrix, not over it
    run = Run("robustness-study" if overrides else "robustness", "Robustness matrix", __doc__)
    study = f" {overrides}" if overrides else ""
    run.table(
        f"What track flies{study}: {args.seeds} seeds per cell, {summary['flights']} flights",
        CELL_COLUMNS,
        summary["cells"],
    )
    run.data.update(summary)
    run.data["flights_detail"] = rows
    if not overrides and rows:
        ok = [r for r in rows if r["status"] != "error"]
        run.headline(
            "Robustness matrix (what track flies): flights passing every gate",
            f"{summary['passed']}/{summary['flights']}, cells meeting every target "
            f"{summary['cells_meeting_targets']}/{len(summary['cells'])}, worst RMSE after 0.5 s "
            f"{100 * max(r['rmse_settled_m'] for r in ok):.2f} cm"
            if ok
            else "no flight",
        )
    run.print()
    for r in rows:
        if r["status"] == "error":
            print(f"error in {r['scenario']} / {r['condition']} / seed {r['seed']}: {r['error']}")
    run.write()


if __name__ == "__main__":
    main()
