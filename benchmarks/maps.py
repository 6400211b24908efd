"""morphquad beside GCOPTER on seeded maps: ours rigid, ours morphing and GCOPTER (rigid), interleaved
in one run, every trajectory checked against the raw points by one independent distance check.

Run (after ``bash benchmarks/gcopter/build.sh``; without the driver GCOPTER is skipped, said so)::

    python benchmarks/maps.py [--kinds forest,window-wall,rubble,pipe,perlin] [--seeds 5] [--first-seed 0]
                              [--pairs 1] [--scale] [--no-gcopter] [--weight-t 20] [--rrt-timeout 0.01]
                              [--rrt-retries 4] [--json OUT]

For every map ``map-<kind>-<seed>`` GCOPTER's driver (benchmarks/gcopter/) is started on the map's raw
points in ``--step`` mode and warmed once; then GCOPTER, ours rigid and ours morphing plan in turn,
``--pairs`` times (A B C A B C: timings under the same load).  Ours plan as ``morphquad plan
map-<kind>-<seed> [--rigid]`` does (the CLI's planner options, the scenario's vehicle), in this
process with a warm numba cache; the time is the whole ``Planner.plan`` call, its stages from the
result.  GCOPTER is rigid: its dilation radius is our front end's ball for the full-span frame (the ball
holding the disc of the maximum arm plus the frame margin, plus the map's point spacing),
with our tilt, speed, body-rate and thrust limits and mass (benchmarks/_gcopter.py); its RRT*
time-out is upstream's 0.01 s, retried with 4x the time-out up to ``--rrt-retries`` times when it finds
no route (all of it timed).  Its weight on time is 1000 (``--weight-t``): upstream's node uses 20, which
trades lap time for smoothness; much above 1000 its soft limits give way (its sampled tilt and thrust
are in the JSON).  When our scenario sets no speed limit GCOPTER gets 30 m/s (it needs one), recorded
with the row.

The check (benchmarks/_clearance.py: k-d tree candidates, python-fcl distances) measures, at samples
at most 1 cm apart, the smallest distance to the raw points of ours' frame disc (the arm length and
rotor-plane thickness at the planned attitude), of GCOPTER's ball (its own vehicle model; < 0:
closer than its radius) and of our rigid disc at GCOPTER's attitude (< 0: GCOPTER's frame collides).
GCOPTER's tilt and thrust limits are soft (penalties) and its thrust limit collective; ours are hard
and per rotor.  So its trajectory is also held against ours: the per-rotor thrusts our rigid vehicle
needs for it (its collective thrust and the torque of its body rates), its tilt, and the time on the
lap outside our rotor range or beyond our tilt bound (``rotor_outside_s``, ``outside_limits_s``).

``--scale`` adds the 100 x 100 x 10 m map of 10^6 points (trunks and a ground plane, seed 0; written
as an .npy cloud and a scenario file), both planners, with each one's peak memory (the driver's
``VmHWM``; ours as the whole ``morphquad plan FILE --rigid --json`` process).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from _clearance import PointCloudClearance
from _cli import morphquad_command
from _gcopter import DRIVER, GcopterDriver, GcopterRun, config_for
from _maps_record import record

STEP_M = 0.01
KINDS = ("forest", "window-wall", "rubble", "pipe", "perlin")


@dataclass
class OursRun:
    """One of our plans: success (the plan's verdict), why not, wall time, stages, lap, result."""

    ok: bool
    failed: str
    total_s: float
    stages_s: dict[str, float] = field(default_factory=dict)
    lap_s: float = math.nan
    result: object = None


def ours_mode() -> tuple[str, str]:
    """``("plan", "")`` when the planner plans maps (its result carries the map stages);
    ``("front", why)`` when only the pipeline's front half (index, grid, route, corridor) is there;
    ``("", why)`` when neither is."""
    from dataclasses import fields

    from morphquad.planning import PlanResult

    if "map_stages" in {f.name for f in fields(PlanResult)}:
        return "plan", ""
    why = "the planner's map back end is not on this checkout (PlanResult has no map_stages)"
    try:
        from morphquad.maps.pipeline import build_corridor  # noqa: F401
    except ImportError:
        return "", why
    return "front", why + ": ours is its front half only (index, grid, route, corridor), no trajectory"


def front_ours(scenario, vehicle, *, rigid: bool) -> OursRun:
    """Our pipeline's front half as the planner calls it: the route and corridor for the rigid arm,
    or for the shortest arm when morphing; ``ok`` when the corridor is built."""
    from morphquad.cli.flags import planner_options
    from morphquad.errors import MorphquadError

    # by name: the import sorter files the module by whether it exists in this checkout yet
    pipeline = importlib.import_module("morphquad.maps.pipeline")

    opts = planner_options(rigid=rigid)
    margin = opts.margins.clearance_margin_m
    if margin is None:
        margin = scenario.clearance_margin_m
    t0 = time.perf_counter()
    try:
        c = pipeline.build_corridor(
            scenario.map,
            scenario.start.position_m,
            scenario.end.position_m,
            arm_length_m=vehicle.arm_length_max_m if rigid else vehicle.arm_length_min_m,
            frame_margin_m=float(getattr(vehicle, "frame_margin_m", 0.0) or 0.0),
            thickness_m=float(getattr(vehicle, "frame_thickness_m", 0.0) or 0.0),
            clearance_m=pipeline.map_clearance_m(scenario.map, margin or 0.0),
            source=scenario.name,
        )
    except MorphquadError as exc:
        return OursRun(False, f"{type(exc).__name__}: {str(exc)[:200]}", time.perf_counter() - t0)
    stages = {k.removesuffix("_s"): float(v) for k, v in vars(c.stages).items()}
    return OursRun(True, "", time.perf_counter() - t0, stages)


def plan_ours(scenario, vehicle, *, rigid: bool) -> OursRun:
    """Plan as ``morphquad plan SCENARIO [--rigid]`` does; a refused plan is a failure, named."""
    from morphquad.cli.flags import planner_options
    from morphquad.errors import MorphquadError
    from morphquad.planning import Planner

    opts = planner_options(rigid=rigid)
    t0 = time.perf_counter()
    try:
        res = Planner(opts).plan(scenario, vehicle)
    except MorphquadError as exc:
        return OursRun(False, f"{type(exc).__name__}: {str(exc)[:200]}", time.perf_counter() - t0)
    wall = time.perf_counter() - t0
    stages = {k.removesuffix("_s"): float(v) for k, v in vars(res.map_stages).items()} if res.map_stages else {}
    failed = "" if res.feasible else "infeasible: " + ", ".join(c.name for c in res.violated)
    return OursRun(res.feasible, failed, wall, stages, res.lap_time_s, res)


def ours_samples(res) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, positions, body z axes and arm lengths of a plan, at most about ``STEP_M`` apart."""
    from morphquad.flatness.map import flat_state

    n = max(2, math.ceil(res.path_length_m / STEP_M) + 1)
    for _ in range(3):
        t = np.linspace(0.0, res.trajectory.duration_s, n)
        flat = res.trajectory.sample(t)
        step = np.linalg.norm(np.diff(flat.position_m, axis=0), axis=1).max()
        if step <= STEP_M:
            break
        n = math.ceil(n * step / STEP_M * 1.05)
    q = flat_state(res.vehicle, flat, res.flatness).quaternion_wxyz
    w, x, y, z = q.T
    body_z = np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    return t, flat.position_m, body_z, flat.arm_length_m


def check_ours(chk: PointCloudClearance, run: OursRun, thickness_m: float) -> dict:
    """The frame disc of a plan against the points (nothing when there is no trajectory)."""
    if run.result is None:
        return {}
    t, p, z, arm = ours_samples(run.result)
    c = chk.disc(t, p, z, arm, thickness_m)
    return {"disc_m": c.distance_m, "disc_at_s": c.time_s, "step_m": c.max_step_m}


def check_gcopter(
    chk: PointCloudClearance, run: GcopterRun, radius_m: float, vehicle, tilt_rad: float, thick_m: float
) -> dict:
    """GCOPTER's ball of its radius and our rigid disc at its attitude against the points; its
    trajectory against our vehicle's hard limits (its own are soft): the per-rotor thrusts our
    rigid vehicle would need (:meth:`GcopterRun.rotor_thrusts_n`), its tilt, and the time it
    spends outside our rotor range or beyond our tilt bound."""
    if not run.ok or len(run.time_s) < 2:
        return {}
    arm_m = vehicle.arm_length_max_m
    ball = chk.ball(run.time_s, run.position_m, radius_m)
    disc = chk.disc(run.time_s, run.position_m, run.body_z, arm_m, thick_m)
    out = {"ball_m": ball.distance_m, "ball_at_s": ball.time_s, "disc_m": disc.distance_m, "step_m": ball.max_step_m}
    if len(run.thrust_n) == len(run.time_s) and len(run.body_rate_radps) == len(run.time_s):
        f = run.rotor_thrusts_n(vehicle, arm_m)
        tilt = np.arccos(np.clip(run.body_z[:, 2], -1.0, 1.0))
        rotor = (f.min(axis=1) < vehicle.rotor_thrust_min_n) | (f.max(axis=1) > vehicle.rotor_thrust_max_n)
        outside = rotor | (tilt > tilt_rad + 1e-4)
        dt = np.diff(run.time_s)
        out |= {
            "rotor_min_n": float(f.min()),
            "rotor_max_n": float(f.max()),
            "rotor_outside_s": float(dt[rotor[:-1]].sum()),
            "outside_limits_s": float(dt[outside[:-1]].sum()),
        }
    return out


def median_stages(runs) -> dict[str, float]:
    keys = runs[0].stages_s.keys() if runs else ()
    return {k: statistics.median(r.stages_s[k] for r in runs) for k in keys}


GCOPTER_KEYS = ("route_attempts", "rrt_timeout_s", "route_length_m", "polytopes", "pieces", "max_speed_mps",
                "max_tilt_rad", "min_thrust_n", "max_thrust_n")  # fmt: skip


def summary(runs, check: dict) -> dict:
    """One planner on one map: the last run's verdict and lap (and GCOPTER's own figures), median
    times over the runs."""
    last = runs[-1]
    raw = getattr(last, "raw", {})
    return {
        "ok": last.ok,
        "failed": last.failed,
        "total_s": statistics.median(r.total_s for r in runs),
        "stages_s": median_stages(runs),
        "lap_s": last.lap_s,
        **{k: raw[k] for k in GCOPTER_KEYS if k in raw},
        **check,
    }


def run_map(name: str, scenario, args, gcopter: bool) -> dict:
    """Interleave the planners on one map; its row."""
    from morphquad.model.vehicle_file import load_vehicle

    v = load_vehicle(scenario.vehicle)
    m = scenario.map
    margin = float(getattr(v, "frame_margin_m", 0.0) or 0.0) + float(m.spacing_m)  # the frame's margin + clearance
    thick = float(getattr(v, "frame_thickness_m", 0.0) or 0.0)
    chk = PointCloudClearance(m.points_m)
    row: dict = {"map": name, "points": len(m.points_m), "margin_m": margin}
    g_runs: list[GcopterRun] = []
    r_runs: list[OursRun] = []
    m_runs: list[OursRun] = []
    with tempfile.TemporaryDirectory() as tmp:
        npy = Path(tmp) / "points.npy"
        np.save(npy, np.ascontiguousarray(m.points_m, dtype=np.float64))
        cfg = None
        if gcopter:
            cfg = config_for(
                scenario,
                v,
                clearance_m=float(m.spacing_m),
                weight_t=args.weight_t,
                rrt_timeout=args.rrt_timeout,
                rrt_retries=args.rrt_retries,
                seed=args.seed_gcopter,
                ds=STEP_M,
            )
            row["gcopter_config"] = {
                "dilate_m": cfg.dilate,
                "tilt_rad": cfg.tilt,
                "vmax_mps": cfg.vmax,
                "weight_t": cfg.weight_t,
                "labels": dict(cfg.labels),
            }
        driver = GcopterDriver(npy, cfg) if cfg is not None else None
        try:
            if driver is not None:
                driver.run()  # warm-up, not counted
            for _ in range(args.pairs):
                if driver is not None:
                    g_runs.append(driver.run())
                if args.ours:
                    ours = plan_ours if args.ours == "plan" else front_ours
                    r_runs.append(ours(scenario, v, rigid=True))
                    m_runs.append(ours(scenario, v, rigid=False))
            if driver is not None:
                row["gcopter_peak_rss_mb"] = peak_rss_mb(driver.proc.pid)
        finally:
            if driver is not None:
                driver.close()
    if g_runs:
        row["gcopter"] = summary(g_runs, check_gcopter(chk, g_runs[-1], cfg.dilate, v, cfg.tilt, thick))
    if r_runs:
        row["rigid"] = summary(r_runs, check_ours(chk, r_runs[-1], thick))
        row["morphing"] = summary(m_runs, check_ours(chk, m_runs[-1], thick))
    return row


def peak_rss_mb(pid: int) -> float:
    """A live process's peak resident memory (``VmHWM``), MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return math.nan


