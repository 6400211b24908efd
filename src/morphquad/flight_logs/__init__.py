"""Flight logs in: PX4 ULog (``pyulog``) and ROS 2 bags (``rosbags``) as the samples ``identify`` fits.

:func:`read_arm_log` and :func:`read_drag_log` return the same time-major samples as the CSV
readers of :mod:`morphquad.model.identification` and :mod:`morphquad.model.aero_identification`,
in morphquad's frames (world z-up read as ENU, body FLU; :mod:`morphquad.link.frames`
converts PX4's NED / FRD).  Every stream is resampled (linearly; quaternions renormalised) onto
the time stamps of the first topic listed below, over the span all topics cover.

PX4 ULog (``.ulg``) topics and fields:

=========== ========================================= =============================================
fit         topic                                     fields (unit, frame)
=========== ========================================= =============================================
drag        ``vehicle_local_position``                ``vx vy vz`` (m/s NED), ``ax ay az`` (m/s^2 NED)
drag        ``vehicle_attitude``                      ``q[0..3]`` (FRD -> NED, w first)
drag        ``esc_status``                            ``esc[0..3].esc_rpm`` (rpm; thrust ``k_T w^2``)
arm         ``debug_array`` named ``morph``           ``data[4]`` arm length (m), ``data[5]`` servo
                                                      angle (rad): the link's telemetry message
                                                      (DEBUG_FLOAT_ARRAY) as PX4 logs it
=========== ========================================= =============================================

ROS 2 bags (a rosbag2 folder, or its ``.db3`` / ``.mcap`` file; ROS 1 ``.bag`` too), types from
the standard message set, header stamps (the bag's receive time where a stamp is zero):

=========== ========================================= =============================================
fit         topic (type)                              fields (unit, frame)
=========== ========================================= =============================================
drag        ``/odometry`` (nav_msgs/msg/Odometry)     ``pose.pose.orientation`` (FLU -> ENU),
                                                      ``twist.twist.linear`` (m/s, body: REP-105's
                                                      child frame, rotated to the world here)
drag        ``/rotor_speeds`` (sensor_msgs/msg/       ``velocity[0..3]`` (rad/s)
            JointState)
arm         ``/arm/joint_states`` (sensor_msgs/msg/   ``position`` of the joints named ``servo``
            JointState)                               (rad) and ``arm`` (m)
=========== ========================================= =============================================

The topic names are :class:`LogTopics` fields, so a log with other names can be read too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphquad.errors import InputFileError
from morphquad.model.params import VehicleParams

ULOG_SUFFIXES = (".ulg",)
BAG_SUFFIXES = (".db3", ".mcap", ".bag")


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


def log_format(path: str | Path) -> str | None:
    """``"ulog"``, ``"bag"`` or None (anything else: a CSV for the CSV readers)."""
    p = Path(path)
    if p.suffix.lower() in ULOG_SUFFIXES:
        return "ulog"
    if p.suffix.lower() in BAG_SUFFIXES or (p.is_dir() and (p / "metadata.yaml").is_file()):
        return "bag"
    return None


def read_arm_log(path: str | Path, topics: LogTopics | None = None) -> ArmSamples:
    """The arm samples of a ULog or a ROS bag (module docstring).

    Raises
    ------
    InputFileError
        Not a log, unreadable, or a topic / field missing (named), or too few samples.
    """
    kind = _kind(path)
    topics = topics or LogTopics()
    if kind == "ulog":
        from morphquad.flight_logs.ulog import ulog_arm

        return ulog_arm(Path(path), topics)
    from morphquad.flight_logs.rosbag import bag_arm

    return bag_arm(Path(path), topics)


def read_drag_log(path: str | Path, vehicle: VehicleParams, topics: LogTopics | None = None) -> DragSamples:
    """The drag samples of a ULog or a ROS bag (module docstring); thrust from ``vehicle``'s ``k_T``.

    Raises
    ------
    InputFileError
    """
    kind = _kind(path)
    topics = topics or LogTopics()
    if kind == "ulog":
        from morphquad.flight_logs.ulog import ulog_drag

        return ulog_drag(Path(path), vehicle, topics)
    from morphquad.flight_logs.rosbag import bag_drag

    return bag_drag(Path(path), vehicle, topics)


def _kind(path: str | Path) -> str:
    kind = log_format(path)
    if kind is None:
        raise InputFileError(f"{path}: not a ULog (.ulg) or ROS bag (.db3, .mcap, .bag or a rosbag2 folder)")
    if not Path(path).exists():
        raise InputFileError(f"{path}: no such file")
    return kind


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


def fit_arm_log(path: str | Path, topics: LogTopics | None = None):
    """:func:`~morphquad.model.identification.identify_arm_dynamics` on a ULog or bag (-> ``ArmFit``).

    Raises
    ------
    InputFileError
        The log cannot be read, or its samples cannot be fitted (the message names the file).
    """
    from morphquad.errors import InputError
    from morphquad.model.identification import identify_arm_dynamics

    s = read_arm_log(path, topics)
    try:
        return identify_arm_dynamics(s.t_s, s.servo_angle_rad, s.arm_length_m)
    except (InputError, ValueError) as exc:
        raise InputFileError(f"{path}: {exc}") from None


def fit_drag_log(path: str | Path, vehicle: VehicleParams, topics: LogTopics | None = None):
    """:func:`~morphquad.model.aero_identification.identify_aero` on a ULog or bag (-> ``AeroFit``).

    Raises
    ------
    InputFileError
    """
    from morphquad.errors import InputError
    from morphquad.model.aero_identification import identify_aero

    s = read_drag_log(path, vehicle, topics)
    try:
        return identify_aero(vehicle, s.t_s, s.velocity_mps, s.quaternion_wxyz, s.rotor_thrust_n, s.acceleration_mps2)
    except InputError as exc:
        raise InputFileError(f"{path}: {exc}") from None
