"""Initial guesses of the full-dynamics NLP: from a plan, from a coarser solution, or a line.

From a plan, each segment (between waypoint passes) is split into ``K`` equal intervals; the
nodes take the plan's states through the flatness map (eqs. 7-8) and each interval holds the
rotor thrusts *averaged* over it (8 samples), which keeps the RK4 defects of the guess small
(the thrust at the interval's start would give the body rates a defect of tens of rad/s where
the plan's torque changes fast).
"""

from __future__ import annotations

import numpy as np

from morphquad.planning.reference.full_model import (
    BODY_RATE,
    POSITION,
    QUATERNION,
    ROTOR_THRUST,
    VELOCITY,
    StageLayout,
)
from morphquad.planning.reference.full_problem import MIN_SEGMENT_TIME_S, ProblemSpec

THRUST_SAMPLES_PER_INTERVAL = 8


def segment_times_of(plan, n_segments: int) -> np.ndarray:
    """The plan's time between consecutive waypoint passes (n_segments,), s."""
    passes = [wp.time_s for wp in plan.waypoints[: n_segments - 1]]
    seg = np.diff(np.r_[0.0, passes, plan.trajectory.duration_s])
    return np.maximum(seg, MIN_SEGMENT_TIME_S)


def _node_times(seg_t: np.ndarray, k_int: int) -> np.ndarray:
    starts = np.cumsum(np.r_[0.0, seg_t])
    inner = [starts[j] + seg_t[j] * np.arange(k_int) / k_int for j in range(len(seg_t))]
    return np.concatenate([*inner, [starts[-1]]])


def _plan_states(plan, times: np.ndarray):
    from morphquad.flatness.map import flat_state

    flat = plan.trajectory.sample(np.clip(times, 0.0, plan.trajectory.duration_s))
    return flat, flat_state(plan.vehicle, flat, plan.flatness)


def guess_from_plan(spec: ProblemSpec, lay: StageLayout, plan) -> tuple[np.ndarray, np.ndarray]:
    """``states (K + 1, nx)`` and ``controls (K, nu)`` sampled from ``plan`` (module docstring)."""
    k_int, v = spec.intervals_per_segment, spec.vehicle
    seg_t = segment_times_of(plan, spec.n_segments)
    times = _node_times(seg_t, k_int)
    dts = np.diff(times)
    flat, st = _plan_states(plan, times)
    x = np.zeros((len(times), lay.nx))
    x[:, POSITION], x[:, VELOCITY] = flat.position_m, flat.velocity_mps
    x[:, QUATERNION], x[:, BODY_RATE] = st.quaternion_wxyz, st.body_rate_radps
    x[:, lay.segment_time] = np.r_[dts, dts[-1]] * k_int
    u = np.zeros((len(dts), lay.nu))
    frac = (np.arange(THRUST_SAMPLES_PER_INTERVAL) + 0.5) / THRUST_SAMPLES_PER_INTERVAL
    inner = (times[:-1, None] + dts[:, None] * frac[None, :]).ravel()
    thrust = _plan_states(plan, inner)[1].rotor_thrust_n.reshape(len(dts), -1, 4).mean(axis=1)
    u[:, ROTOR_THRUST] = np.clip(thrust, v.rotor_thrust_min_n, v.rotor_thrust_max_n)
    u[:, lay.segment_step] = np.diff(x[:, lay.segment_time])
    if lay.morphing:
        arm = v.arm
        assert arm is not None and lay.servo_rate is not None
        servo = st.servo_angle_rad if st.servo_angle_rad is not None else np.zeros(len(times))
        x[:, lay.arm_length], x[:, lay.arm_rate] = flat.arm_length_m, flat.arm_rate_mps
        x[:, lay.servo_angle] = np.clip(servo, arm.servo_angle_min_rad, arm.servo_angle_max_rad)
        u[:, lay.servo_rate] = np.diff(x[:, lay.servo_angle]) / dts
    return x, u


def guess_straight(spec: ProblemSpec, lay: StageLayout) -> tuple[np.ndarray, np.ndarray]:
    """Hover along straight lines through the waypoint centres, 1 s per segment."""
    sc, v, k_int = spec.scenario, spec.vehicle, spec.intervals_per_segment
    path = np.vstack([sc.start.position_m] + [w.center_m for w in sc.waypoints] + [sc.end.position_m])
    pts = [np.linspace(path[j], path[j + 1], k_int, endpoint=False) for j in range(spec.n_segments)]
    x = np.zeros((spec.n_intervals + 1, lay.nx))
    x[:, POSITION] = np.concatenate([*pts, path[-1:]])
    x[:, QUATERNION] = (1.0, 0.0, 0.0, 0.0)
    x[:, lay.segment_time] = 1.0
    u = np.zeros((spec.n_intervals, lay.nu))
    u[:, ROTOR_THRUST] = v.hover_rotor_thrust_n()
    if lay.morphing:
        x[:, lay.arm_length] = v.arm_length_min_m
    return x, u


def refine_guess(
    states: np.ndarray, controls: np.ndarray, lay: StageLayout, coarse_k: int, fine_k: int
) -> tuple[np.ndarray, np.ndarray]:
    """A solution with ``coarse_k`` intervals per segment resampled to ``fine_k``.

    Per segment: states linearly interpolated in time between the coarse nodes (quaternions
    renormalised), controls held from the coarse interval that contains each fine interval's
    midpoint, segment durations kept.
    """
    n_seg = controls.shape[0] // coarse_k
    s_coarse = np.arange(coarse_k + 1) / coarse_k
    s_fine = np.arange(fine_k) / fine_k
    mid = np.minimum(((np.arange(fine_k) + 0.5) / fine_k * coarse_k).astype(int), coarse_k - 1)
    xs, us = [], []
    for j in range(n_seg):
        seg = states[j * coarse_k : (j + 1) * coarse_k + 1]
        xs.append(np.column_stack([np.interp(s_fine, s_coarse, seg[:, c]) for c in range(lay.nx)]))
        us.append(controls[j * coarse_k + mid])
    x = np.vstack([*xs, states[-1:]])
    u = np.vstack(us)
    x[:, QUATERNION] /= np.linalg.norm(x[:, QUATERNION], axis=1, keepdims=True)
    seg_t = states[: n_seg * coarse_k : coarse_k, lay.segment_time]
    x[:, lay.segment_time] = np.r_[np.repeat(seg_t, fine_k), seg_t[-1]]
    u[:, lay.segment_step] = np.diff(x[:, lay.segment_time])
    return x, u
