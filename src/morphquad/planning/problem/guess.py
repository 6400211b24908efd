"""Starting points of the planner's stages (paper Sec. III.E): the straight-line initial guess and
the split of a coarse plan into the refinement stage's pieces.
"""

from __future__ import annotations

import logging

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import MorphquadError
from morphquad.flatness.map import FlatnessOptions, flat_state
from morphquad.model.params import VehicleParams
from morphquad.planning.kernels.maps import ball_inverse, polygon_map, tau_from_time
from morphquad.planning.options import GuessOptions
from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.problem.gates import BALL, GateSet
from morphquad.planning.problem.trajectory_problem import DIM, TrajectoryProblem
from morphquad.scenarios.schema import Scenario

log = logging.getLogger(__name__)


INITIAL_SLOWDOWNS = (1.0, 1.5, 2.25, 3.4, 5.0)
"""Time-allocation factors tried in turn until the initial guess is a defined trajectory."""


def initial_guess(
    problem: TrajectoryProblem, scenario: Scenario, gates: GateSet, opts: GuessOptions, vehicle: VehicleParams
) -> np.ndarray:
    """The first decision vector: pass points toward the inside of each corner, a time per segment
    from a bang-bang estimate.  Where that allocation is so tight that the minimum-snap curve
    needs more than free fall somewhere (a flatness singularity: no thrust direction exists),
    the times are stretched (:data:`INITIAL_SLOWDOWNS`) until the cost is defined; the optimiser
    then shortens them again."""
    for slow in INITIAL_SLOWDOWNS[:-1]:
        x = _initial_guess(problem, scenario, gates, opts, vehicle, slow)
        try:
            problem.evaluate(x, need_grad=False)
        except MorphquadError as exc:
            log.info("%s: initial guess at %.2fx the time allocation undefined (%s)", scenario.name, slow, exc)
            continue
        return x
    return _initial_guess(problem, scenario, gates, opts, vehicle, INITIAL_SLOWDOWNS[-1])


def _initial_guess(
    problem: TrajectoryProblem,
    scenario: Scenario,
    gates: GateSet,
    opts: GuessOptions,
    vehicle: VehicleParams,
    slowdown: float,
) -> np.ndarray:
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
    ball = gates.kinds == BALL
    r0 = 0.5 * (gates.r_min + gates.r_max)
    q, passes = gate_variables(gates, u, opts.corner_cut_fraction)
    s = np.zeros(n if lay.morphing else 0)
    # straight-line pass points (for the time allocation and free points)
    path = np.vstack([scenario.start.position_m, passes, scenario.end.position_m])
    dist = np.linalg.norm(np.diff(path, axis=0), axis=1)
    acc = opts.initial_accel_mps2 or 0.5 * GRAVITY_MPS2 * np.sqrt(max(vehicle.thrust_to_weight**2 - 1.0, 0.25))
    seg_t = slowdown * np.maximum(2.0 * np.sqrt(dist / acc), 0.3)
    ks = problem.segment_pieces
    tau = tau_from_time(np.repeat(seg_t / ks, ks))
    ell_wp = np.where(ball, problem.radius - r0, r0) if lay.morphing else np.full(n, problem.fixed_arm_m)
    ell_path = np.concatenate(
        [
            [problem.head[0, 3]],
            ell_wp,
            [
                problem.tail[0, 3]
                if not lay.free_end_arm
                else 0.5 * (vehicle.arm_length_min_m + vehicle.arm_length_max_m)
            ],
        ]
    )
    free_points: list[np.ndarray] = []
    for j in range(n + 1):
        for m in range(1, ks[j]):
            w = m / ks[j]
            p = (1 - w) * path[j] + w * path[j + 1]
            ell = (1 - w) * ell_path[j] + w * ell_path[j + 1]
            free_points.append(np.r_[p, ell][: lay.free_dim])
    xi = np.array(free_points).reshape(-1, lay.free_dim)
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


