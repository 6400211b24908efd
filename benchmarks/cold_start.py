"""Cold start: the first ``morphquad demo`` on an empty kernel cache, beside a baseline commit,
and the whole ``morphquad plan split-s --rigid --fast --json`` process beside TOGT's driver.

Run (from the repository; TOGT's driver built, ../shared/peers/togt/README.md)::

    python benchmarks/cold_start.py [--runs 3] [--pairs 5] [--baseline 2863ad7]

Cold demo: each run gives ``morphquad demo`` a fresh, empty ``NUMBA_CACHE_DIR`` (so every kernel
compiles, as on a user's first run) and times the whole process; then the same command again on
the cache it filled (warm: what is left besides compiling).  The baseline is the package's
sources at ``--baseline`` (``git archive`` into a temporary folder, put first on ``PYTHONPATH``;
same interpreter and dependencies), run the same way and interleaved with this tree's runs
(baseline, this tree, baseline, ...) so that a busy moment of the machine hits both alike.
``--baseline ''`` skips it, ``--runs 0`` the demo.

Whole process: ``--pairs`` interleaved rounds of our plan command (warm cache), TOGT's timing
driver planning the same track once (one-shot), as in ``peers.py --whole-process``, and a Python
process that imports numba and calls one cached kernel (what any numba program pays to start).

Beside each wall time: the CPU time of the process and its children (user + system), which a
busy machine inflates much less than the wall time, and the number of kernels numba compiled
(the ``.nbc`` files the run wrote into its cache; one per function and signature).  Machines
differ 3-4x in speed: quote the ratios, measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _cli import morphquad_command
from _results import Run, col, ratio
from peers import TRACKS, driver_command

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DEMO_SCENARIO = "paper-fig3-seven-stage"


def timed(cmd: list[str], env: dict[str, str] | None = None, cwd: Path | None = None) -> dict:
    """Run ``cmd`` to the end; its wall time, CPU time (it and its reaped children) and exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "code": done.returncode, "stderr": done.stderr.decode(errors="replace")}


def kernels_in(cache: Path) -> int:
    """Compiled kernels (function x signature) numba stored under ``cache``."""
    return sum(1 for _ in cache.rglob("*.nbc"))


def baseline_tree(rev: str, into: Path) -> Path:
    """The package sources at ``rev`` under ``into``; the folder to put on ``PYTHONPATH``."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "src"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into / "src"


def demo_runs(label: str, src: Path | None, scratch: Path, index: int) -> dict:
    """One cold and one warm ``morphquad demo`` of the tree ``src`` (None: the installed one)."""
    cache = scratch / f"cache-{label}-{index}"
    cache.mkdir()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), *filter(None, [os.environ.get("PYTHONPATH")])])
    out = scratch / f"out-{label}-{index}"
    cmd = [*morphquad_command(), "demo", "--out", str(out)]
    cold = timed(cmd, env, cwd=scratch)
    compiled = kernels_in(cache)
    warm = timed(cmd, env, cwd=scratch)
    for run in (cold, warm):
        if run["code"] != 0:
            raise SystemExit(f"{label}: demo exited {run['code']}:\n{run['stderr'][-2000:]}")
    print(
        f"{label:10s} run {index}: cold {cold['wall_s']:.1f} s (CPU {cold['cpu_s']:.1f} s, {compiled} kernels), "
        f"warm {warm['wall_s']:.1f} s (CPU {warm['cpu_s']:.1f} s)  load {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    return {"cold": cold, "warm": warm, "kernels": compiled}


def median_of(runs: list[dict], phase: str, key: str) -> float:
    return statistics.median(r[phase][key] for r in runs)


def demo_table(run: Run, runs: int, baseline: str) -> None:
    """The cold demo of this tree beside ``baseline``'s, interleaved."""
    with tempfile.TemporaryDirectory(prefix="morphquad-cold-") as tmp:
        scratch = Path(tmp)
        trees: dict[str, Path | None] = {"this tree": None}
        if baseline:
            base_dir = scratch / "baseline"
            base_dir.mkdir()
            trees = {f"at {baseline}": baseline_tree(baseline, base_dir), **trees}
        got: dict[str, list[dict]] = {label: [] for label in trees}
        for i in range(runs):
            for label, src in trees.items():
                got[label].append(demo_runs(label.replace(" ", "-"), src, scratch, i))
    ours = got["this tree"]
    row = {
        "case": "cold first demo",
        "cold_s": median_of(ours, "cold", "wall_s"),
        "cold_cpu_s": median_of(ours, "cold", "cpu_s"),
        "warm_s": median_of(ours, "warm", "wall_s"),
        "kernels": statistics.median(r["kernels"] for r in ours),
        "runs": ours,
    }
    cols = [
        col("case"),
        col("cold_s", "cold wall (s)", ".1f"),
        col("cold_cpu_s", "cold CPU (s)", ".1f"),
        col("kernels", "kernels compiled", ".0f"),
        col("warm_s", "warm wall (s)", ".1f"),
    ]
    if baseline:
        base = got[f"at {baseline}"]
        row |= {
            "baseline": baseline,
            "baseline_cold_s": median_of(base, "cold", "wall_s"),
            "baseline_cold_cpu_s": median_of(base, "cold", "cpu_s"),
            "baseline_warm_s": median_of(base, "warm", "wall_s"),
            "baseline_kernels": statistics.median(r["kernels"] for r in base),
            "baseline_runs": base,
        }
        row["ratio"] = row["cold_s"] / row["baseline_cold_s"]
        cols += [
            col("baseline_cold_s", f"cold wall at {baseline} (s)", ".1f"),
            col("baseline_cold_cpu_s", f"cold CPU at {baseline} (s)", ".1f"),
            col("baseline_kernels", f"kernels at {baseline}", ".0f"),
            ratio("ratio", f"cold wall / at {baseline}", ours="cold_s", peer="baseline_cold_s", fmt=".2f"),
        ]
    run.table(
        f"`morphquad demo` on an empty kernel cache, median of {runs} interleaved runs",
        cols,
        [row],
        note="Warm: the same command again on the cache the cold run filled. CPU: the process and its children.",
    )


