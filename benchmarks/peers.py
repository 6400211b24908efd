"""morphquad beside TOGT-Planner in the same run: interleaved planner timings, laps, and TOGT's
own plan re-checked by our dense check.

Run (after building the peer, ../shared/peers/togt/README.md)::

    python benchmarks/peers.py [--pairs 5] [--cases multiprisma,split-s] [--threads 2] [--json OUT]

For every case both planners stay alive (TOGT's driver in ``--step`` mode, morphquad in this
process, warm numba cache) and run A B A B ``--pairs`` times; the table gives medians, the ratio
ours / TOGT of the planner-call wall times, the laps and the feasibility.  TOGT's plan (its
0.01 s CSV, from one more run in its own process after the pairs, so that writing it never
overlaps one of our timed calls) is re-checked with our limits: worst rotor-thrust and body-rate
excess, and the centre's clearance in every gate.  Machines differ 3-4x in speed: quote the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _cli import morphquad_command
from _results import Run, col, ratio
from _step import StepDriver

HERE = Path(__file__).resolve().parent
# TOGT's sources (tracks, parameters): $TOGT_PEER_DIR, else the nearest ``shared/peers/togt`` above this
# checkout (``../shared/peers/togt`` from the repository; a git worktree may sit deeper)
PEER = Path(
    os.environ.get("TOGT_PEER_DIR")
    or next((p / "shared/peers/togt" for p in HERE.parents if (p / "shared/peers/togt").is_dir()), HERE.parents[1])
)
TRACKS = PEER / "src" / "resources" / "racetrack"
DRIVER = Path(os.environ.get("TOGT_MEASURE", Path.home() / ".cache/morphquad-peers/togt/bin/togt_measure"))

# name: (our scenario, TOGT track, vehicle, our planner options, TOGT mode)
CASES = {
    "multiprisma-point": (
        "togt-7g-multiprisma",
        "race_uzh_7g_multiprisma.yaml",
        "cpc",
        dict(rigid=True, point_gates=True),
        "twostage",
    ),
    "multiprisma-point-oneshot": (
        "togt-7g-multiprisma",
        "race_uzh_7g_multiprisma.yaml",
        "cpc",
        dict(rigid=True, point_gates=True, two_stage=False),
        "oneshot",
    ),
    "multiprisma-frame": ("togt-7g-multiprisma", "race_uzh_7g_multiprisma.yaml", "cpc", dict(rigid=True), "twostage"),
    "split-s": ("split-s", "race_uzh_19wp.yaml", "cpc", dict(rigid=True), "twostage"),
    "split-s-oneshot": ("split-s", "race_uzh_19wp.yaml", "cpc", dict(rigid=True, two_stage=False), "oneshot"),
}


def driver_command(track: Path, mode: str, *extra: str) -> list[str]:
    """TOGT's timing driver on ``track`` with its own ``parameters/cpc``."""
    params = PEER / "src" / "parameters" / "cpc"
    return [str(DRIVER), "--params", str(params), "--track", str(track), "--mode", mode, *extra]


class TogtDriver(StepDriver):
    """TOGT's timing driver kept alive in ``--step`` mode: :meth:`run` plans once.

    No CSV here: in step mode the driver writes its CSV after printing a run's result, so the
    write (tens of milliseconds of one core) would overlap our next timed call; the plan to
    re-check is written by a separate one-run process (:func:`togt_csv`)."""

    def __init__(self, track: Path, mode: str):
        super().__init__(driver_command(track, mode, "--repeat", "1000", "--step"), "TOGT")

    def run(self) -> dict:
        return json.loads(self.next_line())


