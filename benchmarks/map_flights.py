"""Flights through the built-in maps: ``morphquad track map-<kind>-<seed> --out DIR --json`` (the
CLI's defaults: a trackable plan, mocap sensors + ESKF, the improved controller, the morphquad
plant), then the independent distance check (``_clearance.py``: k-d tree + python-fcl) of the
flown frame -- the logged position, attitude and arm, disc radius arm + frame margin, the rotor
plane's thickness -- against the map's raw points, beside the flight's own check
(``flight.json``'s ``map_clearance``).  A collision is a flight whose flown frame has a raw point
inside it (distance < 0).

Run: ``python benchmarks/map_flights.py [--kinds forest,window-wall,rubble,pipe,perlin] [--seeds 1]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
from _clearance import PointCloudClearance
from _cli import morphquad_command
from _results import Run, col

from morphquad.maps.kinds import builtin_kinds
from morphquad.model.rotation import quat_to_rotmat
from morphquad.model.vehicle_file import load_vehicle
from morphquad.scenarios import load_scenario
from morphquad.sim.log import SimLog


def fly(name: str, out: Path) -> dict:
    """One CLI flight and both distance checks, as a row (SI values)."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*morphquad_command(), "track", name, "--out", str(out), "--json"], capture_output=True, text=True
    )
    wall = time.perf_counter() - t0
    row: dict = {"case": name, "exit": proc.returncode, "wall_s": wall}
    if not (out / "flight.json").is_file():
        row["status"] = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "no flight"
        return row
    summary = json.loads((out / "flight.json").read_text())
    sc = load_scenario(name)
    vehicle = load_vehicle(sc.vehicle)
    log = SimLog.load_npz(out / "flight.npz")
    body_z = quat_to_rotmat(log.quaternion_wxyz)[:, :, 2]
    ref = PointCloudClearance(sc.map.points_m).disc(
        log.time_s, log.position_m, body_z, log.arm_length_m + vehicle.frame_margin_m, vehicle.frame_thickness_m
    )
    ours = summary["map_clearance"]
    row.update(
        status=summary["status"],
        lap_s=summary.get("flight_time_s", float("nan")),
        rmse_m=summary.get("position_rmse_m", float("nan")),
        ours_m=ours["distance_m"],
        fcl_m=ref.distance_m,
        fcl_t_s=ref.time_s,
        max_step_m=ref.max_step_m,
        min_arm_m=float(np.min(log.arm_length_m)),
        collided=bool(ref.distance_m < 0.0),
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--kinds", default=",".join(builtin_kinds()))
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    run = Run("map_flights", "Flights through the built-in maps: the flown frame against the raw points", __doc__)
    rows = []
    with tempfile.TemporaryDirectory(prefix="morphquad-map-flights-") as tmp:
        for kind in args.kinds.split(","):
            for seed in range(args.seeds):
                name = f"map-{kind}-{seed}"
                rows.append(fly(name, Path(tmp) / name))
                print(rows[-1], flush=True)
    for r in rows:
        for k in ("lap_s", "rmse_m", "ours_m", "fcl_m", "fcl_t_s", "max_step_m", "min_arm_m"):
            r.setdefault(k, float("nan"))
        r.setdefault("collided", None)
    run.table(
        "`morphquad track map-<kind>-<seed>` (CLI defaults: mocap + ESKF, improved controller); "
        "distance of the flown frame to the raw points",
        [
            col("case"),
            col("exit"),
            col("status"),
            col("lap_s", "flight (s)", ".2f"),
            col("rmse_m", "RMSE (cm)", ".2f", 100),
            col("min_arm_m", "min arm (m)", ".3f"),
            col("ours_m", "flight check (mm)", ".1f", 1e3),
            col("fcl_m", "independent check (mm)", ".1f", 1e3),
            col("max_step_m", "max step (mm)", ".1f", 1e3),
            col("collided"),
            col("wall_s", "command wall (s)", ".1f"),
        ],
        rows,
        note="independent check: benchmarks/_clearance.py (cKDTree + python-fcl) at every logged step; "
        "max step: the largest travel between two logged steps (its resolution).",
    )
    flown = [r for r in rows if r["collided"] is not None]
    run.data["collisions"] = sum(bool(r["collided"]) for r in flown)
    run.data["flown"] = len(flown)
    run.print()
    run.write()


if __name__ == "__main__":
    main()
