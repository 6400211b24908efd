"""The dense verdict of a trajectory: every constraint on a dense grid and how the frame passes
every crossing.

The planner optimises the constraints at its quadrature nodes only; a plan is called feasible by
this check: ``check_samples_per_piece`` equal steps per piece through the flatness map against
the true limits (:meth:`~morphquad.planning.problem.constraints.ConstraintSet.check`), and the frame
at each crossing time with the planned attitude and arm length
(:meth:`~morphquad.scenarios.crossings.Crossing.clearance_m`, the same test the flown check uses).
The same grid tells the planner where its nodes miss a peak (:func:`underresolved`,
:func:`piece_excess`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from morphquad.flatness.map import FlatnessOptions, FlatState, flat_state
from morphquad.flatness.outputs import FlatOutputs
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat
from morphquad.planning.kernels.sampling import sample_local
from morphquad.planning.polynomial import PolyTrajectory, derivative_table, flat_outputs
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.result import ConstraintCheck, WaypointPass
from morphquad.scenarios.crossings import Crossing

if TYPE_CHECKING:
    from morphquad.planning.problem.gates import GateSet
    from morphquad.planning.problem.trajectory_problem import TrajectoryProblem

CLEARANCE_TOLERANCE_M = 1e-6
"""Largest negative clearance the verdict accepts (a ball's map is exact; a gate's frame fit is
held by the optimiser to its clearance margin, typically 1 mm, well inside this)."""


def crossing_passes(
    traj: PolyTrajectory,
    vehicle: VehicleParams,
    flatness: FlatnessOptions | None,
    items: tuple[Crossing, ...],
    times_s: np.ndarray,
    *,
    point_model: bool = False,
    passes: bool = True,
) -> tuple[tuple[WaypointPass, ...], ConstraintCheck]:
    """The :class:`WaypointPass` of every crossing at its planned time, and the ``gate_clearance``
    check (``excess`` = the worst negative clearance, m).

    ``point_model`` judges the centre only (TOGT's model, ``PlannerOptions.point_gates``): the
    reach is 0 instead of the arm length plus the frame margin.  ``passes=False`` gives the check
    alone (and no passes): the planner's checks between its rounds."""
    times_s = np.asarray(times_s, dtype=float)
    flat = traj.sample(times_s)
    st = flat_state(vehicle, flat, flatness)
    z = quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]
    fm = 0.0 if point_model else float(vehicle.frame_margin_m)
    out = []
    worst = -np.inf
    for k, c in enumerate(items):
        p, ell = flat.position_m[k], float(flat.arm_length_m[k])
        clear = float(c.clearance_m(p, z[k], [0.0 if point_model else ell], fm)[0])
        worst = max(worst, -clear)
        if not passes:
            continue
        dist = float(np.linalg.norm(p - c.center_m))
        if c.is_ball:
            allowed = float(c.radius_m - (0.0 if point_model else ell) - fm)
            used = dist / allowed if allowed > 0 else float("inf")
        else:
            allowed = used = float("nan")
        tilt, bank = (float(a[0]) for a in c.attitude_deg(z[k]))
        out.append(
            WaypointPass(
                k,
                float(times_s[k]),
                p,
                ell,
                c.center_m,
                c.radius_m,
                dist,
                allowed,
                clear,
                used,
                waypoint=c.waypoint,
                section=c.section,
                shape=c.shape,
                tilt_to_normal_deg=tilt,
                bank_in_plane_deg=bank,
                crossing=c,
            )
        )
    if not items:
        worst = 0.0
    return tuple(out), ConstraintCheck("gate_clearance", "m", 0.0, -worst, worst, worst, CLEARANCE_TOLERANCE_M)


def waypoint_passes(
    traj: PolyTrajectory, gates: GateSet, problem: TrajectoryProblem, *, passes: bool = True
) -> tuple[tuple[WaypointPass, ...], ConstraintCheck]:
    """:func:`crossing_passes` of ``gates`` at the times the trajectory of ``problem`` reaches them."""
    t_wp = np.cumsum(traj.durations_s)[problem.waypoint_rows]
    return crossing_passes(
        traj,
        problem.vehicle,
        problem.flat_options,
        gates.crossings,
        t_wp,
        point_model=not gates.frame,
        passes=passes,
    )


