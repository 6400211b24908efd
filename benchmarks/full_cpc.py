"""Our full-dynamics Split-S optimum against CPC's reported 17.56 s, one difference at a time.

Run: ``python benchmarks/full_cpc.py [--intervals 40]`` (needs the ``reference`` extra; tens of
minutes on 2 cores).

CPC (Foehn et al., Science Robotics 2021; its code ``uzh-rpg/rpg_time_optimal``: ``quads/quad.yaml``,
``src/quad.py``, ``src/planner.py``, ``example/optimization.py``) solves the same rigid-body model
with single-rotor thrusts, and differs from ``morphquad bound --full split-s`` in:

* the discretisation: one time step for the whole lap and 40 nodes per waypoint in its example
  (800 nodes) against our 16 RK4 intervals per segment (320);
* the end: CPC's end position is one more waypoint, passed within its tolerance at any velocity
  and attitude; ours ends at rest and level;
* the waypoint tolerance: CPC's complementarity rows allow ``|p - o|^2 <= tau + 0.01`` with
  ``tau <= 0.3^2``, i.e. 0.316 m from the centre (more where the progress is split over nodes);
  ours is 0.30 m (0.45 m holes less the 0.15 m arm);
* the frame: CPC's torques are ``l (f0 - f1 - f2 + f3)`` and ``l (-f0 - f1 + f2 + f3)`` with
  ``l = 0.15 m``, an X frame with twice the roll and pitch torque of our plus frame with the same
  arm (modelled here as ``J_xx``, ``J_yy`` halved: the same angular acceleration; the gyroscopic
  coupling differs, second order at these yaw rates);
* gravity: CPC's dynamics use 9.801 m/s^2 with the thrust ceiling of TWR 3.3 at 9.81 (modelled as
  the per-rotor thrust ceiling scaled by 9.81 / 9.801);
* restrictions CPC has that we do not: ``|w_z| <= 0.3 rad/s`` (its quad.yaml; ours 3 rad/s, as
  TOGT's), height >= 0.5 m, and a ramp of the per-rotor thrust ceiling (from thrust-to-weight
  1.5) and the roll/pitch rate bound (from 4.5 rad/s) to the full values over the first 35 m of
  the waypoints' polyline, by node index on its uniform time grid.  The ramp is modelled here
  at each node's time fraction of our warm start (so it needs the library's internals:
  :func:`build_nlp`, :func:`solve_staged`), a close stand-in as the times change by a few
  percent.

The first table adds CPC's setting one difference at a time (cumulative), the second applies
each alone to ours, all at ``--intervals`` intervals per segment except the first row (the CLI's
default); every solve is warm-started from our refined plan.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np
from _results import Run, col

from morphquad.constants import GRAVITY_MPS2
from morphquad.model.vehicle_file import load_vehicle
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum
from morphquad.scenarios import load_scenario

CPC_REPORTED_S = 17.56
CPC_TOLERANCE_M = 0.3
CPC_SLACK_M2 = 0.01
CPC_GRAVITY_MPS2 = 9.801
CPC_RAMP_M = 35.0
CPC_RAMP_TWR = 1.5
CPC_RAMP_RATE_RADPS = 4.5


@dataclasses.dataclass(frozen=True)
class Case:
    """One setting: scenario, vehicle, reference options, and whether CPC's ramp applies."""

    scenario: object
    vehicle: object
    options: FullBoundOptions
    ramp: bool = False


def _tolerance(case: Case) -> Case:
    grow = math.sqrt(CPC_TOLERANCE_M**2 + CPC_SLACK_M2) - CPC_TOLERANCE_M
    wps = tuple(dataclasses.replace(w, radius_m=w.radius_m + grow) for w in case.scenario.waypoints)
    return dataclasses.replace(case, scenario=dataclasses.replace(case.scenario, waypoints=wps))


def _x_frame(case: Case) -> Case:
    jx, jy, jz = case.vehicle.inertia_base_kgm2
    return dataclasses.replace(case, vehicle=dataclasses.replace(case.vehicle, inertia_base_kgm2=(jx / 2, jy / 2, jz)))


