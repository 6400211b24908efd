"""Tracking metrics of a flown plan: errors, constraint activity, gate clearances, timing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.control.dual_loop import ControllerTrace
from morphquad.flatness.map import flat_state
from morphquad.flight.autopilot import EstimateLog
from morphquad.model.rotation import attitude_error_rad, quat_to_rotmat
from morphquad.planning.result import PlanResult
from morphquad.sim.log import SimLog


@dataclass(frozen=True)
class GateFlyby:
    """How the flown trajectory passed one crossing (a ball or a gate section).

    Attributes
    ----------
    index : int              the crossing (as in the plan's ``waypoints``)
    time_s : float           ball: time of closest approach; gate: time the centre crossed the
                             gate's plane (flight time, within the plan's pass time +- 0.5 s on
                             the controller's reference clock)
    distance_m : float       |p - o| then
    arm_length_m : float     flown arm length then
    clearance_m : float      how far the flown frame stayed inside (> 0: it passed), measured
                             like the plan's (:meth:`~morphquad.scenarios.crossings.Crossing.clearance_m`)
                             with the flown attitude and arm length; a gate whose plane was not
                             crossed in the window gets minus the closest distance to it
    waypoint, section : int
    shape : str
    crossed : bool           a gate's plane was crossed in the window (always True for a ball)
    tilt_to_normal_deg, bank_in_plane_deg : float   flown attitude at a gate (NaN for a ball)
    """

    index: int
    time_s: float
    distance_m: float
    arm_length_m: float
    clearance_m: float
    waypoint: int = -1
    section: int = 0
    shape: str = "ball"
    crossed: bool = True
    tilt_to_normal_deg: float = float("nan")
    bank_in_plane_deg: float = float("nan")


def gate_flybys(log: SimLog, plan: PlanResult, reference_time_s: np.ndarray | None = None) -> tuple[GateFlyby, ...]:
    """The flown frame at every crossing of ``plan`` (:class:`GateFlyby`); ``reference_time_s``
    (the log's samples on the controller's reference clock, default the log's time) places the
    windows around the pass times."""
    from morphquad.scenarios.crossings import Crossing

    t = log.time_s
    tau = t if reference_time_s is None else reference_time_s
    z_all = quat_to_rotmat(log.quaternion_wxyz)[:, :, 2]
    fm = float(plan.vehicle.frame_margin_m)
    out = []
    for w in plan.waypoints:
        c = w.crossing if w.crossing is not None else Crossing(w.index, 0, "ball", w.center_m, w.radius_m)
        win = np.flatnonzero(np.abs(tau - w.time_s) <= 0.5)
        if win.size == 0:  # the flight ended before this gate: judge it on the samples flown
            win = np.arange(t.size)
        if c.is_ball:
            k = win[np.argmin(np.linalg.norm(log.position_m[win] - c.center_m, axis=1))]
            p, z, ell, tk, crossed = log.position_m[k], z_all[k], float(log.arm_length_m[k]), float(t[k]), True
        else:
            s = c.plane_offset_m(log.position_m[win])
            j = np.flatnonzero((s[:-1] * s[1:] <= 0) & (s[:-1] != s[1:]))
            crossed = j.size > 0
            if crossed:
                j0 = j[np.argmin(np.abs(t[win[j]] - w.time_s))]
                f = s[j0] / (s[j0] - s[j0 + 1])
                a, b = win[j0], win[j0 + 1]
                p = log.position_m[a] + f * (log.position_m[b] - log.position_m[a])
                z = z_all[a] + f * (z_all[b] - z_all[a])
                z = z / np.linalg.norm(z)
                ell = float(log.arm_length_m[a] + f * (log.arm_length_m[b] - log.arm_length_m[a]))
                tk = float(t[a] + f * (t[b] - t[a]))
            else:
                k = win[np.argmin(np.abs(s))]
                p, z, ell, tk = log.position_m[k], z_all[k], float(log.arm_length_m[k]), float(t[k])
        clear = float(c.clearance_m(p, z, [ell], fm)[0])
        if not crossed:
            clear = min(clear, 0.0) - float(np.abs(c.plane_offset_m(p))[0])
        tilt, bank = (float(x[0]) for x in c.attitude_deg(z))
        out.append(
            GateFlyby(
                w.index,
                tk,
                float(np.linalg.norm(p - c.center_m)),
                ell,
                clear,
                c.waypoint,
                c.section,
                c.shape,
                crossed,
                tilt,
                bank,
            )
        )
    return tuple(out)


@dataclass(frozen=True)
class FlightMetrics:
    """Tracking metrics (the ``track --json`` fields).

    Attributes
    ----------
    position_rmse_m, position_max_error_m : float
                                          position error to the reference the controller flew:
                                          the plan at the controller's reference clock
    position_rmse_settled_m : float       position RMSE after the first ``SETTLE_S`` (0.5 s: the
                                          initial offset has been taken out)
    attitude_rmse_rad : float             geodesic angle to the planned attitude (the flatness
                                          map's, heading included)
    arm_length_rmse_m : float
    rotor_saturation_fraction : float     inner steps whose wrench request was saturated
    qp_fallbacks : int
    controller_step_us : dict             median / p99 of outer, inner and outer+inner steps
    flight_time_s, sim_wall_time_s : float
    max_rotor_speed_radps, min_rotor_speed_radps : float   actual extremes
    max_tilt_rad : float
    max_servo_rate_radps : float
    gates : tuple of GateFlyby
    estimation_position_rmse_m, estimation_velocity_rmse_mps, estimation_attitude_rmse_rad : float
        Error of the estimate the controller flew on against the truth (0 with ideal sensors).
    nis_mean : float                      mean normalised innovation of the pose updates (6 for
                                          a consistent filter; NaN with ideal sensors)
    pose_updates_rejected : int
    aborted : bool                        the flight was stopped (divergence)
    map_clearance_m : float or None       a plan through a map: the smallest distance from the
                                          flown frame to the raw points, m (negative: a point
                                          inside it; :mod:`morphquad.flight.map_check`)
    lap_flown_s : float                   flight time at which the controller's reference reached
                                          the end of the lap (the plan's lap time when the flight
                                          kept the plan's pace; NaN when it never did)
    time_scale_min : float                the slowest rate of the reference's clock
                                          (:mod:`morphquad.control.progress`; 1: the plan's pace)
    """

    position_rmse_m: float
    position_max_error_m: float
    position_rmse_settled_m: float
    attitude_rmse_rad: float
    arm_length_rmse_m: float
    rotor_saturation_fraction: float
    qp_fallbacks: int
    controller_step_us: dict
    flight_time_s: float
    sim_wall_time_s: float
    max_rotor_speed_radps: float
    min_rotor_speed_radps: float
    max_tilt_rad: float
    max_servo_rate_radps: float
    gates: tuple[GateFlyby, ...]
    estimation_position_rmse_m: float = 0.0
    estimation_velocity_rmse_mps: float = 0.0
    estimation_attitude_rmse_rad: float = 0.0
    nis_mean: float = float("nan")
    pose_updates_rejected: int = 0
    aborted: bool = False
    map_clearance_m: float | None = None
    lap_flown_s: float = float("nan")
    time_scale_min: float = 1.0

    @property
    def all_gates_passed(self) -> bool:
        """Every flown clearance positive."""
        return all(g.clearance_m > 0 for g in self.gates)


SETTLE_S = 0.5
"""The settled RMSE ignores the first half second (the initial offset of the flight)."""


def _estimation_errors(log: SimLog, est: EstimateLog) -> tuple[float, float, float]:
    if est.time_s.size == 0:
        return 0.0, 0.0, 0.0
    dt = log.time_s[1] - log.time_s[0] if log.time_s.size > 1 else 1e-3
    idx = np.clip(np.rint(est.time_s / dt).astype(int), 0, log.time_s.size - 1)
    ep = np.linalg.norm(est.position_m - log.position_m[idx], axis=1)
    ev = np.linalg.norm(est.velocity_mps - log.velocity_mps[idx], axis=1)
    ea = attitude_error_rad(est.quaternion_wxyz, log.quaternion_wxyz[idx])
    return tuple(float(np.sqrt(np.mean(e**2))) for e in (ep, ev, ea))  # type: ignore[return-value]


def flight_metrics(
    log: SimLog, plan: PlanResult, trace: ControllerTrace, sim_wall_time_s: float, estimates: EstimateLog | None = None
) -> FlightMetrics:
    """Compare a flight with its plan (the reference is held at the end point after the lap)."""
    traj = plan.trajectory
    t = log.time_s
    arr = trace.arrays()
    tau = t
    if arr["reference_time_s"].size:  # the reference the controller flew: the plan at its clock
        tau = np.interp(t, arr["inner_time_s"], arr["reference_time_s"])
    ref = traj.sample(np.minimum(tau, traj.duration_s))
    err = np.linalg.norm(log.position_m - ref.position_m, axis=1)
    st = flat_state(plan.vehicle, ref, plan.flatness)
    att_err = attitude_error_rad(log.quaternion_wxyz, st.quaternion_wxyz)
    gates = gate_flybys(log, plan, tau)
    outer_us, inner_us = arr["outer_us"], arr["inner_us"]
    ratio = max(1, int(round(len(inner_us) / max(len(outer_us), 1))))
    combined = outer_us + inner_us[::ratio][: len(outer_us)]
    z = quat_to_rotmat(log.quaternion_wxyz)[:, :, 2]
    servo_rate = np.abs(np.diff(log.servo_angle_rad)) / np.diff(t)
    settled = err[t >= SETTLE_S] if np.any(t >= SETTLE_S) else err
    e_p, e_v, e_a = _estimation_errors(log, estimates) if estimates is not None else (0.0, 0.0, 0.0)
    nis = estimates.nis if estimates is not None else np.zeros(0)
    return FlightMetrics(
        position_rmse_m=float(np.sqrt(np.mean(err**2))),
        position_max_error_m=float(err.max()),
        position_rmse_settled_m=float(np.sqrt(np.mean(settled**2))),
        attitude_rmse_rad=float(np.sqrt(np.mean(att_err**2))),
        arm_length_rmse_m=float(np.sqrt(np.mean((log.arm_length_m - ref.arm_length_m) ** 2))),
        rotor_saturation_fraction=float(np.mean(arr["saturated"])) if arr["saturated"].size else 0.0,
        qp_fallbacks=int(trace.qp_fallbacks),
        controller_step_us={
            "median": float(np.median(combined)),
            "p99": float(np.percentile(combined, 99)),
            "outer_median": float(np.median(outer_us)),
            "outer_p99": float(np.percentile(outer_us, 99)),
            "inner_median": float(np.median(inner_us)),
            "inner_p99": float(np.percentile(inner_us, 99)),
            "inner_steps_per_outer": ratio,
        },
        flight_time_s=float(t[-1]),
        sim_wall_time_s=float(sim_wall_time_s),
        max_rotor_speed_radps=float(log.rotor_speed_radps.max()),
        min_rotor_speed_radps=float(log.rotor_speed_radps.min()),
        max_tilt_rad=float(np.arccos(np.clip(z[:, 2], -1, 1)).max()),
        max_servo_rate_radps=float(servo_rate.max()) if servo_rate.size else 0.0,
        gates=tuple(gates),
        estimation_position_rmse_m=e_p,
        estimation_velocity_rmse_mps=e_v,
        estimation_attitude_rmse_rad=e_a,
        nis_mean=float(np.mean(nis)) if nis.size else float("nan"),
        pose_updates_rejected=int(estimates.rejected) if estimates is not None else 0,
        aborted=bool(log.aborted),
        lap_flown_s=lap_flown(t, tau, traj.duration_s),
        time_scale_min=_slowest(arr["inner_time_s"], arr["reference_time_s"]),
    )


def lap_flown(t: np.ndarray, tau: np.ndarray, lap_s: float) -> float:
    """Flight time at which the reference's clock reached the end of the lap (NaN: never)."""
    j = np.flatnonzero(tau >= lap_s - 1e-9)
    return float(t[j[0]]) if j.size else float("nan")


def _slowest(t: np.ndarray, tau: np.ndarray) -> float:
    """The slowest rate of the reference's clock (1: the plan's pace throughout)."""
    if t.size < 2:
        return 1.0
    rate = np.diff(tau) / np.maximum(np.diff(t), 1e-12)
    return float(min(rate.min(), 1.0))
