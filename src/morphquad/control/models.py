"""Linear models of the controller loops, discretised exactly (zero-order hold).

* Outer, paper (SPEC-NOTES, psi = 0, small angles): ``x'' = g theta``, ``y'' = -g phi``,
  ``z'' = T/m - g``; state ``[p, v]``, input ``u1 = [phi, theta, T]``.  The constant ``-g``
  disappears in the incremental form of eq. (5).
* Outer, improved: ``p'' = a``; input the acceleration command, later inverted exactly
  into thrust and attitude.
* Inner (eq. 3): ``Theta'' = tau / J_hat``; built for unit inertia, the MPC's input gain
  carries ``1/J_hat(l)``.
* Arm (eq. 4): ``l'' = a l' + b l + c alpha (+ d)``; state ``[l, l']``, input ``alpha``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from morphquad.constants import GRAVITY_MPS2


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation ``(e^{A dt}, int_0^dt e^{A s} ds B)``."""
    n, m = b.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = a
    blk[:n, n:] = b
    e = expm(blk * dt)
    return e[:n, :n], e[:n, n:]


def double_integrator(gains: np.ndarray, dt: float):
    """Three decoupled double integrators ``q_i'' = gains_i u_i``: state [q, q'] (6), input (3).

    Returns ``(A0, B0, C0)`` with ``C0`` selecting the positions.
    """
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    b = np.zeros((6, 3))
    b[3:, :] = np.diag(gains)
    a0, b0 = zoh(a, b, dt)
    return a0, b0, np.hstack([np.eye(3), np.zeros((3, 3))])


def attitude_lag_model(motor_time_constant_s: float, dt: float):
    """Eq. (3) with a first-order motor lag, for unit inertia: state ``[Theta, Theta', a]`` (9)
    with ``a' = (u - a) / tau_m`` and ``Theta'' = a``; the MPC's input gain carries ``1/J_hat``.

    Returns ``(A0, B0, C0)`` with ``C0`` selecting the angles.
    """
    a = np.zeros((9, 9))
    a[:3, 3:6] = np.eye(3)
    a[3:6, 6:9] = np.eye(3)
    a[6:9, 6:9] = -np.eye(3) / motor_time_constant_s
    b = np.zeros((9, 3))
    b[6:9, :] = np.eye(3) / motor_time_constant_s
    a0, b0 = zoh(a, b, dt)
    return a0, b0, np.hstack([np.eye(3), np.zeros((3, 6))])


def outer_paper_model(mass_kg: float, dt: float):
    """Small-angle position model: inputs ``[phi, theta, T]`` map to ``[-g, g, 1/m]`` accelerations.

    ``x'' = g theta`` and ``y'' = -g phi``: the input matrix is the paper's ``R_new`` up to the
    ordering; returns ``(A0, B0, C0)``.
    """
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    b = np.zeros((6, 3))
    b[3, 1] = GRAVITY_MPS2  # x'' = g theta
    b[4, 0] = -GRAVITY_MPS2  # y'' = -g phi
    b[5, 2] = 1.0 / mass_kg  # z'' = T / m (- g, removed by the incremental form)
    a0, b0 = zoh(a, b, dt)
    return a0, b0, np.hstack([np.eye(3), np.zeros((3, 3))])


def arm_model(a: float, b: float, c: float, dt: float):
    """Eq. (4) without its constant ``d`` (removed by the incremental form)."""
    am = np.array([[0.0, 1.0], [b, a]])
    bm = np.array([[0.0], [c]])
    a0, b0 = zoh(am, bm, dt)
    return a0, b0, np.array([[1.0, 0.0]])