def _gravity(case: Case) -> Case:
    speed = case.vehicle.rotor_speed_max_radps * math.sqrt(GRAVITY_MPS2 / CPC_GRAVITY_MPS2)
    return dataclasses.replace(case, vehicle=dataclasses.replace(case.vehicle, rotor_speed_max_radps=speed))


def _free_end(case: Case) -> Case:
    opts = dataclasses.replace(case.options, end_at_rest=False, end_tolerance_m=CPC_TOLERANCE_M)
    return dataclasses.replace(case, options=opts)


def _yaw_rate(case: Case) -> Case:
    wx, wy, _ = case.vehicle.max_body_rate_radps
    return dataclasses.replace(case, vehicle=dataclasses.replace(case.vehicle, max_body_rate_radps=(wx, wy, 0.3)))


def _min_height(case: Case) -> Case:
    limits = dataclasses.replace(case.scenario.limits, min_height_m=0.5)
    return dataclasses.replace(case, scenario=dataclasses.replace(case.scenario, limits=limits))


def _log(p) -> None:
    if p.iteration % 100 == 0:
        print(f"  {p.phase}: iteration {p.iteration}, lap {p.lap_time_s:.4f} s, {p.elapsed_s:.0f} s", file=sys.stderr)


def _ramp(case: Case) -> Case:
    return dataclasses.replace(case, ramp=True)


