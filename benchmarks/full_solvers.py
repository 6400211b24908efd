"""Solver choices for the full-dynamics reference (``morphquad bound --full``), on one case.

Run: ``python benchmarks/full_solvers.py [--case split-s] [--variants ipopt,fatrop,...] [--jit]``
(needs the ``reference`` extra; tens of minutes for all variants on 2 cores).

Every variant solves the NLP of :mod:`morphquad.planning.reference.full_problem` (stage order,
one SX stage function mapped over the intervals) from the same warm start, the refined plan
``morphquad plan`` makes; ``ipopt`` is the library's setting (IPOPT, MUMPS, exact Hessian, the
adaptive barrier update, MX graph, 16 intervals per segment).  The others change one thing:
IPOPT's linear solver (SPRAL, the other one the CasADi wheel ships), its Hessian
(limited-memory), its barrier update (monotone), a warm-start setting (small initial barrier),
the graph (``expand``: one SX graph of the whole NLP), the solver (``fatrop``,
structure-exploiting, the stage structure detected), the number of intervals, a solve at fewer
intervals refined to more, and (``--jit``) the derivatives compiled to C by the machine's gcc.
Each variant is solved once, without the library's retry with the other barrier update.
Columns: set-up (NLP build, CasADi's derivative generation, compilation), solve wall and CPU
time (CPU time is less sensitive to the other jobs on a shared machine), iterations, the lap,
the solver's status.
"""

from __future__ import annotations

import argparse
import sys
import time

import casadi as ca
import numpy as np
from _results import Run, col

from morphquad.model.vehicle_file import load_vehicle
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.reference.full_bound import FullBoundOptions, _spec
from morphquad.planning.reference.full_problem import build_nlp
from morphquad.planning.reference.full_solve import SolverSettings, solver_options
from morphquad.planning.reference.full_warm import guess_from_plan, refine_guess
from morphquad.scenarios.random import scenario_or_random_track

BASE = FullBoundOptions(rigid=True)
JIT = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"]}}

# name -> (description, intervals per segment, solver, nlpsol option changes, IPOPT/fatrop option changes, coarse K)
VARIANTS = {
    "ipopt": ("library default: IPOPT + MUMPS, exact Hessian, adaptive barrier, MX map", 16, "ipopt", {}, {}, None),
    "ipopt-spral": ("linear solver SPRAL", 16, "ipopt", {}, {"linear_solver": "spral"}, None),
    "ipopt-lbfgs": ("limited-memory Hessian", 16, "ipopt", {}, {"hessian_approximation": "limited-memory"}, None),
    "ipopt-monotone": ("monotone barrier update (IPOPT's default)", 16, "ipopt", {}, {"mu_strategy": "monotone"}, None),
    "ipopt-mu-small": (
        "warm-start barrier (mu_init 1e-4, warm_start_init_point)",
        16,
        "ipopt",
        {},
        {"mu_init": 1e-4, "warm_start_init_point": "yes"},
        None,
    ),
    "ipopt-expand": ("expand=True: one SX graph", 16, "ipopt", {"expand": True}, {}, None),
    "fatrop": ("fatrop, stage structure detected, MX map", 16, "fatrop", {}, {}, None),
    "fatrop-expand": ("fatrop, expand=True", 16, "fatrop", {"expand": True}, {}, None),
    "ipopt-K8": ("8 intervals/segment", 8, "ipopt", {}, {}, None),
    "ipopt-K24": ("24 intervals/segment", 24, "ipopt", {}, {}, None),
    "ipopt-K32": ("32 intervals/segment", 32, "ipopt", {}, {}, None),
    "ipopt-K48": ("48 intervals/segment", 48, "ipopt", {}, {}, None),
    "coarse-8-16": ("8 intervals/segment first, refined to 16", 16, "ipopt", {}, {}, 8),
    "coarse-16-32": ("16 intervals/segment first, refined to 32", 32, "ipopt", {}, {}, 16),
}
JIT_VARIANT = {"ipopt-jit": ("derivatives compiled by gcc -O1 (jit)", 16, "ipopt", JIT, {}, None)}


