"""Flight logs in: ULog files and ROS 2 bags written here, read back in morphquad's frames, and fitted."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from morphquad.errors import InputFileError
from morphquad.flight_logs import LogTopics, log_format, read_arm_log, read_drag_log
from morphquad.link.frames import quat_to_ned_frd, world_to_ned
from morphquad.model.aero_identification import identify_aero
from morphquad.model.presets import get_preset
from morphquad.model.rotation import rotmat_to_quat

GRAVITY = 9.81


# ---------------------------------------------------------------------- a ULog writer (the format's spec)
def _msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def write_ulog(path, topics, formats_extra=()):
    """Write ``{topic: (fields, struct_format, rows)}`` (fields ``[(type, name), ...]`` as the ULog
    format message lists them; rows packed little-endian with ``struct_format``, timestamp first)."""
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _msg(b"B", bytes(16) + struct.pack("<QQQ", 0, 0, 0))
    for text in formats_extra:
        out += _msg(b"F", text.encode())
    for name, (fields, _, _) in topics.items():
        out += _msg(b"F", (name + ":" + "".join(f"{t} {f};" for t, f in fields)).encode())
    for msg_id, name in enumerate(topics):
        out += _msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
    for msg_id, (_, fmt, rows) in enumerate(topics.values()):
        for row in rows:
            out += _msg(b"D", struct.pack("<H", msg_id) + struct.pack("<" + fmt, *row))
    path.write_bytes(bytes(out))


# ---------------------------------------------------------------------- a synthetic flight with known drag
def _flight(n=1500, dt=0.004, d1=0.35, d2=0.08, vehicle=None):
    """A world-frame figure-of-eight with the thrust that drag d1 v + d2 |v| v asks for (yaw 0)."""
    t = np.arange(n) * dt
    w = 2 * math.pi / 3.0
    vel = np.column_stack([4.0 * np.cos(w * t), 3.0 * np.cos(2 * w * t), 0.5 * np.sin(w * t)])
    acc = np.column_stack([-4.0 * w * np.sin(w * t), -6.0 * w * np.sin(2 * w * t), 0.5 * w * np.cos(w * t)])
    m = vehicle.mass_kg
    speed = np.linalg.norm(vel, axis=1, keepdims=True)
    force = m * (acc + np.array([0, 0, GRAVITY]) + d1 * vel + d2 * speed * vel)
    thrust = np.linalg.norm(force, axis=1)
    z = force / thrust[:, None]
    x = np.cross(np.array([0.0, 1.0, 0.0]), z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    q = rotmat_to_quat(np.stack([x, y, z], axis=-1))
    rotor_w = np.sqrt(thrust / 4 / vehicle.thrust_coeff_n_per_radps2)
    return t, vel, acc, q, rotor_w


def _arm_motion(t, vehicle):
    """A servo sweep and the arm length eq. (4) of ``vehicle`` gives for it (fine Euler steps)."""
    d = vehicle.arm.dynamics
    servo = 1.6 + 0.9 * np.sin(2.0 * t) * np.sign(np.sin(0.7 * t))
    ell, rate, out, h = float(d.static_arm_length_m(servo[0])), 0.0, [], 1e-4
    k = 0
    for i in range(t.size):
        while k * h < t[i]:
            acc = d.a_per_s * rate + d.b_per_s2 * ell + d.c_m_per_rad_s2 * servo[i] + d.d_m_per_s2
            ell, rate, k = ell + h * rate, rate + h * acc, k + 1
        out.append(ell)
    return servo, np.array(out)


@pytest.fixture(scope="module")
def vehicle():
    v = get_preset("morphing")
    import dataclasses

    return dataclasses.replace(v, drag_coeff_per_s=0.0, drag_quadratic_per_m=0.0, translational_lift_n_per_mps2=0.0)


def _drag_ulog(path, vehicle, **kw):
    t, vel, acc, q, rotor_w = _flight(vehicle=vehicle, **kw)
    us = (t * 1e6).astype(np.uint64) + 1_000_000
    v_ned, a_ned, q_ned = world_to_ned(vel), world_to_ned(acc), quat_to_ned_frd(q)
    rpm = rotor_w * 60 / (2 * math.pi)
    esc_fmt = "esc_report:uint64_t timestamp;int32_t esc_rpm;float esc_voltage;"
    topics = {
        "vehicle_local_position": (
            [("uint64_t", "timestamp")] + [("float", f) for f in ("vx", "vy", "vz", "ax", "ay", "az")],
            "Q6f",
            [(int(us[i]), *v_ned[i], *a_ned[i]) for i in range(t.size)],
        ),
        "vehicle_attitude": (
            [("uint64_t", "timestamp"), ("float[4]", "q")],
            "Q4f",
            [(int(us[i]) + 700, *q_ned[i]) for i in range(t.size)],  # another clock phase: resampled
        ),
        "esc_status": (
            [("uint64_t", "timestamp"), ("uint8_t", "esc_count"), ("esc_report[4]", "esc")],
            "QB" + "Qif" * 4,
            [
                (int(us[i]) + 300, 4, *sum(((int(us[i]), int(round(rpm[i])), 12.0) for _ in range(4)), ()))
                for i in range(0, t.size, 2)
            ],
        ),
    }
    write_ulog(path, topics, formats_extra=(esc_fmt,))
    return t, vel, acc, q, rotor_w


def test_ulog_drag_samples_in_our_frames_and_the_fit(tmp_path, vehicle):
    path = tmp_path / "flight.ulg"
    t, vel, acc, q, rotor_w = _drag_ulog(path, vehicle)
    s = read_drag_log(path, vehicle)
    assert log_format(path) == "ulog"
    n = s.t_s.size
    assert n > 0.95 * t.size
    i0 = int(round((s.t_s[0] - 1.0) / 0.004))
    np.testing.assert_allclose(s.velocity_mps, vel[i0 : i0 + n], atol=1e-5)
    np.testing.assert_allclose(s.acceleration_mps2, acc[i0 : i0 + n], atol=1e-4)
    dots = np.abs(np.sum(s.quaternion_wxyz * q[i0 : i0 + n], axis=1))
    assert dots.min() > 1 - 1e-5
    fit = identify_aero(vehicle, s.t_s, s.velocity_mps, s.quaternion_wxyz, s.rotor_thrust_n, s.acceleration_mps2)
    assert abs(fit.drag_coeff_per_s - 0.35) < 0.03 and abs(fit.drag_quadratic_per_m - 0.08) < 0.01


def test_ulog_arm_samples(tmp_path):
    path = tmp_path / "arm.ulg"
    t = np.arange(400) * 0.005
    servo = 1.5 + 0.8 * np.sin(3 * t)
    arm = 0.15 + 0.04 * np.sin(3 * t - 0.3)
    name = lambda s: tuple(bytes([c]) for c in s.ljust(10, "\0").encode())
    rows = []
    for i in range(t.size):
        rows.append(
            (int(t[i] * 1e6), *name("morph"), 0, 0.0, 0.0, 0.0, 0.0, float(arm[i]), float(servo[i]), *([0.0] * 52))
        )
        rows.append((int(t[i] * 1e6), *name("other"), 1, *([9.0] * 58)))
    fields = [("uint64_t", "timestamp"), ("char[10]", "name"), ("uint16_t", "id"), ("float[58]", "data")]
    write_ulog(path, {"debug_array": (fields, "Q10cH58f", rows)})
    s = read_arm_log(path)
    np.testing.assert_allclose(s.t_s, t, atol=1e-6)
    np.testing.assert_allclose(s.servo_angle_rad, servo, atol=1e-6)
    np.testing.assert_allclose(s.arm_length_m, arm, atol=1e-6)
    with pytest.raises(InputFileError, match="named 'nope'"):
        read_arm_log(path, LogTopics(debug_array_name="nope"))


def test_ulog_errors_name_the_file_and_topic(tmp_path, vehicle):
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a ulog at all")
    with pytest.raises(InputFileError, match=r"bad\.ulg"):
        read_drag_log(bad, vehicle)
    path = tmp_path / "partial.ulg"
    write_ulog(
        path, {"vehicle_attitude": ([("uint64_t", "timestamp"), ("float[4]", "q")], "Q4f", [(1, 1.0, 0.0, 0.0, 0.0)])}
    )
    with pytest.raises(InputFileError, match=r"no topic 'vehicle_local_position'.*vehicle_attitude"):
        read_drag_log(path, vehicle)
    with pytest.raises(InputFileError, match="no such file"):
        read_arm_log(tmp_path / "missing.ulg")
    with pytest.raises(InputFileError, match="not a ULog"):
        read_arm_log(tmp_path / "x.csv")


# ---------------------------------------------------------------------- ROS 2 bags (rosbags' writer)
def _write_bag(path, vehicle, *, arm=True, storage="sqlite3"):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Odometry, JointState = ts.types["nav_msgs/msg/Odometry"], ts.types["sensor_msgs/msg/JointState"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    P = ts.types["geometry_msgs/msg/PoseWithCovariance"]
    Pose, Point, Quat = (
        ts.types["geometry_msgs/msg/Pose"],
        ts.types["geometry_msgs/msg/Point"],
        ts.types["geometry_msgs/msg/Quaternion"],
    )
    TwC, Tw, V3 = (
        ts.types["geometry_msgs/msg/TwistWithCovariance"],
        ts.types["geometry_msgs/msg/Twist"],
        ts.types["geometry_msgs/msg/Vector3"],
    )
    from morphquad.model.rotation import quat_to_rotmat

    t, vel, acc, q, rotor_w = _flight(vehicle=vehicle)
    servo, arm_l = _arm_motion(t, vehicle)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        c_odo = w.add_connection("/odometry", Odometry.__msgtype__, typestore=ts)
        c_rot = w.add_connection("/rotor_speeds", JointState.__msgtype__, typestore=ts)
        c_arm = w.add_connection("/arm/joint_states", JointState.__msgtype__, typestore=ts) if arm else None
        for i in range(t.size):
            ns = int(round((t[i] + 5.0) * 1e9))
            hdr = Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="odom")
            v_b = quat_to_rotmat(q[i]).T @ vel[i]
            odo = Odometry(
                header=hdr,
                child_frame_id="base_link",
                pose=P(
                    pose=Pose(
                        position=Point(x=0.0, y=0.0, z=1.0),
                        orientation=Quat(x=q[i, 1], y=q[i, 2], z=q[i, 3], w=q[i, 0]),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=TwC(
                    twist=Tw(linear=V3(x=v_b[0], y=v_b[1], z=v_b[2]), angular=V3(x=0.0, y=0.0, z=0.0)),
                    covariance=np.zeros(36),
                ),
            )
            w.write(c_odo, ns + 1000, ts.serialize_cdr(odo, Odometry.__msgtype__))
            js = JointState(
                header=hdr,
                name=["m1", "m2", "m3", "m4"],
                position=np.zeros(4),
                velocity=np.full(4, rotor_w[i]),
                effort=np.zeros(0),
            )
            w.write(c_rot, ns + 2000, ts.serialize_cdr(js, JointState.__msgtype__))
            if c_arm is not None:
                js = JointState(
                    header=hdr,
                    name=["arm", "servo"],
                    position=np.array([arm_l[i], servo[i]]),
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
                w.write(c_arm, ns + 3000, ts.serialize_cdr(js, JointState.__msgtype__))
    return t, vel, q


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag_drag_and_arm(tmp_path, vehicle, storage):
    path = tmp_path / "bag"
    t, vel, q = _write_bag(path, vehicle, storage=storage)
    assert log_format(path) == "bag"
    s = read_drag_log(path, vehicle)
    np.testing.assert_allclose(s.t_s, t + 5.0, atol=1e-6)
    np.testing.assert_allclose(s.velocity_mps, vel, atol=1e-9)
    fit = identify_aero(vehicle, s.t_s, s.velocity_mps, s.quaternion_wxyz, s.rotor_thrust_n)
    assert abs(fit.drag_coeff_per_s - 0.35) < 0.05 and abs(fit.drag_quadratic_per_m - 0.08) < 0.015
    a = read_arm_log(path)
    servo, arm_l = _arm_motion(t, vehicle)
    np.testing.assert_allclose(a.servo_angle_rad, servo, atol=1e-9)
    np.testing.assert_allclose(a.arm_length_m, arm_l, atol=1e-9)
    # the storage file itself reads the same
    db = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    assert read_arm_log(db).t_s.size == t.size


def test_rosbag_errors_name_the_topic(tmp_path, vehicle):
    path = tmp_path / "bag"
    _write_bag(path, vehicle, arm=False)
    with pytest.raises(InputFileError, match=r"no topic\(s\) /arm/joint_states"):
        read_arm_log(path)
    with pytest.raises(InputFileError, match=r"no joint 'lever'"):
        read_arm_log(path, LogTopics(ros_arm="/rotor_speeds", servo_joint="lever"))


def test_identify_reads_a_ulog_and_a_bag_folder(tmp_path, vehicle):
    """The CLI: ``identify drag LOG.ulg`` and ``identify arm BAG_DIR`` fit from the logs."""
    import json

    from typer.testing import CliRunner

    from morphquad.cli.main import app

    ulg = tmp_path / "flight.ulg"
    _drag_ulog(ulg, vehicle)
    vfile = tmp_path / "v.toml"
    from morphquad.model.vehicle_file import vehicle_toml

    vfile.write_text(vehicle_toml(vehicle))
    r = CliRunner().invoke(app, ["identify", "drag", str(ulg), "--vehicle", str(vfile), "--json"])
    assert r.exit_code == 0, r.output
    fit = json.loads(r.output)["fitted"]
    assert abs(fit["drag_coeff_per_s"] - 0.35) < 0.03
    bag = tmp_path / "bag"
    _write_bag(bag, vehicle)
    r = CliRunner().invoke(app, ["identify", "arm", str(bag), "--vehicle", str(vfile), "--json"])
    assert r.exit_code == 0, r.output
    got, want = json.loads(r.output)["fitted"], vehicle.arm.dynamics
    assert abs(got["b_per_s2"] / want.b_per_s2 - 1) < 0.1 and abs(got["c_m_per_rad_s2"] / want.c_m_per_rad_s2 - 1) < 0.1
    r = CliRunner().invoke(app, ["identify", "arm", str(tmp_path / "missing.ulg")])
    assert r.exit_code == 2 and "no such file" in r.output
