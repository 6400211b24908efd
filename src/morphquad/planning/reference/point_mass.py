"""Point-mass minimum-time reference (optional extra ``morphquad[reference]``: CasADi + IPOPT).

The point mass ``p'' = u - g e3`` with the mass-normalised thrust vector ``u`` in the vehicle's
range (``|u| in [4 f_min / m, 4 f_max / m]``) and the scenario's limits (tilt:
``u_x^2 + u_y^2 <= tan^2(tilt) u_z^2``; speed; minimum height; total thrust) must pass every
waypoint ball at a segment end with the most permissive centre radius (``delta - l_min`` for a
morphing vehicle, ``delta - l`` for a rigid one) and reach the end state.  A point mass ignores
rotation, so its minimum time lower-bounds every planner with those limits.

Direct collocation with free segment durations: each segment has ``K`` intervals of equal length
and a constant thrust vector per interval, whose motion is integrated exactly.  Piecewise-constant
thrust is a restriction of the continuous problem (the discrete optimum converges to the
continuous one from above as ``K`` grows), while path limits are imposed at the nodes; on the
built-in scenarios the default ``K = 30`` per segment is within 0.02 % of ``K = 90``
(seven-stage: 10.0447 s vs 10.0433 s).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.extras import available, require
from morphquad.model.params import VehicleParams
from morphquad.scenarios.schema import Limits, Scenario


def reference_available() -> bool:
    """True when CasADi (with IPOPT) is installed (a broken install raises)."""
    return available("reference")


def require_reference() -> None:
    """Raise :class:`~morphquad.errors.ExtraNotInstalledError` unless CasADi is installed."""
    require("reference")


@dataclass(frozen=True, kw_only=True)
class BoundOptions:
    """Options of :func:`point_mass_bound`.

    Parameters
    ----------
    intervals_per_segment : int
        Collocation intervals between consecutive waypoints (default 30).
    rigid : bool
        Use the fixed arm (``arm_length_m``, default the maximum) instead of the shortest one.
    arm_length_m : float or None
    use_thrust_floor : bool
        Impose the rotors' minimum total thrust (default True; SPEC-NOTES' 10.04 s ignores it).
    max_iterations : int
        IPOPT iteration cap (default 3000).
    """

    intervals_per_segment: int = 30
    rigid: bool = False
    arm_length_m: float | None = None
    use_thrust_floor: bool = True
    max_iterations: int = 3000


@dataclass(frozen=True)
class BoundResult:
    """Point-mass minimum time.

    Attributes
    ----------
    lap_time_s : float
    segment_times_s : ndarray (n + 1,)
    path_length_m : float
    positions_m : ndarray (N, 3)   collocation nodes
    status : str                   IPOPT's return status
    success : bool
    wall_time_s : float
    assumptions : tuple of str     the limits it used
    """

    lap_time_s: float
    segment_times_s: np.ndarray
    path_length_m: float
    positions_m: np.ndarray
    status: str
    success: bool
    wall_time_s: float
    assumptions: tuple[str, ...]


POSITION = slice(0, 3)
"""The point mass's state ``(p, v)``: position, m (world, z up) ..."""
VELOCITY = slice(3, 6)
"""... and velocity, m/s."""


def _centre_radii(scenario: Scenario, vehicle: VehicleParams, opts: BoundOptions) -> tuple[np.ndarray, float, int]:
    """How far from each waypoint's centre the point may pass, m; the arm used; planar gates."""
    holes = np.array([w.radius_m for w in scenario.waypoints], dtype=float)
    if opts.rigid or vehicle.is_rigid:
        arm = opts.arm_length_m if opts.arm_length_m is not None else vehicle.arm_length_max_m
    else:
        arm = vehicle.arm_length_min_m
    # a planar gate relaxes to the ball around its opening (the centre anywhere within the
    # circumradius): the bound stays a lower bound of the frame-in-gate problem
    planar = np.array([w.gate is not None for w in scenario.waypoints], dtype=bool)
    return np.where(planar, holes, np.maximum(holes - arm, 0.0)), float(arm), int(planar.sum())


def _thrust_range(vehicle: VehicleParams, lim: Limits, opts: BoundOptions) -> tuple[float, float]:
    """Mass-normalised thrust range ``[a_min, a_max]``, m/s^2."""
    a_max = 4.0 * vehicle.rotor_thrust_max_n / vehicle.mass_kg
    if lim.max_total_thrust_n is not None:
        a_max = min(a_max, lim.max_total_thrust_n / vehicle.mass_kg)
    a_min = 4.0 * vehicle.rotor_thrust_min_n / vehicle.mass_kg if opts.use_thrust_floor else 0.0
    return a_min, a_max


