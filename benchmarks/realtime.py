"""Real-time flight over MAVLink/UDP against the in-process flight of the same plan.

Run: ``python benchmarks/realtime.py [--scenario paper-fig3-seven-stage] [--max-tilt 65] [--busy]
[--setpoint actuator|attitude]``.

What users get, through the CLI: the plan is made once (``plan --for-tracking --max-tilt``; 65 deg
by default here, not the CLI's default, the vehicle's capability of 76 deg: the tables say so), then
flown by ``track PLAN_DIR --json`` (in-process, lock-step) and by ``fly PLAN_DIR --sim-vehicle
--json`` (the estimator and the MPC in this process against the wall clock, the simulated vehicle
in another, MAVLink over loopback UDP); then with 10 % of the packets lost each way, with a link
that falls silent at lap time 2 s, and (``fly SCENARIO --move-gate``) with two gates displaced by
0.5 m, announced 1 s before the plan reaches them.  ``--busy`` keeps one pure-Python spinning
process running during the flights ("the other core busy").  ``--setpoint`` is ``fly``'s: the
default ``actuator`` (the CLI's, written to ``results/realtime.json``) or ``attitude``
(SET_ATTITUDE_TARGET through the simulated vehicle's PX4 attitude and rate loops, not the CLI's
default: written to ``results/realtime_attitude.json`` and labelled so).  The machine's load at
the start and the end is in the provenance: on a shared machine it is the figure to read first.

Targets (issue 26): zero deadline misses; each loop's step p99 <= 50 % of its period; lap and RMSE
within 10 % of the in-process flight; every gate passed with 10 % loss; failsafe within 0.5 s of
silence; moved gates passed, with the replanning latency p95.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from _cli import morphquad_command
from _results import Run, col, ratio

PORT = 14600


def _run(args: list[str]) -> dict:
    proc = subprocess.run([*morphquad_command(), *args, "--json"], capture_output=True, text=True, timeout=1800)
    if not proc.stdout.strip():
        raise SystemExit(f"{' '.join(args)}: exit {proc.returncode}: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout)


def _row(case: str, doc: dict, base: dict) -> dict:
    rt = doc.get("realtime", {})
    loops = rt.get("loops", {})
    m = doc.get("metrics", doc)
    b = base.get("metrics", base)
    row = {
        "case": case,
        "status": rt.get("status", "in-process"),
        "passed": doc.get("passed"),
        "lap_s": doc.get("lap_flown_s"),  # when the reference finished the lap, as track reports it
        "rmse_m": m.get("position_rmse_m"),
        "base_rmse_m": b.get("position_rmse_m"),
        "misses": rt.get("deadline_misses"),
        "skipped": rt.get("skipped_ticks"),
        "failsafe_delay_s": rt.get("failsafe_delay_s"),
        "replan_p95_s": rt.get("replan_latency_p95_s"),
        "gates_passed": sum(1 for g in m.get("gates", []) if g.get("clearance_m", -1) > 0),
        "gates": len(m.get("gates", [])),
    }
    for name in ("outer", "inner", "estimator", "send", "arrival", "ingest", "tick"):
        x = loops.get(name, {})
        row[f"{name}_p50_s"] = x.get("p50_us", float("nan")) * 1e-6
        row[f"{name}_p99_s"] = x.get("p99_us", float("nan")) * 1e-6
        row[f"{name}_period_s"] = x.get("period_us", float("nan")) * 1e-6
        row[f"{name}_p99_fraction"] = x.get("p99_fraction_of_period")
    return row


def _ratio(a, b):
    return a / b if a and b else None


def run_name(setpoint: str) -> tuple[str, str]:
    """The result's name and title for ``fly --setpoint setpoint`` (the CLI's default is ``actuator``)."""
    if setpoint == "actuator":
        return "realtime", "Real-time flight over MAVLink (fly --sim-vehicle)"
    return (
        f"realtime_{setpoint}",
        f"Real-time flight over MAVLink, {setpoint} setpoints "
        f"(fly --sim-vehicle --setpoint {setpoint}: not the CLI's default)",
    )


def fly_cases(plan_dir: str, scenario: str, link: list[str], setpoint: str) -> dict[str, list[str]]:
    """The ``fly`` flights measured: each case's arguments."""
    link = [*link, "--setpoint", setpoint]
    return {
        "real time over UDP": ["fly", plan_dir, *link],
        "10 % loss each way": ["fly", plan_dir, *link, "--drop", "0.1"],
        "silent link at 2 s": ["fly", plan_dir, *link, "--silent-after", "2.0"],
        "2 gates moved 0.5 m": ["fly", scenario, *link, "--move-gate", "3:0,0.4,0.3", "--move-gate", "5:0.3,-0.4,0"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper-fig3-seven-stage")
    ap.add_argument("--max-tilt", default="65")
    ap.add_argument("--busy", action="store_true", help="keep one spinning process running during the flights")
    ap.add_argument("--seed", default="0")
    ap.add_argument(
        "--setpoint",
        choices=("actuator", "attitude"),
        default="actuator",
        help="fly's --setpoint (default actuator, the CLI's; attitude is written as realtime_attitude)",
    )
    a = ap.parse_args()
    run = Run(*run_name(a.setpoint), __doc__)
    tilt = ["--max-tilt", a.max_tilt]
    with tempfile.TemporaryDirectory() as tmp:
        plan_dir = str(Path(tmp) / "plan")
        subprocess.run(
            [*morphquad_command(), "plan", a.scenario, "--for-tracking", *tilt, "--out", plan_dir, "--json"],
            check=True,
            capture_output=True,
            timeout=1800,
        )
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if a.busy else None
        try:
            base = _run(["track", plan_dir, *tilt, "--seed", a.seed])
            link = ["--link", f"udp:127.0.0.1:{PORT}", "--sim-vehicle", "--seed", a.seed, *tilt]
            cases = {"in-process (track)": base}
            cases.update({case: _run(args) for case, args in fly_cases(plan_dir, a.scenario, link, a.setpoint).items()})
        finally:
            if busy is not None:
                busy.kill()
                busy.wait()
    rows = [_row(case, doc, base) for case, doc in cases.items()]
    run.table(
        f"Flights of the same plan ({a.setpoint} setpoints, --max-tilt {a.max_tilt})"
        + (" (one spinning process beside them)" if a.busy else ""),
        [
            col("case"),
            col("status"),
            col("passed"),
            col("gates_passed", "gates passed"),
            col("lap_s", "lap flown (s)", ".2f"),
            col("rmse_m", "RMSE (cm)", ".2f", 100),
            col("base_rmse_m", "in-process RMSE (cm)", ".2f", 100),
            ratio("rmse_ratio", "RMSE / in-process", ours="rmse_m", peer="base_rmse_m"),
            col("misses", "deadline misses"),
            col("failsafe_delay_s", "failsafe after (s)", ".3f"),
            col("replan_p95_s", "replan p95 (ms)", ".0f", 1e3),
        ],
        [
            {**r, "rmse_ratio": (r["rmse_m"] / r["base_rmse_m"]) if r["rmse_m"] and r["base_rmse_m"] else None}
            for r in rows
        ],
    )
    rt_rows = [r for r in rows if r["case"] != "in-process (track)"]
    run.table(
        "Step time per loop, p99 against the period",
        [
            col("case"),
            col("outer_p99_s", "outer p99 (ms)", ".2f", 1e3),
            col("outer_p99_fraction", "outer p99 / 20 ms", ".0%"),
            col("inner_p99_s", "inner p99 (ms)", ".2f", 1e3),
            col("inner_p99_fraction", "inner p99 / 4 ms", ".0%"),
            col("estimator_p99_s", "estimator p99 (ms)", ".2f", 1e3),
            col("send_p99_s", "encode + send p99 (ms)", ".2f", 1e3),
            col("arrival_p99_s", "sample arrival p99 (ms)", ".2f", 1e3),
            col("tick_p50_s", "tick p50 (ms)", ".2f", 1e3),
            col("tick_p99_s", "tick p99 (ms)", ".2f", 1e3),
            col("tick_p99_fraction", "tick p99 / 4 ms", ".0%"),
            col("skipped", "skipped ticks"),
        ],
        rt_rows,
    )
    run.data["cases"] = {case: doc.get("realtime") for case, doc in cases.items()}
    run.data["gate_clearance_m"] = {
        case: [g.get("clearance_m") for g in doc.get("gates", [])] for case, doc in cases.items()
    }
    run.print()
    run.write()


if __name__ == "__main__":
    main()