FLOOR_SCRIPT = """import numba, numpy as np

@numba.njit(cache=True)
def total(x):
    return x.sum()

total(np.ones(3))
"""


def plan_table(run: Run, pairs: int) -> None:
    """Whole-process plan (warm cache) beside TOGT's driver and the floor of any process that
    calls one cached numba kernel (numpy, numba, its CPU target), interleaved."""
    with tempfile.TemporaryDirectory(prefix="morphquad-floor-") as tmp:
        script = Path(tmp) / "floor.py"
        script.write_text(FLOOR_SCRIPT)
        floor_env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "cache"))
        cmds = {
            "ours": ([*morphquad_command(), "plan", "split-s", "--rigid", "--fast", "--json"], None),
            "togt": (driver_command(TRACKS / "race_uzh_19wp.yaml", "oneshot", "--repeat", "1"), None),
            "floor": ([sys.executable, str(script)], floor_env),
        }
        got: dict[str, list[dict]] = {k: [] for k in cmds}
        for cmd, env in cmds.values():  # warm the kernel and file caches, not counted
            timed(cmd, env)
        for _ in range(pairs):
            for name, (cmd, env) in cmds.items():
                got[name].append(timed(cmd, env))
    for r in (r for rs in got.values() for r in rs):
        if r["code"] != 0:
            raise SystemExit(f"a whole-process run exited {r['code']}:\n{r['stderr'][-2000:]}")
    row: dict = {"case": "split-s one-shot, whole process"}
    for name, rs in got.items():
        row[f"{name}_s"] = statistics.median(r["wall_s"] for r in rs)
        row[f"{name}_cpu_s"] = statistics.median(r["cpu_s"] for r in rs)
    row["pair_ratios"] = [a["wall_s"] / b["wall_s"] for a, b in zip(got["ours"], got["togt"], strict=True)]
    row["ratio"] = row["ours_s"] / row["togt_s"]
    row["cpu_ratio"] = row["ours_cpu_s"] / row["togt_cpu_s"]
    print(
        f"whole process: ours {row['ours_s']:.3f} s, TOGT {row['togt_s']:.3f} s, ratio {row['ratio']:.2f}", flush=True
    )
    run.table(
        f"`morphquad plan split-s --rigid --fast --json` (warm cache) vs TOGT's driver, median of {pairs} rounds",
        [
            col("case"),
            col("ours_s", "ours wall (s)", ".3f"),
            col("ours_cpu_s", "ours CPU (s)", ".3f"),
            col("togt_s", "TOGT wall (s)", ".3f"),
            col("togt_cpu_s", "TOGT CPU (s)", ".3f"),
            ratio("ratio", "ours / TOGT (wall)", ours="ours_s", peer="togt_s", fmt=".2f"),
            ratio("cpu_ratio", "ours / TOGT (CPU)", ours="ours_cpu_s", peer="togt_cpu_s", fmt=".2f"),
            col("floor_s", "one cached numba kernel, wall (s)", ".3f"),
            col("floor_cpu_s", "one cached numba kernel, CPU (s)", ".3f"),
        ],
        [row],
        note="Each round runs the three processes in turn. The last two columns: a Python process that only "
        "imports numba and calls one cached kernel (the floor of any process that runs a numba kernel).",
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3, help="cold demos per tree (0: none)")
    ap.add_argument("--pairs", type=int, default=5, help="whole-process plan / TOGT pairs")
    ap.add_argument("--baseline", default="2863ad7", help="commit to compare the cold demo with ('' for none)")
    args = ap.parse_args()
    run = Run("cold_start", "Cold start: first demo on an empty cache, whole-process plan", __doc__)
    if args.runs > 0:
        demo_table(run, args.runs, args.baseline)
    plan_table(run, args.pairs)
    run.print()
    run.write()


if __name__ == "__main__":
    main()
