"""Online estimate of the aerodynamics and the steady push: a Kalman filter on the acceleration
the rotors' thrust does not explain (the translational disturbance observer of
:mod:`morphquad.estimation.estimator`).

The residual is the measured specific force less the thrust per unit mass the rotor telemetry
gives, in the body frame, ``e = f_m - (T / m) e3`` (m/s^2).  Its model, linear in the parameters
``theta = (d_h, d_v, k, s, b_x, b_y, b_z)`` (rotor drag as in Faessler et al., "Differential
flatness of quadrotor dynamics subject to rotor drag", with a lift term and the rest)::

    e_x = -d_h rho v_x + (R^T b)_x
    e_y = -d_h rho v_y + (R^T b)_y
    e_z = -d_v rho v_z + k (v_x^2 + v_y^2) + s T / m + (R^T b)_z       - c_2 |v| v   (all axes, fixed)

with ``v`` the velocity in the body frame and ``rho`` the mean rotor speed over the model's hover
speed (a rotor's drag grows with its speed): ``d_h``, ``d_v`` (1/s, at hover speed) the drag across
and along the thrust axis, ``k`` (1/m) the translational lift per unit mass, ``s`` the thrust-scale error (a
mass or thrust coefficient off by ``s``: the rotors give ``(1 + s) T`` of what the model says) and
``b`` a steady world-frame acceleration (an updraft, whatever is left).  ``c_2`` is the vehicle's
quadratic drag, kept as it is.  The parameters start at the vehicle's values (``d_h = d_v =
drag_coeff_per_s``, ``k = translational_lift / m``, ``s = 0``, ``b`` the initial disturbance), so
an ``identify drag`` fit is a better start, follow random walks, are kept within physical ranges
(:data:`PARAM_MIN`, :data:`PARAM_MAX`), and each innovation is clipped to three residual sigmas
(a flight's transients do not teach the filter what the air does).  The acceleration disturbance
the controller rejects is the model's value now, world frame, without the thrust-scale term
(``R (e_model - s T / m e3)``): its velocity-dependent part follows the velocity at once instead
of through a low-pass.  The controller divides its thrust command by ``1 + s`` instead (a term
along the current body axis would turn with the attitude the controller is about to change).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.estimation.eskf import _rot

N_PARAM = 7
"""Parameters: d_h, d_v, k, s, b (3)."""
PARAM_MIN = (0.0, 0.0, 0.0, -0.3)
PARAM_MAX = (2.0, 2.0, 0.1, 0.3)
"""The ranges the drag (1/s), lift (1/m) and thrust-scale estimates are kept in."""


@numba.njit(cache=True, error_model="numpy")
def aero_update(th, p, out, dt, quat, vel_w, accel_b, thrust_n, rho, mass, quad_drag, q_rate, r_var):
    """One filter step (module docstring), in place.

    Parameters
    ----------
    th : (7,) parameters;  p : (7, 7) their covariance
    out : (6,) the prediction now, world frame: the whole disturbance (3), its aerodynamic part (3)
    dt : float, s
    quat : (4,) attitude, body -> world (wxyz)
    vel_w : (3,) world-frame velocity, m/s
    accel_b : (3,) measured specific force, body frame, m/s^2
    thrust_n : float  total rotor thrust from the telemetry, N
    rho : float  mean rotor speed over the model's hover speed
    mass : float, kg
    quad_drag : float  the vehicle's quadratic drag c_2, 1/m
    q_rate : (7,) process-noise variances per second
    r_var : float  residual variance per axis, (m/s^2)^2
    """
    n = N_PARAM
    rot = np.empty((3, 3))
    _rot(quat, rot)
    for i in range(n):
        p[i, i] += q_rate[i] * dt
    vb = np.empty(3)
    for j in range(3):
        vb[j] = rot[0, j] * vel_w[0] + rot[1, j] * vel_w[1] + rot[2, j] * vel_w[2]
    speed = math.sqrt(vb[0] * vb[0] + vb[1] * vb[1] + vb[2] * vb[2])
    a_t = thrust_n / mass
    h = np.zeros((3, n))
    h[0, 0], h[1, 0], h[2, 1] = -rho * vb[0], -rho * vb[1], -rho * vb[2]
    h[2, 2] = vb[0] * vb[0] + vb[1] * vb[1]
    h[2, 3] = a_t
    for j in range(3):
        for c in range(3):
            h[j, 4 + c] = rot[c, j]
    e = np.empty(3)
    e[0], e[1], e[2] = accel_b[0], accel_b[1], accel_b[2] - a_t
    for j in range(3):
        e[j] += quad_drag * speed * vb[j]  # the fixed quadratic drag is no residual
    ph = np.empty(n)
    gate = 3.0 * math.sqrt(r_var)
    for j in range(3):  # three scalar updates, each innovation clipped to 3 residual sigmas
        innov = e[j]
        for c in range(n):
            innov -= h[j, c] * th[c]
        innov = min(max(innov, -gate), gate)
        s = r_var
        for a in range(n):
            acc = 0.0
            for c in range(n):
                acc += p[a, c] * h[j, c]
            ph[a] = acc
            s += h[j, a] * acc
        for a in range(n):
            th[a] += ph[a] / s * innov
        for a in range(n):
            for c in range(n):
                p[a, c] -= ph[a] * ph[c] / s
    for i in range(4):  # the parameters within their physical ranges
        th[i] = min(max(th[i], PARAM_MIN[i]), PARAM_MAX[i])
    aero_b = np.empty(3)
    aero_b[0] = -(rho * th[0] + quad_drag * speed) * vb[0]
    aero_b[1] = -(rho * th[0] + quad_drag * speed) * vb[1]
    aero_b[2] = -(rho * th[1] + quad_drag * speed) * vb[2] + th[2] * h[2, 2]
    for i in range(3):
        aero_w = rot[i, 0] * aero_b[0] + rot[i, 1] * aero_b[1] + rot[i, 2] * aero_b[2]
        out[3 + i] = aero_w
        out[i] = aero_w + th[4 + i]


def model_acceleration(quat, vel_w, drag_per_s: float, quad_drag_per_m: float, lift_per_m: float) -> np.ndarray:
    """The vehicle's own aerodynamic model (the plant's, :mod:`morphquad.model.dynamics`) as an
    acceleration, world frame (3,): ``-(c_1 + c_2 |v|) v + k |v_perp|^2 z_b``."""
    v = np.asarray(vel_w, dtype=float)
    w, x, y, z = (float(c) for c in quat)
    zb = np.array([2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)])
    speed2 = float(v @ v)
    out = -(drag_per_s + quad_drag_per_m * math.sqrt(speed2)) * v
    if lift_per_m > 0.0:
        out = out + lift_per_m * max(speed2 - float(v @ zb) ** 2, 0.0) * zb
    return out


def parameter_names() -> tuple[str, ...]:
    """Names of the filter's parameters, in order (units in the module docstring)."""
    return ("drag_across_per_s", "drag_along_per_s", "lift_per_m", "thrust_scale", "push_x", "push_y", "push_z")
