"""Trajectory CSV in TOGT-Planner's 30-column format plus the arm columns (SPEC-NOTES).

Columns (readers match by name)::

    t,p_x,p_y,p_z,v_x,v_y,v_z,q_w,q_x,q_y,q_z,w_x,w_y,w_z,a_lin_x,a_lin_y,a_lin_z,
    a_rot_x,a_rot_y,a_rot_z,u_1,u_2,u_3,u_4,jerk_x,jerk_y,jerk_z,snap_x,snap_y,snap_z,
    arm_length,arm_rate,arm_acc,servo_angle

``u_j`` is the per-rotor thrust in N, ``w`` the body rates, ``a_rot`` the body angular
acceleration; the servo angle is empty for a rigid vehicle.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from morphquad.io_utils import atomic_write_text

COLUMNS = (
    "t,p_x,p_y,p_z,v_x,v_y,v_z,q_w,q_x,q_y,q_z,w_x,w_y,w_z,a_lin_x,a_lin_y,a_lin_z,"
    "a_rot_x,a_rot_y,a_rot_z,u_1,u_2,u_3,u_4,jerk_x,jerk_y,jerk_z,snap_x,snap_y,snap_z,"
    "arm_length,arm_rate,arm_acc,servo_angle"
).split(",")


def trajectory_table(
    time_s,
    position_m,
    velocity_mps,
    quaternion_wxyz,
    body_rate_radps,
    acceleration_mps2,
    body_acc_radps2,
    rotor_thrust_n,
    jerk_mps3,
    snap_mps4,
    arm_length_m,
    arm_rate_mps,
    arm_acc_mps2,
    servo_angle_rad,
) -> np.ndarray:
    """Stack the columns in :data:`COLUMNS` order; every argument time-major, (N,) or (N, k).

    ``servo_angle_rad`` may be None (written as NaN -> empty cells).
    """
    n = np.asarray(time_s).size
    servo = np.full(n, np.nan) if servo_angle_rad is None else servo_angle_rad
    cols = [
        time_s,
        position_m,
        velocity_mps,
        quaternion_wxyz,
        body_rate_radps,
        acceleration_mps2,
        body_acc_radps2,
        rotor_thrust_n,
        jerk_mps3,
        snap_mps4,
        arm_length_m,
        arm_rate_mps,
        arm_acc_mps2,
        servo,
    ]
    table = np.column_stack([np.asarray(c, dtype=float).reshape(n, -1) for c in cols])
    assert table.shape[1] == len(COLUMNS)
    return table


def write_trajectory_csv(path: str | Path, table: np.ndarray) -> Path:
    """Write a table from :func:`trajectory_table` atomically (header row, ``%.9g``)."""
    buf = io.StringIO()
    buf.write(",".join(COLUMNS) + "\n")
    # one format per row, not one per value; a row with empty cells (a rigid vehicle's servo)
    # gets the format of its pattern of finite cells
    formats: dict[tuple[bool, ...], str] = {}
    for row, mask in zip(table.tolist(), map(tuple, np.isfinite(table).tolist()), strict=True):
        fmt = formats.get(mask)
        if fmt is None:
            fmt = formats[mask] = ",".join("%.9g" if ok else "" for ok in mask) + "\n"
        buf.write(fmt % (tuple(row) if all(mask) else tuple(v for v, ok in zip(row, mask, strict=True) if ok)))
    return atomic_write_text(path, buf.getvalue())


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read such a CSV by column name (for tools and tests)."""
    data = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
    return {name: np.asarray(data[name]) for name in (data.dtype.names or ())}
