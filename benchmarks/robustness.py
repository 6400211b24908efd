"""Robustness matrix: flight conditions x scenarios x seeds, the improved dual-loop MPC on the estimator.

Run: ``python benchmarks/robustness.py [--seeds 3] [--jobs 2] [--scenarios ...] [--conditions ...]
[--set OPTION=VALUE ...]`` (``--set`` overrides controller options for an A/B study).

Every flight follows the same procedure (:func:`morphquad.flight.conditions.fly_condition`): for a
RotorPy plant with aerodynamics, one identification flight first (drag and lift fitted from its log,
the workflow of ``morphquad identify drag``); then a 1.5 s hover at the start (the steady push it
measures is planned for); then the trackable plan (one-shot unless the condition says refined) and
the lap.  Single changes use ideal sensors so each shows its own effect; ``all at once`` combines
mocap sensors, RotorPy aerodynamics and a 10 % lighter plant.

Per cell: gates passed (seeds passing every gate / seeds), position RMSE after 0.5 s (median and
worst seed), the smallest flown clearance, rotor saturation (share of inner steps), QP fallbacks,
divergences, and the plan's lap time.  The scenarios are the built-ins flown by the morphing vehicle
(Split-S is the rigid ``cpc`` comparison track, planned with a turning heading the yaw-0 controller
does not fly) and seeded random tracks (5-8 gates within +-8 m, holes 0.15-0.35 m).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from _results import Run, col

SCENARIOS = (
    "paper-fig2-a",
    "paper-fig2-b",
    "paper-fig2-c",
    "paper-fig3-seven-stage",
    "random-1",
    "random-2",
    "random-3",
)


def run_cell(args: tuple[str, str, int, dict]) -> dict:
    """One flight: (scenario, condition, seed, controller option overrides) -> its numbers."""
    name, cond_name, seed, overrides = args
    from morphquad.control import ControllerOptions
    from morphquad.flight.conditions import condition, fly_condition
    from morphquad.model import get_preset
    from morphquad.scenarios.random import scenario_or_random_track

    t0 = time.perf_counter()
    sc = scenario_or_random_track(name)
    try:
        done = fly_condition(
            sc, get_preset("morphing"), condition(cond_name), seed=seed, controller=ControllerOptions(**overrides)
        )
    except Exception as exc:  # a failed case is a row, never a lost matrix
        return {
            "scenario": name,
            "condition": cond_name,
            "seed": seed,
            "passed": False,
            "status": "error",
            "error": f"{type(exc).__name__}: {exc}",
            "rmse_settled_m": float("nan"),
            "min_clearance_m": float("nan"),
            "saturation": float("nan"),
            "fallbacks": 0,
            "aborted": False,
            "lap_s": float("nan"),
            "replanned": False,
            "wall_s": time.perf_counter() - t0,
            "worst_gate": 0,
        }
    m = done.flight.metrics
    return {
        "scenario": name,
        "condition": cond_name,
        "seed": seed,
        "passed": done.flight.passed,
        "status": done.flight.status.value,
        "rmse_settled_m": m.position_rmse_settled_m,
        "min_clearance_m": min((g.clearance_m for g in m.gates), default=float("nan")),
        "saturation": m.rotor_saturation_fraction,
        "fallbacks": m.qp_fallbacks,
        "aborted": m.aborted,
        "lap_s": done.plan.lap_time_s,
        "replanned": done.replanned,
        "wall_s": time.perf_counter() - t0,
        "worst_gate": min(m.gates, key=lambda g: g.clearance_m).index + 1 if m.gates else 0,
    }


def main() -> None:
    from morphquad.flight.conditions import CONDITION_NAMES

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--conditions", nargs="*", default=list(CONDITION_NAMES))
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
    cells = [(s, c, k, overrides) for s in args.scenarios for c in args.conditions for k in range(args.seeds)]
    # an A/B study (--set) is written beside the default matrix, not over it
    run = Run("robustness-study" if overrides else "robustness", "Robustness matrix", __doc__)
    t0 = time.perf_counter()
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # one thread per process (README: performance notes)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(run_cell, cells))
    summary = []
    for s in args.scenarios:
        for c in args.conditions:
            cell = [r for r in rows if r["scenario"] == s and r["condition"] == c]
            rm = [r["rmse_settled_m"] for r in cell]
            summary.append(
                {
                    "scenario": s,
                    "condition": c,
                    "gates_passed": f"{sum(r['passed'] for r in cell)}/{len(cell)}",
                    "rmse_settled_median_m": statistics.median(rm),
                    "rmse_settled_worst_m": max(rm),
                    "min_clearance_m": min(r["min_clearance_m"] for r in cell),
                    "worst_gate": min(cell, key=lambda r: r["min_clearance_m"])["worst_gate"],
                    "saturation": statistics.mean(r["saturation"] for r in cell),
                    "fallbacks": sum(r["fallbacks"] for r in cell),
                    "diverged": sum(r["aborted"] for r in cell),
                    "lap_s": statistics.median(r["lap_s"] for r in cell),
                    "replanned": sum(r["replanned"] for r in cell),
                }
            )
    study = f" {overrides}" if overrides else ""
    run.table(
        f"Improved dual-loop MPC{study}, {args.seeds} seeds per cell ({len(rows)} flights, "
        f"{time.perf_counter() - t0:.0f} s)",
        [
            col("scenario"),
            col("condition"),
            col("gates_passed", "gates passed"),
            col("rmse_settled_median_m", "RMSE >0.5 s median (cm)", ".2f", 100),
            col("rmse_settled_worst_m", "RMSE >0.5 s worst (cm)", ".2f", 100),
            col("min_clearance_m", "min clearance (mm)", ".1f", 1e3),
            col("worst_gate", "worst gate"),
            col("saturation", "saturation (%)", ".1f", 100),
            col("fallbacks"),
            col("diverged"),
            col("lap_s", "lap (s)", ".2f"),
            col("replanned"),
        ],
        summary,
    )
    passed = sum(r["passed"] for r in rows)
    run.data["flights"] = rows
    if not overrides:
        run.headline(
            "Robustness matrix: flights passing every gate",
            f"{passed}/{len(rows)}, worst RMSE {100 * max(r['rmse_settled_m'] for r in rows):.2f} cm",
        )
    run.print()
    for r in rows:
        if r["status"] == "error":
            print(f"error in {r['scenario']} / {r['condition']} / seed {r['seed']}: {r['error']}")
    run.write()


if __name__ == "__main__":
    main()
