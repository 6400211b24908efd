"""Tracking metrics of a flown plan: errors, constraint activity, gate clearances, timing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.control.dual_loop import ControllerTrace
from morphquad.control.reference import tilt_angles_from_z
from morphquad.flatness.map import flat_state
from morphquad.model.rotation import attitude_error_rad, euler_zyx_to_quat, quat_to_euler_zyx, quat_to_rotmat
from morphquad.planning.result import PlanResult
from morphquad.sim.log import SimLog


@dataclass(frozen=True)
class GateFlyby:
    """How the flown trajectory passed one waypoint.

    Attributes
    ----------
    index : int
    time_s : float           time of closest approach (within the plan's pass time +- 0.5 s)
    distance_m : float       |p - o| then
    arm_length_m : float     flown arm length then
    clearance_m : float      delta - l - |p - o| (> 0: the frame passed inside the hole)
    """

    index: int
    time_s: float
    distance_m: float
    arm_length_m: float
    clearance_m: float


@dataclass(frozen=True)
class FlightMetrics:
    """Tracking metrics (the ``track --json`` fields).

    Attributes
    ----------
    position_rmse_m, position_max_error_m : float
    attitude_rmse_rad : float             geodesic angle to the planned attitude (yaw-0 tilt)
    arm_length_rmse_m : float
    rotor_saturation_fraction : float     inner steps whose wrench request was saturated
    qp_fallbacks : int
    controller_step_us : dict             median / p99 of outer, inner and outer+inner steps
    flight_time_s, sim_wall_time_s : float
    max_rotor_speed_radps, min_rotor_speed_radps : float   actual extremes
    max_tilt_rad : float
    max_servo_rate_radps : float
    gates : tuple of GateFlyby
    """

    position_rmse_m: float
    position_max_error_m: float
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

    @property
    def all_gates_passed(self) -> bool:
        """Every flown clearance positive."""
        return all(g.clearance_m > 0 for g in self.gates)


def flight_metrics(log: SimLog, plan: PlanResult, trace: ControllerTrace, sim_wall_time_s: float) -> FlightMetrics:
    """Compare a flight with its plan (the reference is held at the end point after the lap)."""
    traj = plan.trajectory
    t = log.time_s
    ref = traj.sample(np.minimum(t, traj.duration_s))
    err = np.linalg.norm(log.position_m - ref.position_m, axis=1)
    st = flat_state(plan.vehicle, ref)
    roll, pitch = tilt_angles_from_z(quat_to_rotmat(st.quaternion_wxyz)[:, :, 2])
    q_ref = euler_zyx_to_quat(roll, pitch, np.zeros_like(roll))
    euler = quat_to_euler_zyx(log.quaternion_wxyz)
    q_fly = euler_zyx_to_quat(euler[:, 0], euler[:, 1], np.zeros_like(roll))
    att_err = attitude_error_rad(q_fly, q_ref)
    gates = []
    for w in plan.waypoints:
        win = np.flatnonzero(np.abs(t - w.time_s) <= 0.5)
        if win.size == 0:  # the flight ended before this gate: judge it on the closest sample flown
            win = np.arange(t.size)
        d = np.linalg.norm(log.position_m[win] - w.center_m, axis=1)
        k = win[np.argmin(d)]
        dist = float(np.linalg.norm(log.position_m[k] - w.center_m))
        ell = float(log.arm_length_m[k])
        gates.append(GateFlyby(w.index, float(t[k]), dist, ell, w.radius_m - ell - dist))
    arr = trace.arrays()
    outer_us, inner_us = arr["outer_us"], arr["inner_us"]
    ratio = max(1, int(round(len(inner_us) / max(len(outer_us), 1))))
    combined = outer_us + inner_us[::ratio][: len(outer_us)]
    z = quat_to_rotmat(log.quaternion_wxyz)[:, :, 2]
    servo_rate = np.abs(np.diff(log.servo_angle_rad)) / np.diff(t)
    return FlightMetrics(
        position_rmse_m=float(np.sqrt(np.mean(err**2))),
        position_max_error_m=float(err.max()),
        attitude_rmse_rad=float(np.sqrt(np.mean(att_err**2))),
        arm_length_rmse_m=float(np.sqrt(np.mean((log.arm_length_m - ref.arm_length_m) ** 2))),
        rotor_saturation_fraction=float(np.mean(arr["saturated"])) if arr["saturated"].size else 0.0,
        qp_fallbacks=int(trace.qp_fallbacks),
        controller_step_us={
            "median": float(np.median(combined)), "p99": float(np.percentile(combined, 99)),
            "outer_median": float(np.median(outer_us)), "outer_p99": float(np.percentile(outer_us, 99)),
            "inner_median": float(np.median(inner_us)), "inner_p99": float(np.percentile(inner_us, 99)),
            "inner_steps_per_outer": ratio,
        },
        flight_time_s=float(t[-1]),
        sim_wall_time_s=float(sim_wall_time_s),
        max_rotor_speed_radps=float(log.rotor_speed_radps.max()),
        min_rotor_speed_radps=float(log.rotor_speed_radps.min()),
        max_tilt_rad=float(np.arccos(np.clip(z[:, 2], -1, 1)).max()),
        max_servo_rate_radps=float(servo_rate.max()) if servo_rate.size else 0.0,
        gates=tuple(gates))