def gate_variables(gates: GateSet, directions: np.ndarray, fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """The crossing variables ``q`` (packed) of a first guess and their pass points (n, 3): a
    ball's point at ``fraction`` of its radius along the unit ``directions`` (n, 3) from its
    centre; a planar gate's near its vertices' centroid, the weights a little uneven so that a
    symmetric track does not start on a saddle (a level frame's roll gradient is 0)."""
    r0 = 0.5 * (gates.r_min + gates.r_max)
    q_parts, passes = [], gates.centers.copy()
    for i in range(gates.size):
        if gates.kinds[i] == BALL:
            q_parts.append(ball_inverse(fraction * directions[i : i + 1])[0])
            passes[i] = gates.centers[i] + fraction * r0[i] * directions[i]
        else:
            m = int(gates.qsize[i])
            xi = 1.0 + 0.05 * np.arange(m) / m
            q_parts.append(xi)
            passes[i] = polygon_map(xi, np.ascontiguousarray(gates.vertices[i, :m]))
    return (np.concatenate(q_parts) if q_parts else np.zeros(0)), passes


def pieces_by_rotation(
    traj: PolyTrajectory,
    vehicle: VehicleParams,
    per_piece_rad: float,
    k_min: int,
    k_max: int,
    flat_options: FlatnessOptions | None = None,
    segment_pieces: np.ndarray | None = None,
) -> np.ndarray:
    """Pieces per segment from how far the thrust axis turns in it (integral of the tilt rate
    ``|(w_x, w_y)|`` over the coarse plan's pieces of the segment, ``segment_pieces`` of them,
    default one each): one piece per ``per_piece_rad``, k_min..k_max."""
    n = 64
    local = np.linspace(0.0, 1.0, n)
    t = (traj.start_times_s[:, None] + local[None, :] * traj.durations_s[:, None]).ravel()
    w = np.linalg.norm(flat_state(vehicle, traj.sample(t), flat_options).body_rate_radps[:, :2], axis=1).reshape(-1, n)
    turn = np.trapezoid(w, dx=1.0 / (n - 1), axis=1) * traj.durations_s
    if segment_pieces is not None:
        turn = _segment_sums(turn, segment_pieces)
    return np.clip(np.rint(turn / per_piece_rad), k_min, max(k_min, k_max)).astype(np.int64)


def _segment_sums(per_piece: np.ndarray, segment_pieces: np.ndarray) -> np.ndarray:
    """Sum of a per-piece quantity (M,) over each segment's ``segment_pieces`` pieces, (n + 1,)."""
    return np.add.reduceat(per_piece, np.concatenate([[0], np.cumsum(segment_pieces)[:-1]]))


def refined_guess(coarse: TrajectoryProblem, x_coarse: np.ndarray, fine: TrajectoryProblem) -> np.ndarray:
    """Split every segment of the coarse plan into the fine structure's equal-time pieces,
    interior points from the coarse plan (:func:`_detour_for_roll` moves those next to a gate
    the coarse frame does not fit)."""
    traj = coarse.trajectory(x_coarse)
    _, q, s, _, e, _ = coarse.layout.split(x_coarse)
    ks = fine.segment_pieces
    durations = np.repeat(_segment_sums(traj.durations_s, coarse.segment_pieces) / ks, ks)
    # every interior point of the fine structure, in time order, and the end
    t_int = np.cumsum(durations)[:-1]
    d = traj.derivatives(t_int, 0)[0]
    free = np.ones(fine.M - 1, dtype=bool)
    free[fine.waypoint_rows] = False
    _detour_for_roll(coarse, traj, fine, d)
    xi = d[free, : fine.layout.free_dim]
    yaw = np.r_[d[:, DIM], traj.derivatives([traj.duration_s], 0)[0, 0, DIM]] if fine.layout.plan_yaw else ()
    return fine.layout.join(tau_from_time(durations), q, s, xi, e, yaw)


DETOUR_FRACTION = 0.01
"""Lateral detour of the refinement's guess next to a gate the coarse plan's frame misses, as a
fraction of the segment's length (:func:`_detour_for_roll`): enough to break the symmetry of a
level frame (``narrow-multigate``, rigid, is infeasible without it), small enough that the
refinement does not start from accelerations it cannot recover from."""


def _narrow_axis(vertices: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The in-plane unit direction across which the opening (V, 3) is narrowest (world)."""
    c = vertices.mean(axis=0)
    a = vertices[1] - vertices[0]
    a = a - (a @ normal) * normal
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    best, axis = np.inf, a
    for ang in np.linspace(0.0, np.pi, 90, endpoint=False):
        u = np.cos(ang) * a + np.sin(ang) * b
        w = float(np.ptp((vertices - c) @ u))
        if w < best:
            best, axis = w, u
    return axis


def _body_z_at(problem: TrajectoryProblem, traj: PolyTrajectory, t_s: float) -> np.ndarray:
    from morphquad.model.rotation import quat_to_rotmat

    st = flat_state(problem.vehicle, traj.sample([t_s]), problem.flat_options)
    return quat_to_rotmat(st.quaternion_wxyz)[0, :, 2]


def _detour_for_roll(
    coarse: TrajectoryProblem, traj: PolyTrajectory, fine: TrajectoryProblem, points: np.ndarray
) -> None:
    """Break the symmetry a gate the frame only passes banked would otherwise leave.

    A level frame's clearance has zero gradient with respect to its bank, so from a straight
    approach the optimiser cannot discover that rolling (which needs lateral acceleration at the
    crossing) lets it pass.  Where the coarse plan's frame misses a planar gate even with the
    shortest arm, the interior
    points of the two segments beside it are pushed sideways along the opening's narrow axis by
    ``DETOUR_FRACTION`` of the segment's length (``sin`` profile, zero at the segment's ends): the
    path then curves toward the gate and banks at the crossing.  ``points`` (M - 1, D) is edited.
    """
    from morphquad.planning.problem.check import crossing_passes

    g = coarse.gates
    if not g.frame or not g.any_planar:
        return
    t_cross = np.cumsum(traj.durations_s)[coarse.waypoint_rows]
    passes, _ = crossing_passes(traj, coarse.vehicle, coarse.flat_options, g.crossings, t_cross)
    ks = fine.segment_pieces
    first = np.concatenate([[0], np.cumsum(ks)])  # piece index where each segment starts
    ends = np.vstack([coarse.head[0, :3], traj.derivatives(t_cross, 0)[0][:, :3], coarse.tail[0, :3]])
    for k, wp in enumerate(passes):
        c = g.crossings[k]
        if c.is_ball or wp.clearance_m >= 0:
            continue
        zb = _body_z_at(coarse, traj, wp.time_s)
        if c.clearance_m(wp.position_m, zb, [g.r_min[k]], g.frame_margin_m)[0] >= 0:
            continue  # contracting the arms is enough: no need to bank
        assert c.normal is not None  # a planar crossing
        axis = _narrow_axis(g.vertices[k, : g.nvert[k]], c.normal)
        for j in (k, k + 1):  # the segments ending and starting at the crossing
            length = float(np.linalg.norm(ends[j + 1] - ends[j]))
            for m in range(1, ks[j]):
                row = first[j] + m - 1  # interior point m of segment j among the M - 1
                points[row, :3] += DETOUR_FRACTION * length * np.sin(np.pi * m / ks[j]) * axis
