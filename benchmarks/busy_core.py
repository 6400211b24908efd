"""Planner time with one core held busy by another process.

Run: ``python benchmarks/busy_core.py [--runs 5] [--scenario split-s]``.

Each configuration runs in a fresh warm process (numba cache loaded, one warm-up plan) that
times ``--runs`` refined plans; "busy" starts a pure-Python spinning process first and stops
it after.  Configurations: the default, one thread, and numba's threading layers / OpenMP wait
policies set through the environment.  The figure of merit is busy median / idle one-thread
median (target <= 1.3).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from _results import Run, col, ratio
from rich.console import Console

CHILD = r"""
import json, statistics, sys, time
import numba
from morphquad.model import get_preset
from morphquad.planning import Planner
from morphquad.scenarios import load_scenario
name, veh, runs = sys.argv[1], sys.argv[2], int(sys.argv[3])
sc, v = load_scenario(name), get_preset(veh)
Planner().plan(sc, v)
ts = []
for _ in range(runs):
    t = time.perf_counter(); Planner().plan(sc, v); ts.append(time.perf_counter() - t)
print(json.dumps({"median_s": statistics.median(ts), "all_s": ts, "layer": numba.threading_layer(),
                  "threads": numba.get_num_threads()}))
"""

CONFIGS = {
    "default": {},
    "1 thread": {"NUMBA_NUM_THREADS": "1"},
    "omp passive": {"OMP_WAIT_POLICY": "PASSIVE"},
    "workqueue": {"NUMBA_THREADING_LAYER": "workqueue"},
}


def run(name: str, veh: str, runs: int, env: dict[str, str]) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, name, veh, str(runs)],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--scenario", default="split-s")
    ap.add_argument("--vehicle", default="cpc")
    ap.add_argument("--configs", default=",".join(CONFIGS), help="comma list of " + ", ".join(CONFIGS))
    a = ap.parse_args()
    out = Run("busy_core", "Planner with one core busy", __doc__)
    configs = {k: CONFIGS[k] for k in a.configs.split(",")}
    rows = []
    for busy in (False, True):
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if busy else None
        try:
            for label, env in configs.items():
                r = run(a.scenario, a.vehicle, a.runs, env)
                rows.append((label, busy, r))
                Console(stderr=True).print(f"{label} busy={busy}: {r['median_s']:.3f} s")
        finally:
            if hog is not None:
                hog.kill()
    base = next(r["median_s"] for lab, b, r in rows if lab == "1 thread" and not b)
    table = [
        {
            "configuration": lab,
            "busy": "yes" if b else "no",
            "layer": r["layer"],
            "threads": r["threads"],
            "median_s": r["median_s"],
            "idle_one_thread_s": base,
            "ratio": r["median_s"] / base,
            "all_s": r["all_s"],
        }
        for lab, b, r in rows
    ]
    out.table(
        f"Refined {a.scenario} plan ({a.vehicle}), median of {a.runs} in a fresh warm process per configuration",
        [
            col("configuration"),
            col("busy", "one core busy"),
            col("layer"),
            col("threads"),
            col("median_s", "median (s)", ".3f"),
            col("idle_one_thread_s", "idle, 1 thread (s)", ".3f"),
            ratio("ratio", "ratio to idle 1 thread", ours="median_s", peer="idle_one_thread_s", fmt=".2f"),
            col("all_s", "all runs (s)", ".2f"),
        ],
        table,
        note="Figure of merit: the default configuration with one core busy over the idle one-thread median.",
    )
    busy_default = next((r for r in table if r["configuration"] == "default" and r["busy"] == "yes"), None)
    if busy_default is not None:
        out.headline(
            f"Refined {a.scenario} plan, one core busy",
            f"{busy_default['median_s']:.2f} s",
            peer=f"idle, 1 thread {base:.2f} s (ours)",
            ratio=busy_default["ratio"],
        )
    out.print()
    out.write()


if __name__ == "__main__":
    main()
