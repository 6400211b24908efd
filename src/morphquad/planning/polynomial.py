"""Piecewise polynomials in local time: basis tables, evaluation, and the trajectory object.

A piece ``i`` is ``x_i(t) = sum_m c[i, m] t^m`` for local time ``t in [0, T_i]``; coefficient
arrays have shape ``(M, n, D)`` (pieces, ``n = 2 s`` coefficients, output dimensions).
The planner's flat output is ``D = 4``, ``(x, y, z, l)``, or ``D = 5`` with the yaw ``psi`` as the
fifth column when the planner plans it (``PlannerOptions.plan_yaw``); without that column the yaw
is zero.  Reading and writing ``plan.npz`` is :mod:`morphquad.planning.plan_file`'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from morphquad.flatness.outputs import FlatOutputs


@lru_cache(maxsize=32)
def derivative_table(n: int, max_order: int) -> np.ndarray:
    """``D[k, m] = m! / (m - k)!`` (0 for m < k): the k-th derivative factor of ``t^m``.

    Returns
    -------
    ndarray, shape (max_order + 1, n), read-only
    """
    d = np.zeros((max_order + 1, n))
    for k in range(max_order + 1):
        for m in range(k, n):
            d[k, m] = math.factorial(m) / math.factorial(m - k)
    d.setflags(write=False)
    return d


def basis(t: np.ndarray, n: int, max_order: int) -> np.ndarray:
    """``B[k, ..., m] = d^k/dt^k t^m`` at times ``t`` (any shape).

    Returns
    -------
    ndarray, shape (max_order + 1,) + t.shape + (n,)
    """
    t = np.asarray(t, dtype=float)
    d = derivative_table(n, max_order)
    m = np.arange(n)
    out = np.zeros((max_order + 1,) + t.shape + (n,))
    for k in range(max_order + 1):
        e = np.maximum(m - k, 0)
        out[k] = d[k] * np.power(t[..., None], e)
    return out


@dataclass(frozen=True)
class PolyTrajectory:
    """Piecewise-polynomial flat-output trajectory ``(x, y, z, l)`` and optionally the yaw.

    Attributes
    ----------
    coefficients : ndarray (M, n, 4) or (M, n, 5)
        Per-piece coefficients in local time (m, m/s^k, ...); a fifth column is the yaw (rad),
        absent means yaw 0.
    durations_s : ndarray (M,)
    """

    coefficients: np.ndarray
    durations_s: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "coefficients", np.ascontiguousarray(self.coefficients, dtype=float))
        object.__setattr__(self, "durations_s", np.atleast_1d(np.asarray(self.durations_s, dtype=float)))

    @property
    def num_pieces(self) -> int:
        """M."""
        return int(self.durations_s.size)

    @property
    def duration_s(self) -> float:
        """Total duration (the lap time), s."""
        return float(np.sum(self.durations_s))

    @property
    def start_times_s(self) -> np.ndarray:
        """Start time of each piece, (M,)."""
        return np.concatenate([[0.0], np.cumsum(self.durations_s)[:-1]])

    def locate(self, time_s) -> tuple[np.ndarray, np.ndarray]:
        """Piece index and local time for global times (clipped to ``[0, duration]``)."""
        t = np.clip(np.atleast_1d(np.asarray(time_s, dtype=float)), 0.0, self.duration_s)
        starts = self.start_times_s
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, self.num_pieces - 1)
        return idx, t - starts[idx]

    def derivatives(self, time_s, max_order: int) -> np.ndarray:
        """All derivatives up to ``max_order`` at global times.

        Returns
        -------
        ndarray (max_order + 1, N, D)  D = 4 or 5 columns
        """
        idx, tau = self.locate(time_s)
        b = basis(tau, self.coefficients.shape[1], max_order)  # (K, N, n)
        return np.einsum("knm,nmd->knd", b, self.coefficients[idx])

    def sample(self, time_s) -> FlatOutputs:
        """Flat outputs (position to snap, arm length to jerk, yaw to its acceleration) at global times."""
        t = np.atleast_1d(np.asarray(time_s, dtype=float))
        return flat_outputs(t, self.derivatives(t, 4))

    def position_at(self, time_s) -> np.ndarray:
        """Positions (N, 3) at global times."""
        return self.derivatives(time_s, 0)[0, :, :3]


def flat_outputs(time_s: np.ndarray, d: np.ndarray) -> FlatOutputs:
    """Flat outputs from the derivatives ``d`` (>= 5, N, D) of orders 0..4 at times ``time_s`` (N,):
    position to snap, arm length to jerk, yaw (column 4, else 0) to its acceleration."""
    yaw = (d[0, :, 4], d[1, :, 4], d[2, :, 4]) if d.shape[2] > 4 else (0.0, 0.0, 0.0)
    return FlatOutputs.from_position(
        time_s,
        d[0, :, :3],
        d[1, :, :3],
        d[2, :, :3],
        d[3, :, :3],
        d[4, :, :3],
        arm_length_m=d[0, :, 3],
        arm_rate_mps=d[1, :, 3],
        arm_acc_mps2=d[2, :, 3],
        arm_jerk_mps3=d[3, :, 3],
        yaw_rad=yaw[0],
        yaw_rate_radps=yaw[1],
        yaw_acc_radps2=yaw[2],
    )