def _options(solver: str, nlp, extra: dict, inner: dict) -> dict:
    settings = SolverSettings(
        max_iterations=BASE.max_iterations, tolerance=BASE.tolerance, mu_strategy=BASE.barrier_updates[0]
    )
    base = solver_options(settings)
    if solver == "ipopt":
        return {**base, **extra, "ipopt": {**base["ipopt"], **inner}}
    fatrop = {"print_level": 0, "max_iter": BASE.max_iterations, "tol": BASE.tolerance, **inner}
    return {
        "print_time": False,
        "error_on_fail": False,
        "structure_detection": "auto",
        "equality": nlp.equality,
        "fatrop": fatrop,
        **extra,
    }


def _solve(spec, nlp, solver: str, extra: dict, inner: dict, guess: np.ndarray):
    t0 = time.perf_counter()
    s = ca.nlpsol("full_bound", solver, nlp.problem, _options(solver, nlp, extra, inner))
    setup = time.perf_counter() - t0
    w0, c0 = time.perf_counter(), time.process_time()
    res = s(x0=guess, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    st = s.stats()
    states, controls = nlp.unpack(np.asarray(res["x"], dtype=float))
    lap = float(states[: -1 : spec.intervals_per_segment, nlp.layout.segment_time].sum())
    return setup, wall, cpu, int(st.get("iter_count", 0)), lap, str(st.get("return_status")), states, controls


def run_variant(name: str, entry, sc, v, plan) -> dict:
    import dataclasses

    desc, k_int, solver, extra, inner, coarse = entry
    t0 = time.perf_counter()
    spec = _spec(sc, v, sc.limits, dataclasses.replace(BASE, intervals_per_segment=coarse or k_int))
    nlp = build_nlp(ca, spec)
    states, controls = guess_from_plan(spec, nlp.layout, plan)
    build = time.perf_counter() - t0
    setup = wall = cpu = 0.0
    iters = 0
    if coarse is not None:
        s0, w, c, it, _, _, states, controls = _solve(spec, nlp, solver, extra, inner, nlp.pack(states, controls))
        setup, wall, cpu, iters = s0, w, c, it
        states, controls = refine_guess(states, controls, nlp.layout, coarse, k_int)
        t1 = time.perf_counter()
        spec = _spec(sc, v, sc.limits, dataclasses.replace(BASE, intervals_per_segment=k_int))
        nlp = build_nlp(ca, spec)
        build += time.perf_counter() - t1
    s0, w, c, it, lap, status, _, _ = _solve(spec, nlp, solver, extra, inner, nlp.pack(states, controls))
    row = {
        "variant": name,
        "description": desc,
        "intervals": k_int,
        "setup_s": build + setup + s0,
        "solve_wall_s": wall + w,
        "solve_cpu_s": cpu + c,
        "iterations": iters + it,
        "lap_s": lap,
        "status": status,
    }
    print(f"{name}: lap {lap:.4f} s, {iters + it} iterations, {wall + w:.1f} s ({status})", file=sys.stderr, flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--case", default="split-s", help="a built-in scenario with ball waypoints (its own vehicle)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma list of {sorted(VARIANTS | JIT_VARIANT)}")
    ap.add_argument("--jit", action="store_true", help="also the gcc-compiled derivatives (minutes of compiling)")
    a = ap.parse_args()
    table = {**VARIANTS, **JIT_VARIANT}
    names = a.variants.split(",") + (list(JIT_VARIANT) if a.jit else [])
    unknown = [n for n in names if n not in table]
    if unknown:
        ap.error(f"unknown variants {unknown}")
    run = Run("full_solvers", "Solver choices for the full-dynamics reference", __doc__)
    sc = scenario_or_random_track(a.case)
    v = load_vehicle(sc.vehicle)
    t0 = time.perf_counter()
    plan = Planner(PlannerOptions(rigid=True)).plan(sc, v)
    run.data["plan"] = {"lap_s": plan.lap_time_s, "wall_s": time.perf_counter() - t0}
    rows = [run_variant(n, table[n], sc, v, plan) for n in names]
    run.table(
        f"{a.case} ({v.name}), warm-started from the refined plan ({plan.lap_time_s:.3f} s)",
        [
            col("variant"),
            col("description"),
            col("intervals", "intervals/segment"),
            col("setup_s", "set-up (s)", ".1f"),
            col("solve_wall_s", "solve wall (s)", ".1f"),
            col("solve_cpu_s", "solve CPU (s)", ".1f"),
            col("iterations"),
            col("lap_s", "lap (s)", ".4f"),
            col("status"),
        ],
        rows,
        note="Load is recorded in the provenance; compare CPU times and iteration counts across rows of one run.",
    )
    run.print()
    run.write()


if __name__ == "__main__":
    main()
