"""The one place where MAVLink's frames meet ours: NED / FRD on the wire, world z-up / body FLU inside.

morphquad's world frame is z up; on the link it is read as ENU (x east, y north, z up, the ROS
REP-103 convention), so the MAVLink local frame NED is ``(x_ned, y_ned, z_ned) = (y, x, -z)``.
The body frame is FLU (x forward, z along the thrust); MAVLink's body frame FRD is
``(x, -y, -z)``.  Both maps are proper rotations (by pi about ``(1, 1, 0)/sqrt 2`` and about
x) and their own inverses, so each function below is its own inverse too.

Quaternions are scalar first ``[w, x, y, z]`` on both sides (morphquad's and MAVLink's
``q[4]``), rotating body to world: ``R_ned_frd = C_w R C_b^T``, which in components is
``a (w + z, x + y, x - y, w - z)`` with ``a = 1/sqrt 2`` (the inverse is the same map).  With
the identity attitude (body x along world x = east), the NED yaw is +90 degrees.

Each function takes a ``(..., 3)`` or ``(..., 4)`` array and returns a new float array of the
same shape, or plain floats when given a sequence of floats (the per-message path).
"""

from __future__ import annotations

import math

import numpy as np

_A = 1.0 / math.sqrt(2.0)


def world_to_ned(v) -> np.ndarray:
    """World z-up (ENU) vector(s) ``(..., 3)`` -> NED (also NED -> world: the map is an involution)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


ned_to_world = world_to_ned


def body_to_frd(v) -> np.ndarray:
    """Body FLU vector(s) ``(..., 3)`` -> FRD (also FRD -> FLU)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


frd_to_body = body_to_frd


def quat_to_ned_frd(q) -> np.ndarray:
    """Body-FLU -> world-ENU quaternion(s) ``(..., 4)`` -> body-FRD -> NED (and back: an involution)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return _A * np.stack([w + z, x + y, x - y, w - z], axis=-1)


ned_frd_to_quat = quat_to_ned_frd


def quat_tuple_to_ned_frd(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """:func:`quat_to_ned_frd` on four floats (no array: the per-message path)."""
    return (_A * (w + z), _A * (x + y), _A * (x - y), _A * (w - z))


def vec_tuple_world_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`world_to_ned` on three floats (either direction)."""
    return (y, x, -z)


def vec_tuple_body_frd(x: float, y: float, z: float) -> tuple[float, float, float]:
    """:func:`body_to_frd` on three floats (either direction)."""
    return (x, -y, -z)
