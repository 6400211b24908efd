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

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)


@numba.njit(cache=True)
def duration_from_tau(tau):
    """``T(tau) > 0`` of one scalar."""
    if tau >= 0.0:
        return (0.5 * tau + 1.0) * tau + 1.0
    return 1.0 / ((0.5 * tau - 1.0) * tau + 1.0)


@numba.njit(cache=True)
def duration_gradient(tau):
    """``dT/dtau`` of one scalar."""
    if tau >= 0.0:
        return tau + 1.0
    den = (0.5 * tau - 1.0) * tau + 1.0
    return (1.0 - tau) / (den * den)


@numba.njit(cache=True)
def time_from_tau(tau):
    """Durations ``T(tau) > 0`` of a 1-D array."""
    out = np.empty(tau.size)
    for i in range(tau.size):
        out[i] = duration_from_tau(tau[i])
    return out


@numba.njit(cache=True)
def time_gradient(tau):
    """``dT/dtau`` of a 1-D array."""
    out = np.empty(tau.size)
    for i in range(tau.size):
        out[i] = duration_gradient(tau[i])
    return out


def tau_from_time(t: np.ndarray) -> np.ndarray:
    """Inverse of :func:`time_from_tau` (``T > 0``)."""
    t = np.asarray(t, dtype=float)
    pos = np.sqrt(np.maximum(2.0 * t - 1.0, 0.0)) - 1.0
    neg = 1.0 - np.sqrt(np.maximum(2.0 / np.maximum(t, 1e-300) - 1.0, 0.0))
    return np.where(t >= 1.0, pos, neg)


@numba.njit(cache=True)
def sigmoid(x):
    """Logistic function of a scalar, numerically safe."""
    return 0.5 * (1.0 + math.tanh(0.5 * x))


@numba.njit(cache=True)
def ball_map(q, s, center, r_min, r_max):
    """Eq. (11) for n waypoints.

    Parameters
    ----------
    q : (n, 3), s : (n,), center : (n, 3), r_min, r_max : (n,)

    Returns
    -------
    p : (n, 3)    pass points
    r : (n,)      centre radius (``delta - l``)
    """
    n = q.shape[0]
    p = np.empty((n, 3))
    r = np.empty(n)
    for i in range(n):
        r[i] = r_min[i] + (r_max[i] - r_min[i]) * sigmoid(s[i])
        k = 2.0 * r[i] / (q[i, 0] ** 2 + q[i, 1] ** 2 + q[i, 2] ** 2 + 1.0)
        for d in range(3):
            p[i, d] = center[i, d] + k * q[i, d]
    return p, r


@numba.njit(cache=True)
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
    n = q.shape[0]
    gq = np.empty((n, 3))
    gs = np.empty(n)
    for i in range(n):
        sg = sigmoid(s[i])
        r = r_min[i] + (r_max[i] - r_min[i]) * sg
        den = q[i, 0] ** 2 + q[i, 1] ** 2 + q[i, 2] ** 2 + 1.0
        # p = o + r u, u = 2 q / den, du/dq = 2/den (I - 2 q q^T / den)
        qgu = r * (q[i, 0] * grad_p[i, 0] + q[i, 1] * grad_p[i, 1] + q[i, 2] * grad_p[i, 2])
        ugp = 0.0
        for d in range(3):
            gq[i, d] = 2.0 / den * (r * grad_p[i, d] - 2.0 * qgu / den * q[i, d])
            ugp += 2.0 * q[i, d] / den * grad_p[i, d]
        gs[i] = (grad_r[i] + ugp) * (r_max[i] - r_min[i]) * sg * (1.0 - sg)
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


POLYGON_DELTA = 1e-6
"""Keeps the polygon map's weights smooth at ``xi = 0`` (they then reach within ~1e-6 of an edge)."""


@numba.njit(cache=True)
def polygon_weights(xi):
    """Convex weights ``lambda_k = (xi_k^2 + delta) / (sum_j xi_j^2 + n delta)`` of a vertex set:
    every ``xi`` in R^n maps into the simplex, every point of the simplex's interior is reached."""
    n = xi.size
    s = 0.0
    for k in range(n):
        s += xi[k] * xi[k]
    s += n * POLYGON_DELTA
    lam = np.empty(n)
    for k in range(n):
        lam[k] = (xi[k] * xi[k] + POLYGON_DELTA) / s
    return lam, s


@numba.njit(cache=True)
def polygon_map(xi, vertices):
    """A point of a convex polygon from unconstrained ``xi`` (n,): ``p = sum_k lambda_k(xi) v_k``,
    ``vertices`` (n, 3) in the world frame.  Returns p (3,)."""
    lam, _ = polygon_weights(xi)
    p = np.zeros(3)
    for k in range(xi.size):
        for d in range(3):
            p[d] += lam[k] * vertices[k, d]
    return p


@numba.njit(cache=True)
def polygon_map_vjp(xi, vertices, grad_p):
    """``dK/dxi`` (n,) of a scalar through :func:`polygon_map` given ``dK/dp`` (3,):
    ``dlambda_k/dxi_j = 2 xi_j (delta_kj - lambda_k) / S``."""
    lam, s = polygon_weights(xi)
    n = xi.size
    g_lam = np.empty(n)
    mean = 0.0
    for k in range(n):
        g_lam[k] = vertices[k, 0] * grad_p[0] + vertices[k, 1] * grad_p[1] + vertices[k, 2] * grad_p[2]
        mean += g_lam[k] * lam[k]
    out = np.empty(n)
    for j in range(n):
        out[j] = 2.0 * xi[j] / s * (g_lam[j] - mean)
    return out
