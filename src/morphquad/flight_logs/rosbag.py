"""ROS 2 (and ROS 1) bags through ``rosbags`` (topics and fields: :mod:`morphquad.flight_logs`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morphquad.errors import InputFileError
from morphquad.flight_logs.samples import ArmSamples, DragSamples, LogTopics, common_span, resample, unit_quaternions
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat


def _messages(path: Path, wanted: list[str]) -> dict[str, list[tuple[float, object]]]:
    """``{topic: [(t_s, message), ...]}`` for the topics in ``wanted`` (each must be in the bag)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = path.parent if path.suffix.lower() in (".db3", ".mcap") else path
    out: dict[str, list[tuple[float, object]]] = {name: [] for name in wanted}
    try:
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            have = {c.topic for c in reader.connections}
            missing = [w for w in wanted if w not in have]
            if missing:
                raise InputFileError(
                    f"{path}: no topic(s) {', '.join(missing)} (the bag has: {', '.join(sorted(have)) or 'none'})"
                )
            conns = [c for c in reader.connections if c.topic in out]
            for conn, stamp_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                header = getattr(msg, "header", None)
                t_ns = stamp_ns
                if header is not None and (header.stamp.sec or header.stamp.nanosec):
                    t_ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
                out[conn.topic].append((t_ns * 1e-9, msg))
    except InputFileError:
        raise
    except Exception as exc:  # rosbags raises its own reader errors on a broken bag
        raise InputFileError(f"{path}: not a readable bag ({type(exc).__name__}: {exc})") from None
    return out


def _joint(msg, name: str, field: str, path: Path, topic: str) -> float:
    names = list(msg.name)
    if name not in names:
        raise InputFileError(f"{path}: {topic} has no joint '{name}' (joints: {', '.join(names)})")
    values = getattr(msg, field)
    return float(values[names.index(name)])


def bag_arm(path: Path, topics: LogTopics) -> ArmSamples:
    """Servo angle and arm length from the arm's JointState topic."""
    msgs = _messages(path, [topics.ros_arm])[topics.ros_arm]
    t = np.array([m[0] for m in msgs])
    servo = np.array([_joint(m[1], topics.servo_joint, "position", path, topics.ros_arm) for m in msgs])
    arm = np.array([_joint(m[1], topics.arm_joint, "position", path, topics.ros_arm) for m in msgs])
    return ArmSamples(t, servo, arm)


def bag_drag(path: Path, vehicle: VehicleParams, topics: LogTopics) -> DragSamples:
    """Velocity (world), attitude and rotor thrusts from the odometry and rotor-speed topics."""
    got = _messages(path, [topics.ros_odometry, topics.ros_rotor_speeds])
    odo, rot = got[topics.ros_odometry], got[topics.ros_rotor_speeds]
    t = np.array([m[0] for m in odo])
    q = unit_quaternions(
        np.array([[o.w, o.x, o.y, o.z] for o in (m[1].pose.pose.orientation for m in odo)])  # type: ignore[attr-defined]
    )
    v_body = np.array([[v.x, v.y, v.z] for v in (m[1].twist.twist.linear for m in odo)])  # type: ignore[attr-defined]
    vel = np.einsum("nij,nj->ni", quat_to_rotmat(q), v_body)
    tr = np.array([m[0] for m in rot])
    speeds = []
    for _, msg in rot:
        rotor = np.asarray(msg.velocity, dtype=np.float64)  # type: ignore[attr-defined]
        if rotor.size < 4:
            raise InputFileError(f"{path}: {topics.ros_rotor_speeds} has {rotor.size} velocities, need 4")
        speeds.append(rotor[:4])
    keep = common_span(t, tr)
    t, q, vel = t[keep], q[keep], vel[keep]
    w = resample(t, tr, np.abs(np.array(speeds)), f"{path}: {topics.ros_rotor_speeds}")
    return DragSamples(t, vel, q, vehicle.thrust_coeff_n_per_radps2 * w**2, None)