def _path_limits(ca, opti, X, U, lim: Limits, a_range: tuple[float, float], notes: list[str]) -> None:
    """Thrust range, tilt, speed and height at every node / interval."""
    a_min, a_max = a_range
    un2 = ca.sum1(U**2)
    opti.subject_to(un2 <= a_max**2)
    if a_min > 0:
        opti.subject_to(un2 >= a_min**2)
    if lim.max_tilt_deg is not None:
        tan2 = math.tan(math.radians(lim.max_tilt_deg)) ** 2
        opti.subject_to(U[0, :] ** 2 + U[1, :] ** 2 <= tan2 * U[2, :] ** 2)
        opti.subject_to(U[2, :] >= 0)
        notes.append(f"tilt <= {lim.max_tilt_deg:g} deg")
    if lim.max_speed_mps is not None:
        opti.subject_to(ca.sum1(X[VELOCITY, :] ** 2) <= lim.max_speed_mps**2)
        notes.append(f"speed <= {lim.max_speed_mps:g} m/s")
    if lim.min_height_m is not None:
        opti.subject_to(X[2, :] >= lim.min_height_m)
        notes.append(f"height >= {lim.min_height_m:g} m")


def _straight_guess(scenario: Scenario, k_int: int, a_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Straight lines through the centres at a nominal speed: states (6, K + 1), segment times."""
    centers = np.array([w.center_m for w in scenario.waypoints], dtype=float).reshape(-1, 3)
    pts = np.vstack([scenario.start.position_m, centers, scenario.end.position_m])
    seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    t_guess = np.maximum(2.0 * np.sqrt(seg_len / (0.5 * a_max)), 0.2)
    n_seg = len(pts) - 1
    guess = np.zeros((6, n_seg * k_int + 1))
    for j in range(n_seg):
        for i in range(k_int + 1):
            w = i / k_int
            k = j * k_int + i
            guess[POSITION, k] = (1 - w) * pts[j] + w * pts[j + 1]
            guess[VELOCITY, k] = (pts[j + 1] - pts[j]) / t_guess[j]
    return guess, t_guess


def point_mass_bound(
    scenario: Scenario, vehicle: VehicleParams, limits: Limits | None = None, options: BoundOptions | None = None
) -> BoundResult:
    """Solve the point-mass minimum-time problem (module docstring).

    Raises
    ------
    ExtraNotInstalledError
        When CasADi is not installed.
    """
    require("reference")
    import casadi as ca

    opts = options or BoundOptions()
    lim = limits if limits is not None else scenario.limits
    t0 = time.perf_counter()
    k_int = int(opts.intervals_per_segment)
    centers = np.array([w.center_m for w in scenario.waypoints], dtype=float).reshape(-1, 3)
    radius, arm, n_planar = _centre_radii(scenario, vehicle, opts)
    n_seg = centers.shape[0] + 1
    a_min, a_max = _thrust_range(vehicle, lim, opts)
    notes = [f"thrust/mass in [{a_min:.3f}, {a_max:.3f}] m/s^2", f"centre radius = hole - {arm:g} m"]
    if n_planar:
        notes.append(f"{n_planar} planar gates relaxed to the ball around their opening")
    opti = ca.Opti()
    nn = n_seg * k_int
    X, U, T = opti.variable(6, nn + 1), opti.variable(3, nn), opti.variable(n_seg)
    g = np.array([0.0, 0.0, GRAVITY_MPS2])
    opti.minimize(ca.sum1(T))
    opti.subject_to(T >= 1e-3)
    for j in range(n_seg):  # constant thrust per interval, integrated exactly
        dt = T[j] / k_int
        for i in range(k_int):
            k = j * k_int + i
            acc = U[:, k] - g
            opti.subject_to(X[POSITION, k + 1] == X[POSITION, k] + X[VELOCITY, k] * dt + 0.5 * acc * dt * dt)
            opti.subject_to(X[VELOCITY, k + 1] == X[VELOCITY, k] + acc * dt)
        if j < n_seg - 1:
            opti.subject_to(ca.sumsqr(X[POSITION, (j + 1) * k_int] - centers[j]) <= radius[j] ** 2)
    _path_limits(ca, opti, X, U, lim, (a_min, a_max), notes)
    opti.subject_to(X[POSITION, 0] == scenario.start.position_m)
    opti.subject_to(X[VELOCITY, 0] == scenario.start.velocity_mps)
    opti.subject_to(X[POSITION, nn] == scenario.end.position_m)
    opti.subject_to(X[VELOCITY, nn] == scenario.end.velocity_mps)
    guess, t_guess = _straight_guess(scenario, k_int, a_max)
    opti.set_initial(X, guess)
    opti.set_initial(U, np.tile(g[:, None], (1, nn)))
    opti.set_initial(T, t_guess)
    opti.solver(
        "ipopt", {"print_time": False}, {"print_level": 0, "max_iter": opts.max_iterations, "tol": 1e-8, "sb": "yes"}
    )
    try:
        sol = opti.solve()
        status, ok = sol.stats()["return_status"], True
        xs, ts = sol.value(X), sol.value(T)
    except RuntimeError:
        status, ok = opti.stats()["return_status"], False
        xs, ts = opti.debug.value(X), opti.debug.value(T)
    ts_arr = np.atleast_1d(np.asarray(ts, dtype=float))
    pos = np.asarray(xs, dtype=float)[POSITION].T
    return BoundResult(
        float(ts_arr.sum()),
        ts_arr,
        float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum()),
        pos,
        str(status),
        ok and status in ("Solve_Succeeded", "Solved_To_Acceptable_Level"),
        time.perf_counter() - t0,
        tuple(notes),
    )