def _ramp_caps(sc, v, node_times_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CPC's ramped thrust ceiling (N) and roll/pitch rate bound (rad/s) at our nodes' time fractions."""
    path = np.vstack([sc.start.position_m] + [w.center_m for w in sc.waypoints] + [sc.end.position_m])
    dist = np.linalg.norm(np.diff(path, axis=0), axis=1).sum() * node_times_s / node_times_s[-1]
    frac = np.clip(dist / CPC_RAMP_M, 0.0, 1.0)
    f_lo = min(CPC_RAMP_TWR * GRAVITY_MPS2 * v.mass_kg / 4, v.rotor_thrust_max_n)
    w_full = v.max_body_rate_radps[0]
    return f_lo + frac * (v.rotor_thrust_max_n - f_lo), CPC_RAMP_RATE_RADPS + frac * (w_full - CPC_RAMP_RATE_RADPS)


def _solve_ramped(case: Case, plan):
    """The case with CPC's ramp as per-node bounds (module docstring)."""
    import casadi as ca

    from morphquad.planning.reference.full_bound import _spec
    from morphquad.planning.reference.full_model import BODY_RATE, ROTOR_THRUST
    from morphquad.planning.reference.full_problem import build_nlp
    from morphquad.planning.reference.full_solve import SolverSettings, solve_staged
    from morphquad.planning.reference.full_warm import guess_from_plan

    sc, v, opts = case.scenario, case.vehicle, case.options
    t0 = time.perf_counter()
    spec = _spec(sc, v, sc.limits, opts)
    nlp = build_nlp(ca, spec)
    states, controls = guess_from_plan(spec, nlp.layout, plan)
    node_t = np.r_[0.0, np.cumsum(states[:-1, nlp.layout.segment_time] / spec.intervals_per_segment)]
    thrust_cap, rate_cap = _ramp_caps(sc, v, node_t)
    x_lo, u_lo = nlp.unpack(nlp.lbx)
    x_hi, u_hi = nlp.unpack(nlp.ubx)
    u_hi[:, ROTOR_THRUST] = np.minimum(u_hi[:, ROTOR_THRUST], thrust_cap[:-1, None])
    for axis in (0, 1):
        col_ = BODY_RATE.start + axis
        x_hi[:, col_] = np.minimum(x_hi[:, col_], rate_cap)
        x_lo[:, col_] = np.maximum(x_lo[:, col_], -rate_cap)
    controls[:, ROTOR_THRUST] = np.minimum(controls[:, ROTOR_THRUST], u_hi[:, ROTOR_THRUST])
    nlp = dataclasses.replace(nlp, lbx=nlp.pack(x_lo, u_lo), ubx=nlp.pack(x_hi, u_hi))
    settings = SolverSettings(
        max_iterations=opts.max_iterations, tolerance=opts.tolerance, mu_strategy=opts.barrier_updates[0]
    )
    out = solve_staged(ca, nlp, nlp.pack(states, controls), settings, "ramp", _log, t0)
    return out.lap_time_s, out.status, out.converged, time.perf_counter() - t0, out.iterations


STEPS = (
    ("free-end", "end within 0.3 m of the end position, any velocity (CPC: one more waypoint)", _free_end),
    ("tolerance", "waypoints within 0.316 m (CPC's 0.3 m plus its 0.01 m^2 slack)", _tolerance),
    ("x-frame", "twice the roll/pitch torque (CPC's X frame, 0.15 m per axis)", _x_frame),
    ("gravity", "g = 9.801 m/s^2 with the thrust ceiling of TWR 3.3 at 9.81", _gravity),
    ("yaw-rate", "|w_z| <= 0.3 rad/s (CPC's quad.yaml; a restriction)", _yaw_rate),
    ("min-height", "height >= 0.5 m (CPC; a restriction)", _min_height),
    ("ramp", "thrust and roll/pitch rate ramped over the first 35 m (CPC's quad.yaml; a restriction)", _ramp),
)


def _solve(label: str, what: str, case: Case, plan) -> dict:
    if case.ramp:
        lap, status, ok, wall, iterations = _solve_ramped(case, plan)
    else:
        full = full_dynamics_optimum(case.scenario, case.vehicle, plan, options=case.options, on_progress=_log)
        lap, status, ok = full.lap_time_s, full.status, full.success
        wall, iterations = full.wall_time_s, full.iterations
    print(f"{label}: {lap:.4f} s ({status}, {wall:.0f} s)", file=sys.stderr, flush=True)
    return {
        "step": label,
        "setting": what,
        "intervals": case.options.intervals_per_segment,
        "lap_s": lap,
        "vs_cpc_percent": 100.0 * (lap - CPC_REPORTED_S) / CPC_REPORTED_S,
        "status": status,
        "success": ok,
        "wall_s": wall,
        "iterations": iterations,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--intervals", type=int, default=40, help="RK4 intervals per segment of every row but the first")
    a = ap.parse_args()
    run = Run("full_cpc", "The full-dynamics Split-S optimum against CPC's, one difference at a time", __doc__)
    sc = load_scenario("split-s")
    v = load_vehicle(sc.vehicle)
    t0 = time.perf_counter()
    plan = Planner(PlannerOptions(rigid=True)).plan(sc, v)
    run.data["plan"] = {"lap_s": plan.lap_time_s, "wall_s": time.perf_counter() - t0}
    ours = Case(sc, v, FullBoundOptions(rigid=True))
    fine = Case(sc, v, FullBoundOptions(rigid=True, intervals_per_segment=a.intervals))
    cumulative = [
        _solve("ours", "morphquad bound --full split-s (16 intervals/segment)", ours, plan),
        _solve("intervals", f"{a.intervals} intervals/segment (CPC's example: 40 nodes per waypoint)", fine, plan),
    ]
    case = fine
    for label, what, change in STEPS:
        case = change(case)
        cumulative.append(_solve(f"+ {label}", what, case, plan))
    alone = [_solve(label, what, change(fine), plan) for label, what, change in STEPS]
    columns = [
        col("step"),
        col("setting"),
        col("intervals", "intervals/segment"),
        col("lap_s", "lap (s)", ".3f"),
        col("vs_cpc_percent", "vs CPC 17.56 s (%)", "+.2f"),
        col("status"),
        col("wall_s", "wall (s)", ".0f"),
    ]
    run.table("Cumulative: CPC's setting one difference at a time", columns, cumulative)
    run.table(f"Each difference alone ({a.intervals} intervals/segment)", columns, alone)
    run.print()
    run.write()


if __name__ == "__main__":
    main()