def scale_scenario(directory: Path) -> Path:
    """The 100 x 100 x 10 m map of 10^6 points (seed 0): a ground plane on a 0.2 m grid and 300
    trunks (radius 0.15-0.5 m, full height, rings every 0.1 m), as an .npy cloud and a scenario file."""
    rng = np.random.default_rng(0)
    g = np.arange(-50.0, 50.0, 0.2)
    gx, gy = np.meshgrid(g, g)
    parts = [np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])]
    left = 1_000_000 - gx.size
    heights = np.arange(0.0, 10.0, 0.1)
    per = left // 300
    for _ in range(300):
        while True:
            c = rng.uniform(-46.0, 46.0, size=2)
            if min(np.linalg.norm(c - [-45, -45]), np.linalg.norm(c - [45, 45])) > 3.0:
                break
        r = rng.uniform(0.15, 0.5)
        k = per // len(heights)
        th = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
        tt, zz = np.meshgrid(th, heights)
        parts.append(np.column_stack([c[0] + r * np.cos(tt).ravel(), c[1] + r * np.sin(tt).ravel(), zz.ravel()]))
    pts = np.vstack(parts)
    np.save(directory / "scale.npy", pts)
    toml = directory / "scale.toml"
    toml.write_text(
        'name = "scale-100x100x10"\n'
        f'description = "100 x 100 x 10 m, {len(pts)} points: ground plane and 300 trunks (seed 0)"\n'
        'vehicle = "morphing"\n'
        "[map]\n"
        'file = "scale.npy"\n'
        "voxel_m = 0.1\n"
        "bounds_m = [[-50.0, -50.0, 0.0], [50.0, 50.0, 10.0]]\n"
        "start = [-45.0, -45.0, 1.5]\n"
        "goal = [45.0, 45.0, 1.5]\n"
        "[limits]\n"
        "max_tilt_deg = 36.0\n"
    )
    return toml


