"""Exact fingerprints of the planner's plans and of two flights, to show a refactor changed nothing.

Run: ``python benchmarks/golden.py --record`` at the commit to compare against, then
``python benchmarks/golden.py --check`` after every change (exit 1 on any difference).

A fingerprint holds the lap (``repr`` of the float), the status, the iteration and evaluation
counts, the piece count and a SHA-256 of the exact coefficient and duration arrays.  The plans
are the 13 built-in cases (the ten of ``benchmarks/plan.py`` and the three frame-gate tracks)
and ``random-1`` .. ``random-8`` refined and one-shot (29 plans), plus a few cases that exercise
the options the default plans leave alone (the smoothed-L1 penalty, minimum jerk, a control
effort weight, point gates, a steady external acceleration, rigid frame-gate tracks).  The
flights are the demo's (the seven-stage corridor planned for tracking, flown with seed 0) and
the Fig. 2 (a) hop's; their fingerprint hashes the simulated log.

The planner is chaotic: its iterates follow the CPU's and the BLAS's rounding, so a record
holds on the machine (and library build) that made it only.  The record notes the machine; the
test suite holds the machine-independent part (``tests/test_golden.py``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

RECORD = Path(__file__).with_name("golden-plans.json")

# name, scenario, preset (None: the scenario's vehicle), rigid, one-shot, extra planner options
BUILTIN = [
    ("fig2-a morph one-shot", "paper-fig2-a", "morphing", False, True, {}),
    ("fig2-a rigid one-shot", "paper-fig2-a", "morphing", True, True, {}),
    ("fig2-b morph one-shot", "paper-fig2-b", "morphing", False, True, {}),
    ("fig2-b rigid one-shot", "paper-fig2-b", "morphing", True, True, {}),
    ("fig2-c morph one-shot", "paper-fig2-c", "morphing", False, True, {}),
    ("fig2-c rigid one-shot", "paper-fig2-c", "morphing", True, True, {}),
    ("seven-stage one-shot", "paper-fig3-seven-stage", "morphing", False, True, {}),
    ("seven-stage refined", "paper-fig3-seven-stage", "morphing", False, False, {}),
    ("split-s rigid one-shot", "split-s", "cpc", True, True, {}),
    ("split-s rigid refined", "split-s", "cpc", True, False, {}),
    ("narrow-multigate refined", "narrow-multigate", None, False, False, {}),
    ("slot refined", "slot", None, False, False, {}),
    ("multiprisma refined", "togt-7g-multiprisma", None, False, False, {}),
]
RANDOM = [
    (f"random-{k} {'one-shot' if fast else 'refined'}", f"random-{k}", None, False, fast, {})
    for k in range(1, 9)
    for fast in (False, True)
]
EXTRA = [
    ("split-s smoothed-l1 one-shot", "split-s", "cpc", True, True, {"penalty": "smoothed-l1"}),
    ("seven-stage min-jerk one-shot", "paper-fig3-seven-stage", "morphing", False, True, {"minco_order": 3}),
    ("fig2-b energy one-shot", "paper-fig2-b", "morphing", False, True, {"energy_weight": 1e-3}),
    ("split-s point-gates one-shot", "split-s", "cpc", True, True, {"point_gates": True}),
    ("fig2-a updraft one-shot", "paper-fig2-a", "morphing", False, True, {"external_acceleration_mps2": (0, 0, 0.5)}),
    ("narrow-multigate rigid refined", "narrow-multigate", None, True, False, {}),
    ("slot rigid refined", "slot", None, True, False, {}),
    ("fig2-c uniform refined", "paper-fig2-c", "morphing", False, False, {"refine_allocation": "uniform"}),
]


def digest(*arrays: np.ndarray) -> str:
    """SHA-256 (16 hex digits) of the exact bytes of ``arrays``."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def planner_options(rigid: bool, fast: bool, extra: dict):
    """The options of one case, through the flat keys scenario and sweep files use."""
    from morphquad.planning import PlannerOptions

    keys = {"rigid": rigid, "two_stage": not fast, **extra}
    flat = getattr(PlannerOptions, "from_flat", None) or PlannerOptions.from_mapping
    return flat(keys)


