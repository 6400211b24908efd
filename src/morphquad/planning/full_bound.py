"""Full-dynamics time-optimal reference (optional extra ``morphquad[reference]``: CasADi + IPOPT).

The rigid-body model with single-rotor thrusts as inputs, solved as one nonlinear program --
the formulation CPC (Foehn et al., Science Robotics 2021) solves, with the progress
assignment fixed: each segment between consecutive waypoints has its own duration ``T_j``
(a decision variable) split into ``N`` RK4 intervals, and waypoint ``j`` is passed at the end of
segment ``j``.  Fixing the assignment (instead of CPC's complementarity progress constraints)
keeps the NLP smooth and small; the price is that the order of the waypoints is given, which it
is here anyway.  Warm-started from our plan (states, inputs and segment times sampled from it),
so IPOPT starts feasible-ish and converges in minutes at most.

State ``x = (p, v, q, w)`` (world z up, quaternion body -> world, scalar first, body rates),
plus ``(l, l', alpha)`` for a morphing vehicle (eq. 4: ``l'' = a l' + b l + c alpha + d``, the
servo angle driven at a bounded rate ``alpha'``).  Inputs: the four rotor thrusts ``f_k`` in
the vehicle's range (and ``alpha'``).  Dynamics (eq. 1): ``v' = R e3 sum(f)/m - g e3 - c_d v
- c_q |v| v``, ``q' = q (x) (0, w) / 2``, ``J(l) w' = tau - J'(l) w - w x J(l) w`` with
``tau = (l (f2 - f4), l (f3 - f1), kappa (f1 - f2 + f3 - f4))``.  Path limits at every node:
body rates, the scenario's tilt, speed and minimum height; the arm range and servo limits.
Waypoints (balls): ``|p - o_j| <= delta_j - l`` at the segment end.  Start and end at rest,
level and in hover (the first and last intervals hold the weight with zero torque), the start
yaw 0, as our plans.  The rotor thrusts may step from interval to interval (the model has no
rotor dynamics, as CPC's), which a smooth polynomial plan cannot: on short hops that alone is
worth several percent.

Its lap time is what any planner with the same model and limits could reach (up to IPOPT's
local optimality and the RK4 discretisation), so the gap of our plans to it measures how much
the MINCO parametrisation and the penalty method leave on the table.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import OptionsError
from morphquad.extras import require
from morphquad.model.params import VehicleParams
from morphquad.scenarios.schema import Limits, Scenario

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class FullBoundOptions:
    """Options of :func:`full_dynamics_optimum`.

    Parameters
    ----------
    intervals_per_segment : int
        RK4 intervals per segment (default 16).
    max_iterations : int
        IPOPT iteration cap (default 3000).
    rigid : bool
        Fix the arm at ``arm_length_m`` (default: the maximum) for a morphing vehicle.
    arm_length_m : float or None
    retry_adaptive : bool
        When IPOPT's default monotone barrier update fails from the warm start (or ends slower
        than it), solve once more from the same start with ``mu_strategy="adaptive"`` (default
        True).  Measured from the plans of this release: Fig. 2 (b) morphing hit the iteration
        cap (3000, 36 s), adaptive solved it in 6 s (1.065 s); Split-S ended in
        ``Error_In_Step_Computation``, adaptive solved it in 241 s (17.789 s); random-4 fails
        both.  Adaptive is not better everywhere (Fig. 2 (a) morphing: monotone 0.858 s,
        adaptive ``Error_In_Step_Computation``), hence a retry, not the default.
    """

    intervals_per_segment: int = 16
    max_iterations: int = 3000
    rigid: bool = False
    arm_length_m: float | None = None
    retry_adaptive: bool = True

    def __post_init__(self) -> None:
        if not 2 <= int(self.intervals_per_segment) <= 200:
            raise OptionsError(f"intervals_per_segment must be in [2, 200], got {self.intervals_per_segment}")
        if not 1 <= int(self.max_iterations) <= 100_000:
            raise OptionsError(f"max_iterations must be in [1, 100000], got {self.max_iterations}")


@dataclass(frozen=True)
class FullBoundResult:
    """The full-dynamics optimum.

    Attributes
    ----------
    lap_time_s : float
    segment_times_s : ndarray (n + 1,)
    positions_m : ndarray (K + 1, 3)      the nodes
    rotor_thrust_n : ndarray (K, 4)
    arm_length_m : ndarray (K + 1,)
    status : str                          IPOPT's return status (and why it is not a reference)
    success : bool                        IPOPT converged, and not slower than the warm start
    iterations : int
    wall_time_s : float
    assumptions : tuple of str
    """

    lap_time_s: float
    segment_times_s: np.ndarray
    positions_m: np.ndarray
    rotor_thrust_n: np.ndarray
    arm_length_m: np.ndarray
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    assumptions: tuple[str, ...]


def _qmul(ca, q, r):
    return ca.vertcat(
        q[0] * r[0] - q[1] * r[1] - q[2] * r[2] - q[3] * r[3],
        q[0] * r[1] + q[1] * r[0] + q[2] * r[3] - q[3] * r[2],
        q[0] * r[2] - q[1] * r[3] + q[2] * r[0] + q[3] * r[1],
        q[0] * r[3] + q[1] * r[2] - q[2] * r[1] + q[3] * r[0],
    )


def _dynamics(ca, v: VehicleParams, morphing: bool, fixed_arm: float):
    """``x' = f(x, u)`` as a CasADi function (module docstring)."""
    nx, nu = (16, 5) if morphing else (13, 4)
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    vel, q, w = x[3:6], x[6:10], x[10:13]
    f = u[0:4]
    ell = x[13] if morphing else fixed_arm
    elld = x[14] if morphing else 0.0
    m, kappa = v.mass_kg, v.moment_coeff_nm_per_radps2 / v.thrust_coeff_n_per_radps2
    thrust = f[0] + f[1] + f[2] + f[3]
    qq = ca.sumsqr(q)  # the thrust axis from the normalised quaternion: RK4's norm drift earns no thrust
    zb = (
        ca.vertcat(
            2 * (q[1] * q[3] + q[0] * q[2]),
            2 * (q[2] * q[3] - q[0] * q[1]),
            q[0] ** 2 - q[1] ** 2 - q[2] ** 2 + q[3] ** 2,
        )
        / qq
    )
    speed = ca.sqrt(ca.sumsqr(vel) + 1e-9)
    acc = (
        zb * thrust / m
        - ca.vertcat(0, 0, GRAVITY_MPS2)
        - v.drag_coeff_per_s * vel
        - v.drag_quadratic_per_m * speed * vel
    )
    qd = 0.5 * _qmul(ca, q, ca.vertcat(0, w))
    jb, ja = np.asarray(v.inertia_base_kgm2, float), np.asarray(v.inertia_arm_kg, float)
    j = [jb[k] + ja[k] * ell**2 for k in range(3)]
    jd = [2 * ja[k] * ell * elld for k in range(3)]
    tau = ca.vertcat(ell * (f[1] - f[3]), ell * (f[2] - f[0]), kappa * (f[0] - f[1] + f[2] - f[3]))
    jw = ca.vertcat(j[0] * w[0], j[1] * w[1], j[2] * w[2])
    cross = ca.cross(w, jw)
    wd = ca.vertcat(*[(tau[k] - jd[k] * w[k] - cross[k]) / j[k] for k in range(3)])
    parts = [vel, acc, qd, wd]
    if morphing:
        assert v.arm is not None
        parts += [x[14], v.arm.dynamics.acceleration(x[13], x[14], x[15]), u[4]]  # eq. (4)
    return ca.Function("f", [x, u], [ca.vertcat(*parts)]), nx, nu