def cli_peak(toml: Path) -> dict:
    """``morphquad plan FILE --rigid --json`` as a whole process: wall time, exit code, peak RSS."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [*morphquad_command(), "plan", str(toml), "--rigid", "--json"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"wall_s": time.perf_counter() - t0, "exit": proc.returncode, "peak_rss_mb": usage.ru_maxrss / 1024}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", type=int, default=5, help="maps of each kind")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--pairs", type=int, default=1, help="interleaved runs of each planner on each map")
    ap.add_argument("--scale", action="store_true", help="also the 100 x 100 x 10 m map of 10^6 points")
    ap.add_argument("--no-gcopter", action="store_true", help="ours only")
    ap.add_argument("--weight-t", type=float, default=1000.0, help="GCOPTER's weight on time (upstream's node: 20)")
    ap.add_argument("--rrt-timeout", type=float, default=0.01, help="GCOPTER's RRT* time-out, s (upstream: 0.01)")
    ap.add_argument("--rrt-retries", type=int, default=4, help="retries with 4x the time-out when RRT* fails")
    ap.add_argument("--seed-gcopter", type=int, default=1, help="OMPL's seed in GCOPTER's driver (>= 1)")
    ap.add_argument("--json", type=Path, default=None, help="result file (default: benchmarks/results/maps.json)")
    args = ap.parse_args()
    from _results import Run

    run = Run("maps", "morphquad beside GCOPTER on seeded maps", __doc__)
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        sys.exit(f"unknown map kinds {unknown}; known: {', '.join(KINDS)}")
    gcopter = not args.no_gcopter and DRIVER.is_file()
    if not args.no_gcopter and not gcopter:
        print(f"GCOPTER skipped: its driver is not built ({DRIVER}); run bash benchmarks/gcopter/build.sh", flush=True)
    try:
        from morphquad.maps import builtin_kinds  # noqa: F401
    except ImportError:
        sys.exit("the map scenarios (morphquad.maps) are not on this checkout: nothing to plan")
    args.ours, why = ours_mode()
    if why:
        print(("" if args.ours else "ours skipped: ") + why, flush=True)
    if not (gcopter or args.ours):
        sys.exit("nothing to run")
    from morphquad.scenarios import load_scenario

    rows = []
    names = [f"map-{k}-{s}" for k in kinds for s in range(args.first_seed, args.first_seed + args.seeds)]
    if args.ours and names:  # numba's cache load, not counted
        sc = load_scenario(names[0])
        from morphquad.model.vehicle_file import load_vehicle

        for rigid in (True, False):
            (plan_ours if args.ours == "plan" else front_ours)(sc, load_vehicle(sc.vehicle), rigid=rigid)
    for name in names:
        row = run_map(name, load_scenario(name), args, gcopter)
        row["kind"] = name.split("-", 1)[1].rsplit("-", 1)[0]
        rows.append(row)
        print_row(row)
    scale = None
    if args.scale:
        with tempfile.TemporaryDirectory() as tmp:
            toml = scale_scenario(Path(tmp))
            scale = run_map("scale-100x100x10", load_scenario(str(toml)), args, gcopter)
            scale["kind"] = "scale"
            print_row(scale)
            if args.ours == "plan":
                scale["cli"] = cli_peak(toml)
    run.data["options"] = {k: v for k, v in vars(args).items() if k != "json"}
    record(run, rows, scale, gcopter=gcopter, ours=args.ours, why=why)
    run.print()
    run.write(args.json)


def print_row(row: dict) -> None:
    """One line per map on the console as the run goes."""
    parts = [f"{row['map']:22s} {row['points']:8d} pts"]
    for who in ("gcopter", "rigid", "morphing"):
        r = row.get(who)
        if r is None:
            continue
        if r["ok"] and math.isnan(r["lap_s"]):
            parts.append(f"{who} corridor {1e3 * r['total_s']:7.0f} ms")
        elif r["ok"]:
            d = r.get("ball_m", r.get("disc_m", math.nan))
            parts.append(f"{who} {1e3 * r['total_s']:7.0f} ms lap {r['lap_s']:6.2f} s min {1e3 * d:6.1f} mm")
        else:
            parts.append(f"{who} FAILED ({r['failed'][:40]})")
    print("  ".join(parts), flush=True)


if __name__ == "__main__":
    main()
