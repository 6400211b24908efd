"""Whole-process wall time of the commands that do not plan or fly (issue target: <= 0.3 s each).

Run: ``python benchmarks/startup.py [--runs 10]``.

Each command runs ``--runs`` times, the commands interleaved (A B C ... A B C) so that a busy
moment of the machine hits all of them alike; the table gives the median and the fastest run,
beside the bare interpreter (``python -c pass``) measured in the same loop.  Machines differ
3-4x in speed: compare the commands with the interpreter row.

The command is the console script installed beside this interpreter (``_cli.morphquad_command``),
not a pyenv shim in front of it.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

from _cli import morphquad_command
from _results import Run, col, ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args()
    run = Run("startup", "Start-up of the commands that do not plan or fly", __doc__)
    head = morphquad_command()
    print(f"command: {' '.join(head)}")
    commands = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "morphquad --version": [*head, "--version"],
        "morphquad --help": [*head, "--help"],
        "morphquad scenarios": [*head, "scenarios"],
        "plan no-such-scenario (exit 2)": [*head, "plan", "no-such-scenario"],
        "track split-s --rate -1 (exit 2)": [*head, "track", "split-s", "--rate", "-1"],
    }
    times: dict[str, list[float]] = {k: [] for k in commands}
    for cmd in commands.values():  # warm the file cache, not counted
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    for _ in range(args.runs):
        for name, cmd in commands.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
            times[name].append(time.perf_counter() - t0)
    bare = statistics.median(times["python -c pass"])
    rows = [
        {
            "command": name,
            "median_s": statistics.median(xs),
            "fastest_s": min(xs),
            "python_s": bare,
            "ratio": statistics.median(xs) / bare,
            "all_s": xs,
        }
        for name, xs in times.items()
    ]
    run.table(
        f"Whole-process wall time, {args.runs} interleaved runs each",
        [
            col("command"),
            col("median_s", "median (s)", ".3f"),
            col("fastest_s", "fastest (s)", ".3f"),
            col("python_s", "python -c pass (s)", ".3f"),
            ratio("ratio", "median / python -c pass", ours="median_s", peer="python_s", fmt=".1f"),
        ],
        rows,
        note=f"Command head: `{' '.join(head)}`.",
    )
    slowest = max(rows[1:], key=lambda r: r["median_s"])
    run.headline(
        "Start-up, slowest command that does not plan",
        f"{slowest['median_s']:.2f} s",
        peer=f"python -c pass {bare:.3f} s",
        ratio=slowest["ratio"],
    )
    run.print()
    run.write()


if __name__ == "__main__":
    main()
