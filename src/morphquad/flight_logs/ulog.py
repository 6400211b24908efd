"""PX4 ULog files through ``pyulog`` (topics and fields: :mod:`morphquad.flight_logs`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from morphquad.errors import InputFileError
from morphquad.flight_logs.samples import ArmSamples, DragSamples, LogTopics, common_span, resample, unit_quaternions
from morphquad.link.frames import ned_frd_to_quat, ned_to_world
from morphquad.model.params import VehicleParams

RPM_TO_RADPS = 2.0 * math.pi / 60.0


def _load(path: Path, names: list[str]):
    from pyulog import ULog

    try:
        return ULog(str(path), message_name_filter_list=names)
    except Exception as exc:  # pyulog raises several types on a file that is not a ULog
        raise InputFileError(f"{path}: not a readable ULog file ({type(exc).__name__}: {exc})") from None


def _topic(log, path: Path, name: str, fields: list[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(t_s, {field: values})`` of the first instance of ``name``."""
    found = [d for d in log.data_list if d.name == name]
    if not found:
        have = sorted({d.name for d in log.data_list})
        raise InputFileError(f"{path}: no topic '{name}' (the log has: {', '.join(have) or 'none'})")
    data = min(found, key=lambda d: d.multi_id).data
    missing = [f for f in fields if f not in data]
    if missing:
        raise InputFileError(f"{path}: topic '{name}' has no field(s) {', '.join(missing)}")
    t = np.asarray(data["timestamp"], dtype=float) * 1e-6
    return t, {f: np.asarray(data[f], dtype=float) for f in fields}


def ulog_drag(path: Path, vehicle: VehicleParams, topics: LogTopics) -> DragSamples:
    """Velocity, acceleration, attitude and rotor thrusts from a ULog."""
    log = _load(path, [topics.ulog_position, topics.ulog_attitude, topics.ulog_esc])
    pos_fields = ["vx", "vy", "vz", "ax", "ay", "az"]
    t, pos = _topic(log, path, topics.ulog_position, pos_fields)
    ta, att = _topic(log, path, topics.ulog_attitude, [f"q[{j}]" for j in range(4)])
    te, esc = _topic(log, path, topics.ulog_esc, [f"esc[{j}].esc_rpm" for j in range(4)])
    keep = common_span(t, ta, te)
    t = t[keep]
    vel = ned_to_world(np.column_stack([pos["vx"], pos["vy"], pos["vz"]])[keep])
    acc: np.ndarray | None = ned_to_world(np.column_stack([pos["ax"], pos["ay"], pos["az"]])[keep])
    q_ned = unit_quaternions(np.column_stack([att[f"q[{j}]"] for j in range(4)]))
    q = unit_quaternions(resample(t, ta, ned_frd_to_quat(q_ned), f"{path}: {topics.ulog_attitude}"))
    rpm = np.column_stack([esc[f"esc[{j}].esc_rpm"] for j in range(4)])
    w = resample(t, te, np.abs(rpm) * RPM_TO_RADPS, f"{path}: {topics.ulog_esc}")
    if acc is not None and not np.all(np.isfinite(acc)):
        acc = None
    return DragSamples(t, vel, q, vehicle.thrust_coeff_n_per_radps2 * w**2, acc)


def _name(data: dict[str, np.ndarray], i: int) -> str:
    chars = []
    for j in range(10):
        c = int(data.get(f"name[{j}]", np.zeros(i + 1))[i])
        if c == 0:
            break
        chars.append(chr(c & 0xFF))
    return "".join(chars)


def ulog_arm(path: Path, topics: LogTopics) -> ArmSamples:
    """Servo angle and arm length from the ``debug_array`` messages named ``topics.debug_array_name``."""
    log = _load(path, [topics.ulog_debug_array])
    t, data = _topic(log, path, topics.ulog_debug_array, ["data[4]", "data[5]"])
    raw = next(d for d in log.data_list if d.name == topics.ulog_debug_array).data
    mine = np.array([_name(raw, i) == topics.debug_array_name for i in range(t.size)], dtype=bool)
    if not mine.any():
        raise InputFileError(f"{path}: no '{topics.ulog_debug_array}' message named '{topics.debug_array_name}'")
    return ArmSamples(t[mine], data["data[5]"][mine], data["data[4]"][mine])
