"""The samples a flight log gives (time-major, morphquad's frames) and the resampling helpers of
the ULog and bag readers (:mod:`morphquad.flight_logs` documents the topics)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.errors import InputFileError


@dataclass(frozen=True, kw_only=True)
class LogTopics:
    """Where each quantity is read (defaults: the tables of the module docstring)."""

    ulog_position: str = "vehicle_local_position"
    ulog_attitude: str = "vehicle_attitude"
    ulog_esc: str = "esc_status"
    ulog_debug_array: str = "debug_array"
    debug_array_name: str = "morph"
    ros_odometry: str = "/odometry"
    ros_rotor_speeds: str = "/rotor_speeds"
    ros_arm: str = "/arm/joint_states"
    servo_joint: str = "servo"
    arm_joint: str = "arm"


@dataclass(frozen=True)
class ArmSamples:
    """Servo angle and arm length over time: ``t_s (N,)`` s, ``servo_angle_rad (N,)``, ``arm_length_m (N,)``."""

    t_s: np.ndarray
    servo_angle_rad: np.ndarray
    arm_length_m: np.ndarray


@dataclass(frozen=True)
class DragSamples:
    """The samples of :func:`~morphquad.model.aero_identification.identify_aero`.

    Attributes
    ----------
    t_s : (N,)
    velocity_mps : (N, 3)            world
    quaternion_wxyz : (N, 4)         body -> world
    rotor_thrust_n : (N, 4)          ``k_T w^2`` from the measured rotor speeds
    acceleration_mps2 : (N, 3) or None   world (None: the fit differentiates the velocity)
    """

    t_s: np.ndarray
    velocity_mps: np.ndarray
    quaternion_wxyz: np.ndarray
    rotor_thrust_n: np.ndarray
    acceleration_mps2: np.ndarray | None


def resample(t_to: np.ndarray, t_from: np.ndarray, values: np.ndarray, what: str) -> np.ndarray:
    """Linear interpolation of ``values (M, ...)`` at ``t_from (M,)`` onto ``t_to (N,)``."""
    order = np.argsort(t_from, kind="stable")
    t_from, values = t_from[order], values[order]
    keep = np.r_[True, np.diff(t_from) > 0]
    t_from, values = t_from[keep], values[keep]
    if t_from.size < 2:
        raise InputFileError(f"{what}: fewer than two samples")
    flat = values.reshape(values.shape[0], -1)
    out = np.column_stack([np.interp(t_to, t_from, flat[:, j]) for j in range(flat.shape[1])])
    return out.reshape((t_to.size,) + values.shape[1:])


def common_span(base_t: np.ndarray, *others: np.ndarray) -> np.ndarray:
    """The entries of ``base_t`` inside every other stream's time span (a boolean mask)."""
    if base_t.size == 0 or any(o.size == 0 for o in others):
        raise InputFileError("a topic the fit needs has no samples")
    lo = max(float(o.min()) for o in others)
    hi = min(float(o.max()) for o in others)
    return (base_t >= lo) & (base_t <= hi)


def unit_quaternions(q: np.ndarray) -> np.ndarray:
    """Rows renormalised, the sign of each made continuous with the previous (for interpolation)."""
    q = np.array(q, dtype=float)
    n = np.linalg.norm(q, axis=1, keepdims=True)
    if np.any(~np.isfinite(n)) or np.any(n < 1e-6):
        raise InputFileError("attitude: zero or non-finite quaternion")
    q /= n
    flip = np.r_[False, np.sum(q[1:] * q[:-1], axis=1) < 0]
    sign = np.where(np.logical_xor.accumulate(flip), -1.0, 1.0)
    return q * sign[:, None]
