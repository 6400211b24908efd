"""Starting points of the planner's stages (paper Sec. III.E): the straight-line initial guess and
the split of a coarse plan into the refinement stage's pieces.
"""

from __future__ import annotations

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import MorphquadError
from morphquad.flatness.map import FlatnessOptions, flat_state
from morphquad.model.params import VehicleParams
from morphquad.planning.gates import GateSet
from morphquad.planning.maps import ball_inverse, tau_from_time
from morphquad.planning.options import PlannerOptions
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.problem import DIM, TrajectoryProblem
from morphquad.scenarios.schema import Scenario


def initial_guess(problem: TrajectoryProblem, scenario: Scenario, gates: GateSet, opts: PlannerOptions,
                   vehicle: VehicleParams) -> np.ndarray:
    lay = problem.layout
    n = gates.centers.shape[0]
    pts = np.vstack([scenario.start.position_m, gates.centers, scenario.end.position_m])
    # pass points toward the inside of each corner
    u = np.zeros((n, 3))
    for i in range(n):
        a = pts[i] - pts[i + 1]
        b = pts[i + 2] - pts[i + 1]
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        if na > 1e-9 and nb > 1e-9:
            bis = a / na + b / nb
            if np.linalg.norm(bis) > 1e-9:
                u[i] = bis / np.linalg.norm(bis)
    frac = opts.corner_cut_fraction
    q = ball_inverse(frac * u)
    s = np.zeros(n if lay.morphing else 0)
    # straight-line pass points (for the time allocation and free points)
    r0 = 0.5 * (gates.r_min + gates.r_max)
    passes = gates.centers + frac * r0[:, None] * u
    path = np.vstack([scenario.start.position_m, passes, scenario.end.position_m])
    dist = np.linalg.norm(np.diff(path, axis=0), axis=1)
    acc = opts.initial_accel_mps2 or 0.5 * GRAVITY_MPS2 * np.sqrt(max(vehicle.thrust_to_weight**2 - 1.0, 0.25))
    seg_t = np.maximum(2.0 * np.sqrt(dist / acc), 0.3)
    ks = problem.segment_pieces
    tau = tau_from_time(np.repeat(seg_t / ks, ks))
    ell_wp = problem.radius - r0 if lay.morphing else np.full(n, problem.fixed_arm_m)
    ell_path = np.concatenate([[problem.head[0, 3]], ell_wp, [problem.tail[0, 3] if not lay.free_end_arm
                                                            else 0.5 * (vehicle.arm_length_min_m + vehicle.arm_length_max_m)]])
    xi = []
    for j in range(n + 1):
        for m in range(1, ks[j]):
            w = m / ks[j]
            p = (1 - w) * path[j] + w * path[j + 1]
            ell = (1 - w) * ell_path[j] + w * ell_path[j + 1]
            xi.append(np.r_[p, ell][: lay.free_dim])
    xi = np.array(xi).reshape(-1, lay.free_dim)
    e = np.zeros(1 if lay.free_end_arm else 0)
    x0 = lay.join(tau, q, s, xi, e, np.zeros(lay.sizes[5]))
    if not lay.plan_yaw:
        return x0
    # initial heading: turn with the thrust axis, psi' = -W3, so that the body yaw rate starts near 0
    try:
        ev = problem.evaluate(x0, need_grad=False)[2]
    except MorphquadError:
        return x0
    traj = PolyTrajectory(ev.coefficients, ev.durations_s)
    t = np.linspace(0.0, traj.duration_s, 40 * traj.num_pieces + 1)
    w_z = flat_state(vehicle, traj.sample(t), problem.flat_options).body_rate_radps[:, 2]
    psi = -np.concatenate([[0.0], np.cumsum(0.5 * (w_z[1:] + w_z[:-1]) * np.diff(t))])
    knots = np.append(np.cumsum(ev.durations_s)[:-1], traj.duration_s)
    return lay.join(tau, q, s, xi, e, np.interp(knots, t, psi))


def pieces_by_rotation(traj: PolyTrajectory, vehicle: VehicleParams, per_piece_rad: float, k_min: int,
                        k_max: int, flat_options: FlatnessOptions | None = None) -> np.ndarray:
    """Pieces per segment from how far the thrust axis turns in it (integral of the tilt rate
    ``|(w_x, w_y)|`` over the coarse piece): one piece per ``per_piece_rad``, k_min..k_max."""
    n = 64
    local = np.linspace(0.0, 1.0, n)
    t = (traj.start_times_s[:, None] + local[None, :] * traj.durations_s[:, None]).ravel()
    w = np.linalg.norm(flat_state(vehicle, traj.sample(t), flat_options).body_rate_radps[:, :2],
                       axis=1).reshape(-1, n)
    turn = np.trapezoid(w, dx=1.0 / (n - 1), axis=1) * traj.durations_s
    return np.clip(np.rint(turn / per_piece_rad), k_min, max(k_min, k_max)).astype(np.int64)


def refined_guess(coarse: TrajectoryProblem, x_coarse: np.ndarray, fine: TrajectoryProblem) -> np.ndarray:
    """Split every coarse piece (one per segment) into the fine structure's equal-time pieces,
    interior points from the coarse plan."""
    c_ev = coarse.evaluate(x_coarse, need_grad=False)[2]
    traj = PolyTrajectory(c_ev.coefficients, c_ev.durations_s)
    _, q, s, _, e, _ = coarse.layout.split(x_coarse)
    ks = fine.segment_pieces
    durations = np.repeat(c_ev.durations_s / ks, ks)
    # every interior point of the fine structure, in time order, and the end
    t_int = np.cumsum(durations)[:-1]
    d = traj.derivatives(t_int, 0)[0]
    free = np.ones(fine.M - 1, dtype=bool)
    free[fine.waypoint_rows] = False
    xi = d[free, : fine.layout.free_dim]
    yaw = np.r_[d[:, DIM], traj.derivatives([traj.duration_s], 0)[0, 0, DIM]] if fine.layout.plan_yaw else ()
    return fine.layout.join(tau_from_time(durations), q, s, xi, e, yaw)
