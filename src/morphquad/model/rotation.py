"""Rotations.  Quaternions are unit, scalar first ``[w, x, y, z]``, rotating body -> world.

Euler angles are ZYX (yaw-pitch-roll), ``R = Rz(psi) Ry(theta) Rx(phi)`` (SPEC-NOTES).
All functions are vectorised over leading axes.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Quaternion(s) ``(..., 4)`` -> rotation matrices ``(..., 3, 3)`` (body -> world)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def rotmat_to_quat(r: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` -> quaternions ``(..., 4)`` with ``w >= 0``."""
    r = np.asarray(r, dtype=float)
    tr = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    cand = np.stack(
        [
            np.stack(
                [1 + tr, r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1
            ),
            np.stack(
                [
                    r[..., 2, 1] - r[..., 1, 2],
                    1 + 2 * r[..., 0, 0] - tr,
                    r[..., 0, 1] + r[..., 1, 0],
                    r[..., 0, 2] + r[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    r[..., 0, 2] - r[..., 2, 0],
                    r[..., 0, 1] + r[..., 1, 0],
                    1 + 2 * r[..., 1, 1] - tr,
                    r[..., 1, 2] + r[..., 2, 1],
                ],
                -1,
            ),
            np.stack(
                [
                    r[..., 1, 0] - r[..., 0, 1],
                    r[..., 0, 2] + r[..., 2, 0],
                    r[..., 1, 2] + r[..., 2, 1],
                    1 + 2 * r[..., 2, 2] - tr,
                ],
                -1,
            ),
        ],
        axis=-2,
    )
    diag = np.stack([tr, r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]], -1)
    idx = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, idx[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` for ``(..., 4)`` arrays."""
    pw, px, py, pz = np.moveaxis(np.asarray(p, float), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        -1,
    )


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    """Rotation vector (axis times angle, rad) ``(..., 3)`` -> unit quaternions ``(..., 4)``."""
    v = np.asarray(v, float)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    scale = np.where(angle > 1e-12, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([np.cos(half), scale * v], axis=-1)


def euler_zyx_to_rotmat(roll_rad, pitch_rad, yaw_rad) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)``, shape ``(..., 3, 3)``."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    r = np.empty(np.shape(cr) + (3, 3))
    r[..., 0, 0] = cp * cy
    r[..., 0, 1] = cy * sp * sr - sy * cr
    r[..., 0, 2] = cy * sp * cr + sy * sr
    r[..., 1, 0] = cp * sy
    r[..., 1, 1] = sy * sp * sr + cy * cr
    r[..., 1, 2] = sy * sp * cr - cy * sr
    r[..., 2, 0] = -sp
    r[..., 2, 1] = sr * cp
    r[..., 2, 2] = cr * cp
    return r


def rotmat_to_euler_zyx(r: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` -> ``(..., 3)`` = (roll, pitch, yaw) in rad."""
    r = np.asarray(r, dtype=float)
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    pitch = -np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([roll, pitch, yaw], -1)


@numba.njit(cache=True)
def _euler_kernel(q, out):
    for i in range(q.shape[0]):
        w, x, y, z = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        out[i, 0] = math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
        out[i, 1] = -math.asin(min(max(2.0 * (x * z - w * y), -1.0), 1.0))
        out[i, 2] = math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def quat_to_euler_zyx(q: np.ndarray) -> np.ndarray:
    """Quaternions ``(..., 4)`` -> (roll, pitch, yaw) ``(..., 3)`` in rad (same angles as
    :func:`rotmat_to_euler_zyx` of :func:`quat_to_rotmat`, from the components directly)."""
    q = np.asarray(q, dtype=float)
    flat = np.ascontiguousarray(q.reshape(-1, 4))
    out = np.empty((flat.shape[0], 3))
    _euler_kernel(flat, out)
    return out.reshape(q.shape[:-1] + (3,))


def euler_zyx_to_quat(roll_rad, pitch_rad, yaw_rad) -> np.ndarray:
    """ZYX Euler angles -> quaternions ``(..., 4)``."""
    return rotmat_to_quat(euler_zyx_to_rotmat(roll_rad, pitch_rad, yaw_rad))


def attitude_error_rad(q_actual: np.ndarray, q_desired: np.ndarray) -> np.ndarray:
    """Geodesic angle between attitudes, rad, shape ``(...)``."""
    d = np.abs(np.sum(np.asarray(q_actual) * np.asarray(q_desired), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))