def _rk4(ca, f, x, u, dt):
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def full_dynamics_optimum(
    scenario: Scenario,
    vehicle: VehicleParams,
    warm_start=None,
    limits: Limits | None = None,
    options: FullBoundOptions | None = None,
) -> FullBoundResult:
    """Solve the full-dynamics minimum-time problem (module docstring).

    Parameters
    ----------
    warm_start : PlanResult, optional
        A plan of the same scenario and vehicle (strongly recommended: IPOPT starts from its
        states, rotor thrusts and segment times).

    Raises
    ------
    ExtraNotInstalledError
        CasADi is not installed.
    OptionsError
        A planar gate (the reference handles ball waypoints only).
    """
    require("reference")
    import casadi as ca

    from morphquad.flatness.map import flat_state

    opts = options or FullBoundOptions()
    lim = limits if limits is not None else scenario.limits
    if any(w.gate is not None for w in scenario.waypoints):
        raise OptionsError("the full-dynamics reference handles ball waypoints only; this scenario has planar gates")
    t0 = time.perf_counter()
    morphing = vehicle.arm is not None and not opts.rigid
    fixed_arm = float(opts.arm_length_m if opts.arm_length_m is not None else vehicle.arm_length_max_m)
    f, nx, nu = _dynamics(ca, vehicle, morphing, fixed_arm)
    n_wp = len(scenario.waypoints)
    n_seg, k_int = n_wp + 1, int(opts.intervals_per_segment)
    nk = n_seg * k_int
    opti = ca.Opti()
    X, U, T = opti.variable(nx, nk + 1), opti.variable(nu, nk), opti.variable(n_seg)
    opti.minimize(ca.sum1(T))
    opti.subject_to(T >= 0.02)
    f_lo, f_hi = vehicle.rotor_thrust_min_n, vehicle.rotor_thrust_max_n
    hover_each = vehicle.hover_rotor_thrust_n()  # N per rotor
    for j in range(n_seg):
        dt = T[j] / k_int
        for i in range(k_int):
            k = j * k_int + i
            opti.subject_to(X[:, k + 1] == _rk4(ca, f, X[:, k], U[:, k], dt))
        opti.subject_to(ca.sumsqr(X[6:10, (j + 1) * k_int]) == 1.0)  # unit quaternion at every waypoint
    opti.subject_to(opti.bounded(f_lo, ca.vec(U[0:4, :]), f_hi))
    rates = np.full(3, np.inf)
    if vehicle.max_body_rate_radps is not None:
        rates = np.minimum(rates, np.asarray(vehicle.max_body_rate_radps, float))
    if lim.max_body_rate_radps is not None:
        rates = np.minimum(rates, lim.max_body_rate_radps)
    for a in range(3):
        if np.isfinite(rates[a]):
            opti.subject_to(opti.bounded(-rates[a], X[10 + a, :], rates[a]))
    notes = [f"rotor thrust in [{f_lo:.3f}, {f_hi:.3f}] N", f"{k_int} RK4 intervals per segment"]
    if lim.max_tilt_deg is not None:  # 1 - 2 (qx^2 + qy^2) = cos(tilt)
        qn = ca.sum1(X[6:10, :] ** 2)
        opti.subject_to(1 - 2 * (X[7, :] ** 2 + X[8, :] ** 2) / qn >= np.cos(np.radians(lim.max_tilt_deg)))
        notes.append(f"tilt <= {lim.max_tilt_deg:g} deg")
    if lim.max_speed_mps is not None:
        opti.subject_to(ca.sum1(X[3:6, :] ** 2) <= lim.max_speed_mps**2)
    if lim.min_height_m is not None:
        opti.subject_to(X[2, :] >= lim.min_height_m)
    if lim.max_total_thrust_n is not None:
        opti.subject_to(ca.sum1(U[0:4, :]) <= lim.max_total_thrust_n)
    arm = vehicle.arm
    if morphing:
        assert arm is not None
        opti.subject_to(opti.bounded(vehicle.arm_length_min_m, X[13, :], vehicle.arm_length_max_m))
        opti.subject_to(opti.bounded(arm.servo_angle_min_rad, X[15, :], arm.servo_angle_max_rad))
        opti.subject_to(opti.bounded(-arm.servo_rate_max_radps, U[4, :], arm.servo_rate_max_radps))
        notes.append("arm length and servo angle as states (eq. 4), servo rate bounded")
    for j, w in enumerate(scenario.waypoints):
        k = (j + 1) * k_int
        reach = X[13, k] if morphing else fixed_arm
        opti.subject_to(ca.sumsqr(X[0:3, k] - w.center_m) <= (w.radius_m - reach) ** 2)
        if morphing:
            opti.subject_to(w.radius_m - reach >= 0.0)
        elif w.radius_m - fixed_arm < 0:
            raise OptionsError(f"waypoint {j}: the fixed arm {fixed_arm:g} m does not fit its {w.radius_m:g} m hole")
    # boundary states: at rest, level; start yaw 0
    s, e = scenario.start, scenario.end
    opti.subject_to(X[0:3, 0] == s.position_m)
    opti.subject_to(X[3:6, 0] == s.velocity_mps)
    opti.subject_to(X[6:10, 0] == np.array([1.0, 0.0, 0.0, 0.0]))
    opti.subject_to(X[10:13, 0] == 0)
    opti.subject_to(X[0:3, nk] == e.position_m)
    opti.subject_to(X[3:6, nk] == e.velocity_mps)
    opti.subject_to(X[7:9, nk] == 0)  # level (any yaw)
    opti.subject_to(X[10:13, nk] == 0)
    # and in hover there, as our plans (acceleration 0 at both ends): the first and last inputs
    # hold the weight with zero torque (thrust steps are free in between: no rotor dynamics)
    for col in (0, nk - 1):
        opti.subject_to(U[0:4, col] == hover_each)
    if morphing:
        assert arm is not None
        d = arm.dynamics
        l0 = s.arm_length_m if s.arm_length_m is not None else vehicle.arm_length_max_m
        opti.subject_to(X[13, 0] == l0)
        opti.subject_to(X[14, 0] == 0)
        a0 = d.servo_angle_for(l0, 0.0, 0.0)  # the static servo angle of l0
        opti.subject_to(X[15, 0] == float(np.clip(a0, arm.servo_angle_min_rad, arm.servo_angle_max_rad)))
        opti.subject_to(X[14, nk] == 0)
        if e.arm_length_m is not None:
            opti.subject_to(X[13, nk] == e.arm_length_m)
    # warm start
    if warm_start is not None:
        traj = warm_start.trajectory
        seg_t = np.diff(np.r_[0.0, [wp.time_s for wp in warm_start.waypoints[:n_wp]], traj.duration_s])
        seg_t = np.maximum(seg_t, 0.05)
        times = np.concatenate(
            [np.cumsum(np.r_[0.0, seg_t])[j] + seg_t[j] * np.arange(k_int) / k_int for j in range(n_seg)]
            + [[traj.duration_s]]
        )
        flat = traj.sample(np.minimum(times, traj.duration_s))
        st = flat_state(vehicle, flat, warm_start.flatness)
        q = st.quaternion_wxyz
        x0 = np.zeros((nx, nk + 1))
        x0[0:3] = flat.position_m.T
        x0[3:6] = flat.velocity_mps.T
        x0[6:10] = q.T
        x0[10:13] = st.body_rate_radps.T
        u0 = np.zeros((nu, nk))
        u0[0:4] = np.clip(st.rotor_thrust_n[:-1].T, f_lo, f_hi)
        if morphing:
            x0[13] = flat.arm_length_m
            x0[14] = flat.arm_rate_mps
            assert arm is not None
            x0[15] = np.clip(
                st.servo_angle_rad if st.servo_angle_rad is not None else 0.0,
                arm.servo_angle_min_rad,
                arm.servo_angle_max_rad,
            )
            u0[4] = st.servo_rate_radps[:-1] if st.servo_rate_radps is not None else 0.0
        opti.set_initial(X, x0)
        opti.set_initial(U, u0)
        opti.set_initial(T, seg_t)
        notes.append(f"warm-started from the plan ({traj.duration_s:.3f} s)")
    else:
        opti.set_initial(U[0:4, :], hover_each)
        opti.set_initial(X[6, :], 1.0)
        opti.set_initial(T, 1.0)
        path = np.vstack([s.position_m] + [w.center_m for w in scenario.waypoints] + [e.position_m])
        pts = np.concatenate(
            [np.linspace(path[j], path[j + 1], k_int, endpoint=False) for j in range(n_seg)] + [path[-1:]]
        )
        opti.set_initial(X[0:3, :], pts.T)
        if morphing:
            opti.set_initial(X[13, :], vehicle.arm_length_min_m)
    # IPOPT's default monotone barrier update first; if it fails from the warm start, its adaptive
    # update once more from the same start (FullBoundOptions.retry_adaptive)
    strategies = ("monotone", "adaptive") if opts.retry_adaptive else ("monotone",)
    failed = []
    for mu_strategy in strategies:
        opti.solver(
            "ipopt",
            {"print_time": False},
            {
                "print_level": 0,
                "max_iter": int(opts.max_iterations),
                "tol": 1e-6,
                "acceptable_tol": 1e-4,
                "sb": "yes",
                "mu_strategy": mu_strategy,
            },
        )
        try:
            sol = opti.solve()
            status, ok = sol.stats()["return_status"], True
            xs, us, ts = sol.value(X), sol.value(U), sol.value(T)
            iters = int(sol.stats().get("iter_count", 0))
        except RuntimeError:
            stats = opti.stats()
            status, ok = stats["return_status"], False
            xs, us, ts = opti.debug.value(X), opti.debug.value(U), opti.debug.value(T)
            iters = int(stats.get("iter_count", 0))
        ok = ok and status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        ts_arr = np.atleast_1d(np.asarray(ts, dtype=float))
        if ok and warm_start is not None and ts_arr.sum() > warm_start.lap_time_s * (1 + 1e-3):
            # the warm start is (up to RK4 error) a feasible point: a slower "optimum" is a worse local
            # solution, not a reference (seen with Solved_To_Acceptable_Level on a random track)
            status, ok = (
                f"{status}, but {ts_arr.sum():.3f} s is slower than the warm start's {warm_start.lap_time_s:.3f} s",
                False,
            )
        if ok:
            break
        failed.append(f"{mu_strategy}: {status}")
    if failed and ok:
        notes.append(f"IPOPT's monotone barrier update failed ({failed[0]}); solved with the adaptive one")
    if not ok:
        status = "; ".join(failed) if len(failed) > 1 else status
        log.warning("full-dynamics reference of %s: %s", scenario.name, status)
    x_arr = np.asarray(xs, dtype=float).reshape(nx, nk + 1)
    u_arr = np.asarray(us, dtype=float).reshape(nu, nk)
    return FullBoundResult(
        lap_time_s=float(ts_arr.sum()),
        segment_times_s=ts_arr,
        positions_m=x_arr[0:3].T.copy(),
        rotor_thrust_n=u_arr[0:4].T.copy(),
        arm_length_m=np.array(x_arr[13], dtype=float) if morphing else np.full(nk + 1, fixed_arm),
        status=str(status),
        success=bool(ok),
        iterations=iters,
        wall_time_s=time.perf_counter() - t0,
        assumptions=tuple(notes),
    )
