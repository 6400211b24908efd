"""Control allocation of paper eq. (2) with the arm length: wrench <-> rotor speeds.

Per-rotor thrust ``f_j = k_T w_j^2``.  With ``kappa = k_M / k_T``::

    T    = f1 + f2 + f3 + f4
    tau1 = l (f2 - f4)
    tau2 = l (f3 - f1)
    tau3 = kappa (f1 - f2 + f3 - f4)

Inverse (exact)::

    f1 = T/4 - tau2/(2l) + tau3/(4 kappa)     f2 = T/4 + tau1/(2l) - tau3/(4 kappa)
    f3 = T/4 + tau2/(2l) + tau3/(4 kappa)     f4 = T/4 - tau1/(2l) - tau3/(4 kappa)

Saturating inverse, two priorities (documented):

* ``priority="thrust"`` (the paper's controller): (1) total thrust is clipped to the range the
  rotors can give together; (2) the roll/pitch torque pair is scaled by one common factor in
  [0, 1] (direction kept) until every rotor is within range with zero yaw torque; (3) the yaw
  torque is scaled by the largest factor in [0, 1] that keeps every rotor within range.  So
  thrust is honoured first, then roll/pitch, then yaw.  At the rotor floor or ceiling this
  leaves no attitude authority at all.
* ``priority="torque"`` (the improved controller, as flight stacks do): (1) the roll/pitch pair
  is scaled only if no collective thrust could carry it within the rotor range; (2) the total
  thrust is then clipped to what the rotors can give *with* that torque (the collective moves
  away from the floor or ceiling instead of the attitude torque collapsing); (3) yaw as above.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.errors import OptionsError
from morphquad.model.params import VehicleParams


def allocation_matrix(params: VehicleParams, arm_length_m: float) -> np.ndarray:
    """Matrix ``A(l)`` with ``[T, tau1, tau2, tau3] = A(l) @ f`` (f per-rotor thrusts, N).

    Returns
    -------
    ndarray, shape (4, 4)
    """
    ell = float(arm_length_m)
    k = params.moment_to_thrust_m
    return np.array([[1.0, 1.0, 1.0, 1.0], [0.0, ell, 0.0, -ell], [-ell, 0.0, ell, 0.0], [k, -k, k, -k]])


def wrench_from_rotor_thrusts(params: VehicleParams, rotor_thrust_n, arm_length_m):
    """Eq. (2): per-rotor thrusts (N, shape (..., 4)) -> (thrust N (...), torque N m (..., 3))."""
    f = np.asarray(rotor_thrust_n, dtype=float)
    ell = np.asarray(arm_length_m, dtype=float)
    k = params.moment_to_thrust_m
    thrust = f.sum(axis=-1)
    torque = np.stack(
        [
            ell * (f[..., 1] - f[..., 3]),
            ell * (f[..., 2] - f[..., 0]),
            k * (f[..., 0] - f[..., 1] + f[..., 2] - f[..., 3]),
        ],
        axis=-1,
    )
    return thrust, torque


def wrench_from_rotor_speeds(params: VehicleParams, rotor_speed_radps, arm_length_m):
    """Eq. (2) from rotor speeds (rad/s, shape (..., 4))."""
    w = np.asarray(rotor_speed_radps, dtype=float)
    return wrench_from_rotor_thrusts(params, params.thrust_coeff_n_per_radps2 * w * w, arm_length_m)


def rotor_thrusts_from_wrench(params: VehicleParams, thrust_n, torque_nm, arm_length_m):
    """Exact inverse of eq. (2): (T (...), tau (..., 3), l (...)) -> per-rotor thrusts (..., 4).

    Linear in ``(T, tau)``; its transpose is :func:`rotor_thrusts_vjp`.
    """
    t = np.asarray(thrust_n, dtype=float)
    tau = np.asarray(torque_nm, dtype=float)
    inv2l = 0.5 / np.asarray(arm_length_m, dtype=float)
    k4 = 0.25 / params.moment_to_thrust_m
    q = 0.25 * t
    r = tau[..., 0] * inv2l
    p = tau[..., 1] * inv2l
    y = tau[..., 2] * k4
    return np.stack([q - p + y, q + r - y, q + p + y, q - r - y], axis=-1)


def rotor_thrusts_vjp(params: VehicleParams, grad_f, torque_nm, arm_length_m):
    """Vector-Jacobian product of :func:`rotor_thrusts_from_wrench`.

    Parameters
    ----------
    grad_f : ndarray, shape (..., 4)
        Gradient of a scalar w.r.t. the per-rotor thrusts.
    torque_nm : ndarray, shape (..., 3)
    arm_length_m : ndarray, shape (...)

    Returns
    -------
    grad_thrust (...), grad_torque (..., 3), grad_arm_length (...)
    """
    g = np.asarray(grad_f, dtype=float)
    ell = np.asarray(arm_length_m, dtype=float)
    inv2l = 0.5 / ell
    k4 = 0.25 / params.moment_to_thrust_m
    g_t = 0.25 * g.sum(axis=-1)
    g_r = g[..., 1] - g[..., 3]
    g_p = g[..., 2] - g[..., 0]
    g_y = g[..., 0] - g[..., 1] + g[..., 2] - g[..., 3]
    grad_tau = np.stack([g_r * inv2l, g_p * inv2l, g_y * k4], axis=-1)
    tau = np.asarray(torque_nm, dtype=float)
    grad_ell = -(g_r * tau[..., 0] + g_p * tau[..., 1]) * inv2l / ell
    return g_t, grad_tau, grad_ell


@dataclass(frozen=True)
class AllocationResult:
    """Outcome of :func:`allocate`.

    Attributes
    ----------
    rotor_speed_radps : ndarray, shape (..., 4)
        Rotor speeds within the vehicle's range.
    thrust_n : ndarray, shape (...)
        Total thrust actually produced.
    torque_nm : ndarray, shape (..., 3)
        Torque actually produced.
    saturated : ndarray of bool, shape (...)
        True where the requested wrench could not be produced exactly.
    roll_pitch_scale, yaw_scale : ndarray, shape (...)
        Factors in [0, 1] applied to the roll/pitch pair and to the yaw torque.
    """

    rotor_speed_radps: np.ndarray
    thrust_n: np.ndarray
    torque_nm: np.ndarray
    saturated: np.ndarray
    roll_pitch_scale: np.ndarray
    yaw_scale: np.ndarray


@numba.njit(cache=True, inline="always")
def _largest_scale(base, delta, lo, hi):
    """Largest s in [0, 1] with lo <= base_j + s delta_j <= hi for the four rotors."""
    s = 1.0
    for j in range(4):
        if delta[j] > 0.0:
            s = min(s, (hi - base[j]) / delta[j])
        elif delta[j] < 0.0:
            s = min(s, (lo - base[j]) / delta[j])
    return max(s, 0.0)


@numba.njit(cache=True, error_model="numpy")
def _allocate_kernel(
    thrust, torque, ell, kappa, lo, hi, k_t, torque_first, speed, thrust_out, torque_out, saturated, s_rp, s_y
):
    """Per-sample saturating allocation (see :func:`allocate`); all arrays 1-D/2-D over samples."""
    for i in range(thrust.size):
        inv2l = 0.5 / ell[i]
        k4 = 0.25 / kappa
        dr = torque[i, 0] * inv2l
        dp = torque[i, 1] * inv2l
        dy = torque[i, 2] * k4
        d_rp = (-dp, dr, dp, -dr)
        d_y = (dy, -dy, dy, -dy)
        if torque_first:
            spread = 2.0 * max(abs(dr), abs(dp))  # max d - min d of the roll/pitch differentials
            s1 = 1.0 if spread <= hi - lo else (hi - lo) / spread
            dmax = s1 * max(abs(dr), abs(dp))
            q = min(max(0.25 * thrust[i], lo + dmax), hi - dmax)
            t = 4.0 * q
        else:
            t = min(max(thrust[i], 4.0 * lo), 4.0 * hi)
            q = 0.25 * t
            s1 = _largest_scale((q, q, q, q), d_rp, lo, hi)
        f0 = q + s1 * d_rp[0]
        f1 = q + s1 * d_rp[1]
        f2 = q + s1 * d_rp[2]
        f3 = q + s1 * d_rp[3]
        fb = (f0, f1, f2, f3)
        s2 = _largest_scale(fb, d_y, lo, hi)
        tot = 0.0
        fs = np.empty(4)
        for j in range(4):
            fj = min(max(fb[j] + s2 * d_y[j], lo), hi)
            fs[j] = fj
            speed[i, j] = np.sqrt(fj / k_t)
            tot += fj
        thrust_out[i] = tot
        torque_out[i, 0] = ell[i] * (fs[1] - fs[3])
        torque_out[i, 1] = ell[i] * (fs[2] - fs[0])
        torque_out[i, 2] = kappa * (fs[0] - fs[1] + fs[2] - fs[3])
        tol = 1e-9 * max(1.0, 4.0 * hi)
        saturated[i] = abs(t - thrust[i]) > tol or s1 < 1.0 - 1e-12 or s2 < 1.0 - 1e-12
        s_rp[i] = s1
        s_y[i] = s2


PRIORITIES = ("thrust", "torque")


def allocate(params: VehicleParams, thrust_n, torque_nm, arm_length_m, priority: str = "thrust") -> AllocationResult:
    """Saturating inverse of eq. (2) onto the rotor speed range (priorities in the module doc).

    Parameters
    ----------
    thrust_n : float or ndarray, shape (...)
    torque_nm : ndarray, shape (..., 3)
    arm_length_m : float or ndarray, shape (...)
    priority : str
        ``"thrust"`` (default, the paper's) or ``"torque"``.
    """
    if priority not in PRIORITIES:
        raise OptionsError(f"priority must be one of {PRIORITIES}, got {priority!r}")
    first = priority == "torque"
    if np.ndim(thrust_n) == 0 and np.ndim(arm_length_m) == 0 and np.shape(torque_nm) == (3,):
        return _allocate_one(params, float(thrust_n), torque_nm, float(arm_length_m), first)
    t_req = np.asarray(thrust_n, dtype=float)
    tau_req = np.asarray(torque_nm, dtype=float)
    shape = np.broadcast_shapes(t_req.shape, tau_req.shape[:-1], np.shape(arm_length_m))
    n = int(np.prod(shape)) if shape else 1
    t = np.ascontiguousarray(np.broadcast_to(t_req, shape), dtype=float).reshape(n)
    tau = np.ascontiguousarray(np.broadcast_to(tau_req, shape + (3,)), dtype=float).reshape(n, 3)
    ell = np.ascontiguousarray(np.broadcast_to(np.asarray(arm_length_m, float), shape)).reshape(n)
    speed, torque = np.empty((n, 4)), np.empty((n, 3))
    thrust, sat, s_rp, s_y = np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n), np.empty(n)
    _allocate_kernel(
        t,
        tau,
        ell,
        params.moment_to_thrust_m,
        params.rotor_thrust_min_n,
        params.rotor_thrust_max_n,
        params.thrust_coeff_n_per_radps2,
        first,
        speed,
        thrust,
        torque,
        sat,
        s_rp,
        s_y,
    )
    return AllocationResult(
        speed.reshape(shape + (4,)),
        thrust.reshape(shape),
        torque.reshape(shape + (3,)),
        sat.reshape(shape),
        s_rp.reshape(shape),
        s_y.reshape(shape),
    )


def _allocate_one(params: VehicleParams, thrust: float, torque, ell: float, first: bool) -> AllocationResult:
    """:func:`allocate` for one sample (the controller's hot path), same kernel."""
    speed, torque_out = np.empty((1, 4)), np.empty((1, 3))
    thr, sat, s_rp, s_y = np.empty(1), np.empty(1, dtype=np.bool_), np.empty(1), np.empty(1)
    _allocate_kernel(
        np.array([thrust]),
        np.asarray(torque, dtype=float).reshape(1, 3),
        np.array([ell]),
        params.moment_to_thrust_m,
        params.rotor_thrust_min_n,
        params.rotor_thrust_max_n,
        params.thrust_coeff_n_per_radps2,
        first,
        speed,
        thr,
        torque_out,
        sat,
        s_rp,
        s_y,
    )
    return AllocationResult(speed[0], thr[0], torque_out[0], sat[0], s_rp[0], s_y[0])


def torque_bounds_nm(
    params: VehicleParams, thrust_n, arm_length_m, shift_up_n: float = 0.0, shift_down_n: float = 0.0
) -> np.ndarray:
    """Symmetric torque magnitudes available about each body axis at a given thrust and arm.

    Each axis is taken alone (the others zero), with the rotors inside their range:
    ``|tau1|, |tau2| <= 2 l d`` and ``|tau3| <= 4 kappa margin``, ``margin`` the distance of the
    per-rotor collective ``T/4`` to the nearer rotor limit.  The torque-priority allocation moves
    the collective to carry a roll/pitch torque; the bound assumes it may move up from the floor by
    ``shift_up_n`` and down from the ceiling by ``shift_down_n`` (per rotor, N):
    ``d = min(q - f_min + shift_up, f_max - q + shift_down, (f_max - f_min) / 2)``.

    Returns
    -------
    ndarray, shape (..., 3), N m (non-negative)
    """
    lo, hi = params.rotor_thrust_min_n, params.rotor_thrust_max_n
    q = np.clip(0.25 * np.asarray(thrust_n, dtype=float), lo, hi)
    margin = np.minimum(q - lo, hi - q)
    rp = np.minimum(np.minimum(q - lo + shift_up_n, hi - q + shift_down_n), 0.5 * (hi - lo))
    ell = np.asarray(arm_length_m, dtype=float)
    return np.stack([2.0 * ell * rp, 2.0 * ell * rp, 4.0 * params.moment_to_thrust_m * margin], axis=-1)


ROTOR_SPIN_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0])
"""Spin direction of each rotor about body +z (1 and 3 opposite to 2 and 4, consistent with eq. 2)."""


def gyroscopic_torque_nm(params: VehicleParams, body_rate_radps, rotor_speed_radps) -> np.ndarray:
    """Rotor gyroscopic torque ``-w x h_r`` with ``h_r = J_r sum_j s_j w_j e3`` (body frame).

    Parameters
    ----------
    body_rate_radps : (..., 3)
    rotor_speed_radps : (..., 4)

    Returns
    -------
    ndarray (..., 3), N m -- the torque the rotors exert on the body.
    """
    om = np.asarray(body_rate_radps, dtype=float)
    h = params.rotor_inertia_kgm2 * np.asarray(rotor_speed_radps, dtype=float) @ ROTOR_SPIN_SIGNS
    return np.stack([-om[..., 1] * h, om[..., 0] * h, np.zeros_like(h)], axis=-1)