def sample_pieces(traj: PolyTrajectory, piece: np.ndarray, local: np.ndarray) -> FlatOutputs:
    """Flat outputs at the fractions ``local`` (N,) of the pieces ``piece`` (N,) of ``traj``: the
    compiled :func:`~morphquad.planning.kernels.sampling.sample_local` (the dense checks sample
    thousands of points several times per plan)."""
    tau = local * traj.durations_s[piece]
    c = traj.coefficients
    d = sample_local(c, piece, tau, derivative_table(c.shape[1], 4), 5)
    return flat_outputs(traj.start_times_s[piece] + tau, d)


def dense_samples(
    traj: PolyTrajectory, vehicle: VehicleParams, flat_options: FlatnessOptions | None, samples_per_piece: int
) -> tuple[FlatOutputs, FlatState]:
    """Flat outputs and states on the dense grid, ``samples_per_piece`` per piece, piece-major."""
    k = samples_per_piece
    piece = np.repeat(np.arange(traj.num_pieces), k)
    flat = sample_pieces(traj, piece, np.tile(np.linspace(0.0, 1.0, k), traj.num_pieces))
    return flat, flat_state(vehicle, flat, flat_options)


def sample_checks(
    flat: FlatOutputs, st: FlatState, traj: PolyTrajectory, check_set: ConstraintSet, problem: TrajectoryProblem
) -> tuple[ConstraintCheck, ...]:
    """The checks of the dense samples ``flat``, ``st`` and the gate clearance at the crossings."""
    return check_set.check(flat, st) + (waypoint_passes(traj, problem.gates, problem, passes=False)[1],)


def dense_check(
    traj: PolyTrajectory, check_set: ConstraintSet, problem: TrajectoryProblem, samples_per_piece: int
) -> tuple[ConstraintCheck, ...]:
    """Every check of ``traj`` on the dense grid of ``samples_per_piece`` per piece."""
    flat, st = dense_samples(traj, problem.vehicle, problem.flat_options, samples_per_piece)
    return sample_checks(flat, st, traj, check_set, problem)


def piece_excess(
    flat: FlatOutputs, st: FlatState, traj: PolyTrajectory, check_set: ConstraintSet
) -> tuple[np.ndarray, np.ndarray]:
    """Worst excess of every constraint per piece, (M, C), over the dense samples ``flat``,
    ``st`` (piece-major); their tolerances (C,)."""
    h, tol = check_set.excess(flat, st)
    return h.reshape(traj.num_pieces, -1, h.shape[1]).max(axis=1), tol


def underresolved(
    traj: PolyTrajectory,
    check_set: ConstraintSet,
    problem: TrajectoryProblem,
    samples_per_piece: int,
    gap_factor: float,
) -> np.ndarray:
    """Whether each piece's quadrature nodes miss a peak (M,): some limit is exceeded on the dense
    grid (``samples_per_piece`` per piece), by more than ``gap_factor`` times its tolerance beyond
    the worst of the piece's nodes."""
    flat, st = dense_samples(traj, problem.vehicle, problem.flat_options, samples_per_piece)
    dense, tol = piece_excess(flat, st, traj, check_set)
    counts = problem.samples_per_piece
    local = np.concatenate([np.linspace(0.0, 1.0, k + 1) for k in counts])
    owner = np.repeat(np.arange(traj.num_pieces), counts + 1)
    nodes_flat = sample_pieces(traj, owner, local)
    h, _ = check_set.excess(nodes_flat, flat_state(problem.vehicle, nodes_flat, problem.flat_options))
    nodes = np.zeros_like(dense)  # a node's excess below 0 counts as 0: only peaks above the limit
    np.maximum.at(nodes, owner, h)
    return ((dense > tol) & (dense - nodes > gap_factor * tol)).any(axis=1)


def path_summary(traj: PolyTrajectory) -> tuple[float, float, float]:
    """Path length (m, the trapezoidal integral of the speed) and the smallest and largest arm
    length (m) on ``max(2000, 64 M)`` equal steps of ``traj``."""
    dense_t = np.linspace(0.0, traj.duration_s, max(2000, 64 * traj.num_pieces))
    piece, tau = traj.locate(dense_t)
    d = sample_local(traj.coefficients, piece, tau, derivative_table(traj.coefficients.shape[1], 1), 2)
    speed = np.linalg.norm(d[1, :, :3], axis=1)
    return float(np.trapezoid(speed, dense_t)), float(d[0, :, 3].min()), float(d[0, :, 3].max())
