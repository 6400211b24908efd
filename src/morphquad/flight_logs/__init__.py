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

from pathlib import Path

from morphquad.errors import InputFileError
from morphquad.flight_logs.samples import ArmSamples, DragSamples, LogTopics
from morphquad.model.params import VehicleParams

__all__ = [
    "ArmSamples",
    "DragSamples",
    "LogTopics",
    "fit_arm_log",
    "fit_drag_log",
    "log_format",
    "read_arm_log",
    "read_drag_log",
]

ULOG_SUFFIXES = (".ulg",)
BAG_SUFFIXES = (".db3", ".mcap", ".bag")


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