def plan_case(scenario: str, preset: str | None, rigid: bool, fast: bool, extra: dict) -> dict:
    from morphquad.model import get_preset
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.planning import Planner
    from morphquad.scenarios.random import scenario_or_random_track

    sc = scenario_or_random_track(scenario)
    v = get_preset(preset) if preset else load_vehicle(sc.vehicle)
    t0 = time.perf_counter()
    res = Planner(planner_options(rigid, fast, extra)).plan(sc, v)
    wall = time.perf_counter() - t0
    tr = res.trajectory
    return {
        "lap_s": repr(res.lap_time_s),
        "status": res.status.value,
        "iterations": res.iterations,
        "evaluations": res.evaluations,
        "pieces": tr.num_pieces,
        "arrays": digest(tr.coefficients, tr.durations_s),
        "_wall_s": round(wall, 3),
    }


def flight_fingerprint(done) -> dict:
    log = done.flight.log
    return {
        "plan_lap_s": repr(done.plan.lap_time_s),
        "plan_arrays": digest(done.plan.trajectory.coefficients, done.plan.trajectory.durations_s),
        "status": done.flight.status.value,
        "rmse_m": repr(done.flight.metrics.position_rmse_m),
        "log": digest(log.position_m, log.quaternion_wxyz, log.rotor_speed_cmd_radps, log.servo_angle_cmd_rad),
    }


def fly_cases() -> dict:
    from morphquad.control import ControllerOptions
    from morphquad.flight.procedure import fly_scenario
    from morphquad.flight.run import FlightOptions
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.scenarios import load_scenario

    out = {}
    for name, scenario in (
        ("demo flight (seven-stage, seed 0)", "paper-fig3-seven-stage"),
        ("fig2-a hop flight", "paper-fig2-a"),
    ):
        sc = load_scenario(scenario)
        opts = FlightOptions(controller=ControllerOptions(kind="improved"), sensors="mocap", seed=0)
        out[name] = flight_fingerprint(fly_scenario(sc, load_vehicle(sc.vehicle), opts))
    return out


def machine() -> dict:
    import numba

    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__}


def run(sets: list[str], flights: bool) -> dict:
    cases = {"builtin": BUILTIN, "random": RANDOM, "extra": EXTRA}
    out: dict = {"machine": machine(), "plans": {}, "flights": {}}
    for s in sets:
        for name, scenario, preset, rigid, fast, extra in cases[s]:
            out["plans"][name] = plan_case(scenario, preset, rigid, fast, extra)
            print(
                f"{name:34s} {out['plans'][name]['lap_s']:>20s} {out['plans'][name]['_wall_s']:7.3f} s", file=sys.stderr
            )
    if flights:
        out["flights"] = fly_cases()
    return out


def compare(old: dict, new: dict) -> tuple[int, int, list[str]]:
    same, total, diffs = 0, 0, []
    for group in ("plans", "flights"):
        for name, fp in new[group].items():
            if name not in old.get(group, {}):
                diffs.append(f"{name}: not in the record")
                continue
            total += 1
            ref = {k: v for k, v in old[group][name].items() if not k.startswith("_")}
            cur = {k: v for k, v in fp.items() if not k.startswith("_")}
            if ref == cur:
                same += 1
            else:
                diffs.append(
                    f"{name}: "
                    + ", ".join(f"{k} {ref.get(k)} -> {cur.get(k)}" for k in cur if ref.get(k) != cur.get(k))
                )
    return same, total, diffs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--record", action="store_true", help=f"write the fingerprints to {RECORD.name}")
    mode.add_argument("--check", action="store_true", help="compare with the record; exit 1 on a difference")
    ap.add_argument("--record-file", type=Path, default=RECORD)
    ap.add_argument("--quick", action="store_true", help="the 13 built-in cases only, no flights")
    ap.add_argument("--no-flights", action="store_true")
    args = ap.parse_args()
    sets = ["builtin"] if args.quick else ["builtin", "random", "extra"]
    t0 = time.perf_counter()
    new = run(sets, flights=not (args.quick or args.no_flights))
    if args.record:
        args.record_file.write_text(json.dumps(new, indent=1) + "\n")
        print(
            f"recorded {len(new['plans'])} plans and {len(new['flights'])} flights in {time.perf_counter() - t0:.0f} s"
        )
        return 0
    old = json.loads(args.record_file.read_text())
    if old.get("machine") != new["machine"]:
        print(f"note: recorded on {old.get('machine')}, checking on {new['machine']}")
    same, total, diffs = compare(old, new)
    core = [n for n, *_ in BUILTIN + RANDOM if n in new["plans"]]
    core_same = sum(1 for n in core if not any(d.startswith(n + ":") for d in diffs))
    print(f"identical {same}/{total} (the 29 plans: {core_same}/{len(core)}) in {time.perf_counter() - t0:.0f} s")
    for d in diffs:
        print("  DIFFERS " + d)
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
