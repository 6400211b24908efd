"""Attitudes of the improved controller: the desired attitude from a thrust vector and a heading
(the flatness map's parametrisation), and the attitude error in local coordinates.

The desired attitude is ``q = q_tilt(z) * q_z(psi)`` with ``z = t / |t|`` the thrust axis and
``q_tilt = [1 + z_c, -z_b, z_a, 0] / sqrt(2 (1 + z_c))`` the shortest rotation from world z to it
(:mod:`morphquad.flatness.map`): at the plan's thrust vector and heading it is the plan's attitude.

The error of an attitude ``q`` from a desired ``q_d`` is taken from ``q_e = q_d^-1 q`` split into a
*swing* (the rotation that moves the thrust axis) and a *twist* about the body z axis (the heading):
``q_e = q_swing q_twist``.  The local coordinates are the swing's rotation vector (x, y) and the
twist angle (z): the thrust-axis error and the heading error apart, so a lost heading never reads
as a tilt error, and for small errors they are the rotation vector of ``q_e`` in the body frame,
whose rate is the body rate.
"""

from __future__ import annotations

import numpy as np


def attitude_from_thrust(thrust_mps2: np.ndarray, yaw_rad) -> np.ndarray:
    """Attitude (body -> world, wxyz) whose body z axis is along ``thrust_mps2`` (..., 3) at
    heading ``yaw_rad`` (...): ``q_tilt(z) * q_z(psi)``.  Returns (..., 4)."""
    t = np.asarray(thrust_mps2, dtype=float)
    n = np.sqrt(np.sum(t * t, axis=-1))
    za, zb, zc = t[..., 0] / n, t[..., 1] / n, t[..., 2] / n
    opc = np.maximum(1.0 + zc, 1e-9)
    s2 = np.sqrt(2.0 * opc)
    qw, qx, qy = opc / s2, -zb / s2, za / s2
    half = 0.5 * np.asarray(yaw_rad, dtype=float)
    ch, sh = np.cos(half), np.sin(half)
    return np.stack([qw * ch, qx * ch + qy * sh, qy * ch - qx * sh, qw * sh], axis=-1)


def relative_quaternion(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """``q_from^-1 q_to`` (..., 4), wxyz: the rotation from the ``q_from`` frame to ``q_to``'s."""
    a = np.asarray(q_from, dtype=float)
    b = np.asarray(q_to, dtype=float)
    aw, ax, ay, az = a[..., 0], -a[..., 1], -a[..., 2], -a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def local_attitude_error(q_rel: np.ndarray) -> np.ndarray:
    """Swing-twist coordinates (..., 3) of the relative attitude ``q_rel`` (..., 4) (module
    docstring): the swing's rotation vector (x, y, rad) and the twist angle about z (rad, in
    [-pi, pi])."""
    q = np.asarray(q_rel, dtype=float)
    sign = np.where(q[..., 0] < 0.0, -1.0, 1.0)
    w, x, y, z = (sign * q[..., i] for i in range(4))
    nt = np.sqrt(w * w + z * z)
    upright = nt > 1e-9
    safe = np.where(upright, nt, 1.0)
    tw = np.where(upright, w / safe, 1.0)
    tz = np.where(upright, z / safe, 0.0)
    sx = x * tw - y * tz
    sy = x * tz + y * tw
    s = np.sqrt(sx * sx + sy * sy)
    angle = 2.0 * np.arctan2(s, nt)
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return np.stack([scale * sx, scale * sy, 2.0 * np.arctan2(tz, tw)], axis=-1)