def togt_csv(track: Path, mode: str, csv: Path) -> dict:
    """One more TOGT plan in its own process, writing its 0.01 s CSV; its result line."""
    out = subprocess.run(
        driver_command(track, mode, "--repeat", "1", "--csv", str(csv)),
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return json.loads(next(line for line in out.splitlines() if line.startswith("{")))


def recheck_togt(csv: Path, scenario, vehicle) -> dict:
    """TOGT's plan (its CSV) against our limits: rotor thrust and body-rate excess, and the
    centre's clearance in every gate (TOGT's point model) where its path crosses the gate plane."""
    from morphquad.scenarios.crossings import crossings

    data = np.genfromtxt(csv, delimiter=",", names=True)
    u = np.column_stack([data[f"u_{k}"] for k in range(1, 5)])
    w = np.column_stack([data["w_x"], data["w_y"], data["w_z"]])
    p = np.column_stack([data["p_x"], data["p_y"], data["p_z"]])
    rates = np.asarray(vehicle.max_body_rate_radps, dtype=float)
    out = {
        "rotor_thrust_max_excess_n": float(u.max() - vehicle.rotor_thrust_max_n),
        "rotor_thrust_min_excess_n": float(vehicle.rotor_thrust_min_n - u.min()),
        "body_rate_excess_radps": float(np.max(np.abs(w) - rates)),
        "min_height_excess_m": float((scenario.limits.min_height_m or -np.inf) - p[:, 2].min()),
    }
    clear = []
    for c in crossings(scenario):
        if c.is_ball:
            clear.append(float(np.max(c.radius_m - np.linalg.norm(p - c.center_m, axis=1))))
            continue
        s = c.plane_offset_m(p)
        j = np.flatnonzero(s[:-1] * s[1:] <= 0)
        if j.size == 0:
            clear.append(float("-inf"))
            continue
        best = -np.inf
        for k in j:
            f = s[k] / (s[k] - s[k + 1]) if s[k] != s[k + 1] else 0.0
            q = p[k] + f * (p[k + 1] - p[k])
            best = max(best, float(c.clearance_m(q, np.array([0.0, 0.0, 1.0]), [0.0])[0]))
        clear.append(best)
    out["min_point_clearance_m"] = float(min(clear))
    return out


def whole_process(pairs: int) -> dict:
    """Interleaved whole-process wall times: our CLI's one-shot Split-S plan vs TOGT's driver."""
    head = morphquad_command()
    ours_cmd = [*head, "plan", "split-s", "--rigid", "--fast", "--json"]
    peer_cmd = driver_command(TRACKS / "race_uzh_19wp.yaml", "oneshot", "--repeat", "1")

    def wall(cmd: list[str]) -> float:
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
        return time.perf_counter() - t0

    wall(ours_cmd), wall(peer_cmd)  # warm caches, not counted
    ours, peer = [], []
    for _ in range(pairs):
        peer.append(wall(peer_cmd))
        ours.append(wall(ours_cmd))
    row = {
        "case": "whole-process split-s one-shot",
        "ours_s": statistics.median(ours),
        "togt_s": statistics.median(peer),
        "ratio": statistics.median(ours) / statistics.median(peer),
        "pair_ratios": [a / b for a, b in zip(ours, peer, strict=True)],
    }
    print(
        f"{row['case']:28s} ours {row['ours_s']:.3f} s  TOGT driver {row['togt_s']:.3f} s  ratio {row['ratio']:.2f}  "
        "per pair " + " ".join(f"{r:.2f}" for r in row["pair_ratios"]),
        flush=True,
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--cases", default="multiprisma-point,multiprisma-frame,multiprisma-point-oneshot")
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    ap.add_argument("--json", type=Path, default=None, help="result file (default: benchmarks/results/peers.json)")
    ap.add_argument(
        "--whole-process",
        action="store_true",
        help="also time whole processes: `morphquad plan split-s --rigid --fast --json` vs TOGT's driver, one-shot",
    )
    args = ap.parse_args()
    run = Run("peers", "morphquad beside TOGT-Planner", __doc__)
    if not DRIVER.is_file():
        sys.exit(f"TOGT's driver not found at {DRIVER}: build it (../shared/peers/togt/README.md) or set TOGT_MEASURE")
    if not TRACKS.is_dir():
        sys.exit(f"TOGT's race tracks not found at {TRACKS}: set TOGT_PEER_DIR to TOGT's checkout")
    import numba

    from morphquad.model import get_preset
    from morphquad.planning import Planner, PlannerOptions
    from morphquad.scenarios import load_scenario

    if args.threads:
        numba.set_num_threads(args.threads)
    rows = []
    for name in args.cases.split(","):
        scen, track, vname, popts, mode = CASES[name]
        sc, v = load_scenario(scen), get_preset(vname)
        planner = Planner(PlannerOptions.from_mapping(popts))
        planner.plan(sc, v)  # warm (numba cache load)
        with tempfile.TemporaryDirectory() as tmp:
            csv = Path(tmp) / "togt.csv"
            togt = TogtDriver(TRACKS / track, mode)
            togt.run()  # warm-up, not counted
            ours_ms: list[float] = []
            peer_ms: list[float] = []
            res, peer = None, None
            for _ in range(args.pairs):
                peer = togt.run()
                peer_ms.append(peer["wall_ms"])
                t0 = time.perf_counter()
                res = planner.plan(sc, v)
                ours_ms.append(1e3 * (time.perf_counter() - t0))
            togt.close()
            again = togt_csv(TRACKS / track, mode, csv)
            if abs(again["lap_s"] - peer["lap_s"]) > 1e-9:
                raise RuntimeError(f"TOGT's re-check run gave another lap: {again['lap_s']} vs {peer['lap_s']}")
            check = recheck_togt(csv, sc, v)
        row = {
            "case": name,
            "mode": mode,
            "ours_ms": statistics.median(ours_ms),
            "togt_ms": statistics.median(peer_ms),
            "ratio": statistics.median(ours_ms) / statistics.median(peer_ms),
            "pair_ratios": [a / b for a, b in zip(ours_ms, peer_ms, strict=True)],
            "ours_lap_s": res.lap_time_s,
            "togt_lap_s": peer["lap_s"],
            "ours_feasible": res.feasible,
            "ours_worst_excess": {c.name: c.excess for c in res.checks},
            "ours_min_clearance_m": min(w.clearance_m for w in res.waypoints),
            "togt_recheck": check,
            "threads": numba.get_num_threads(),
            "pairs": args.pairs,
        }
        rows.append(row)
        print(
            f"{name:28s} {mode:9s} ours {row['ours_ms']:8.1f} ms  TOGT {row['togt_ms']:8.1f} ms  ratio "
            f"{row['ratio']:.3f}  lap ours {row['ours_lap_s']:.4f} s ({'feasible' if res.feasible else 'INFEASIBLE'}, "
            f"min clearance {1e3 * row['ours_min_clearance_m']:.1f} mm)  TOGT {row['togt_lap_s']:.4f} s  "
            f"[TOGT re-checked: rotor max {check['rotor_thrust_max_excess_n']:+.4f} N, body rate "
            f"{check['body_rate_excess_radps']:+.3f} rad/s, min height {check['min_height_excess_m']:+.3f} m, "
            f"point clearance {1e3 * check['min_point_clearance_m']:.1f} mm]",
            flush=True,
        )
        print(f"{'':28s} per-pair ratios " + " ".join(f"{r:.3f}" for r in row["pair_ratios"]), flush=True)
    record(run, rows, whole_process(args.pairs) if args.whole_process else None)
    run.write(args.json)


def record(run: Run, rows: list[dict], whole: dict | None) -> None:
    """The tables and headlines of one run."""
    pairs = rows[0]["pairs"] if rows else 0
    run.table(
        f"Planner call beside TOGT's driver, median of {pairs} interleaved pairs (each warm, in its own process)",
        [
            col("case"),
            col("mode", "TOGT mode"),
            col("ours_ms", "ours (ms)", ".1f"),
            col("togt_ms", "TOGT (ms)", ".1f"),
            ratio("ratio", "ours / TOGT", ours="ours_ms", peer="togt_ms"),
            col("ours_lap_s", "lap ours (s)", ".4f"),
            col("togt_lap_s", "lap TOGT (s)", ".4f"),
            col("ours_feasible", "ours feasible"),
            col("ours_min_clearance_m", "ours min clearance (mm)", ".1f", 1e3),
            col("threads"),
        ],
        rows,
    )
    run.table(
        "TOGT's plan re-checked with our limits (positive excess: over the limit)",
        [
            col("case"),
            col("togt_recheck.rotor_thrust_max_excess_n", "rotor thrust max excess (N)", "+.4f"),
            col("togt_recheck.rotor_thrust_min_excess_n", "rotor thrust min excess (N)", "+.4f"),
            col("togt_recheck.body_rate_excess_radps", "body-rate excess (rad/s)", "+.3f"),
            col("togt_recheck.min_height_excess_m", "min-height excess (m)", "+.3f"),
            col("togt_recheck.min_point_clearance_m", "centre's min gate clearance (mm)", ".1f", 1e3),
        ],
        rows,
    )
    for r in rows:
        if r["case"] in ("split-s-oneshot", "split-s"):
            kind = "one-shot" if r["mode"] == "oneshot" else "two-stage"
            run.headline(
                f"Split-S {kind}: planner call (lap)",
                f"{r['ours_ms']:.0f} ms ({r['ours_lap_s']:.2f} s)",
                peer=f"TOGT {r['togt_ms']:.0f} ms ({r['togt_lap_s']:.2f} s)",
                ratio=r["ratio"],
            )
    if whole is not None:
        run.table(
            f"Whole process: `morphquad plan split-s --rigid --fast --json` vs TOGT's driver (one-shot), "
            f"median of {pairs} interleaved pairs",
            [
                col("case"),
                col("ours_s", "ours (s)", ".3f"),
                col("togt_s", "TOGT driver (s)", ".3f"),
                ratio("ratio", "ours / TOGT", ours="ours_s", peer="togt_s", fmt=".2f"),
                col("pair_ratios", "per pair", ".2f"),
            ],
            [whole],
        )
        run.headline(
            "Split-S one-shot, whole process",
            f"{whole['ours_s']:.2f} s",
            peer=f"TOGT driver {whole['togt_s']:.2f} s",
            ratio=whole["ratio"],
        )


if __name__ == "__main__":
    main()
