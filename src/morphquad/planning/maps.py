"""Smooth maps that remove constraints (paper Sec. III.B, III.E), each with its gradient.

* Time map (GCOPTER's C^2 rational map), unconstrained ``tau`` -> duration ``T > 0``::

      T = (tau / 2 + 1) tau + 1          tau >= 0
      T = 1 / ((tau / 2 - 1) tau + 1)     tau < 0

* Ball map, eq. (11), unconstrained ``(q, s)`` -> pass point ``p`` and centre radius ``r``::

      r = r_min + (r_max - r_min) sigmoid(s),    p = o + 2 q r / (q^T q + 1)

  so ``|p - o| <= r`` always and every point of the ball is reached; the arm length at the
  waypoint is ``l = delta - r`` (SPEC-NOTES: ``r = delta - l``).
"""

from __future__ import annotations

import numpy as np


def time_from_tau(tau: np.ndarray) -> np.ndarray:
    """Durations ``T(tau) > 0``, elementwise."""
    tau = np.asarray(tau, dtype=float)
    pos = (0.5 * tau + 1.0) * tau + 1.0
    with np.errstate(divide="ignore", over="ignore"):
        neg = 1.0 / ((0.5 * tau - 1.0) * tau + 1.0)
    return np.where(tau >= 0, pos, neg)


def time_gradient(tau: np.ndarray) -> np.ndarray:
    """``dT/dtau``, elementwise."""
    tau = np.asarray(tau, dtype=float)
    den = (0.5 * tau - 1.0) * tau + 1.0
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        neg = (1.0 - tau) / (den * den)
    return np.where(tau >= 0, tau + 1.0, neg)


def tau_from_time(t: np.ndarray) -> np.ndarray:
    """Inverse of :func:`time_from_tau` (``T > 0``)."""
    t = np.asarray(t, dtype=float)
    pos = np.sqrt(np.maximum(2.0 * t - 1.0, 0.0)) - 1.0
    neg = 1.0 - np.sqrt(np.maximum(2.0 / np.maximum(t, 1e-300) - 1.0, 0.0))
    return np.where(t >= 1.0, pos, neg)


def sigmoid(x: np.ndarray) -> np.ndarray:
    """Logistic function, numerically safe."""
    x = np.asarray(x, dtype=float)
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def ball_map(q: np.ndarray, s: np.ndarray, center: np.ndarray, r_min: np.ndarray, r_max: np.ndarray):
    """Eq. (11) for n waypoints.

    Parameters
    ----------
    q : (n, 3), s : (n,), center : (n, 3), r_min, r_max : (n,)

    Returns
    -------
    p : (n, 3)    pass points
    r : (n,)      centre radius (``delta - l``)
    """
    r = r_min + (r_max - r_min) * sigmoid(s)
    den = np.sum(q * q, axis=1) + 1.0
    return center + (2.0 * r / den)[:, None] * q, r


def ball_map_vjp(q, s, r_min, r_max, grad_p, grad_r):
    """Gradient of a scalar through :func:`ball_map`.

    Parameters
    ----------
    grad_p : (n, 3)   dK/dp
    grad_r : (n,)     dK/dr

    Returns
    -------
    grad_q : (n, 3), grad_s : (n,)
    """
    sg = sigmoid(s)
    r = r_min + (r_max - r_min) * sg
    den = np.sum(q * q, axis=1) + 1.0
    u = 2.0 * q / den[:, None]  # p = o + r u
    gu = r[:, None] * grad_p
    # du/dq = 2/den (I - 2 q q^T / den)
    gq = (2.0 / den)[:, None] * (gu - (2.0 * np.sum(q * gu, axis=1) / den)[:, None] * q)
    g_r = grad_r + np.sum(u * grad_p, axis=1)
    gs = g_r * (r_max - r_min) * sg * (1.0 - sg)
    return gq, gs


def ball_inverse(direction_fraction: np.ndarray) -> np.ndarray:
    """``q`` with ``2 q / (q^T q + 1) = v`` for ``|v| < 1`` (the point at fraction |v| of the radius)."""
    v = np.asarray(direction_fraction, dtype=float)
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    a = np.minimum(a, 1.0 - 1e-9)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = a / (1.0 + np.sqrt(1.0 - a * a))
        unit = np.where(a > 0, v / np.maximum(a, 1e-300), 0.0)
    return unit * rho
