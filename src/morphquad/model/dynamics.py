"""Nonlinear 6-DOF dynamics of the morphing quadrotor (paper eq. 1 with SPEC-NOTES).

State (world z-up, quaternion scalar first, body rates in the body frame)::

    p (3, m)  v (3, m/s)  q (4)  w (3, rad/s)  rotor speeds (4, rad/s)  l (m)  l' (m/s)

Equations::

    p' = v
    m v' = -m g e3 + R(q) [0, 0, T + k_L |v_perp|^2] - m (c_d + c_2 |v|) v + m d(t)
                                                                 (eq. 1b, lift, drag, disturbance)
    q' = 1/2 q x (0, w)
    d(J(l) w)/dt = tau - w x J(l) w - w x h_r                    (eq. 1c with J' w, gyro)
    w_j' = (w_cmd_j - w_j) / tau_m                               (first-order motors)
    l'' = a l' + b l + c alpha + d                               (eq. 4, servo angle alpha)

with ``T, tau`` from eq. (2) at the current arm length and ``h_r = J_r (-w1 + w2 - w3 + w4) e3``
(rotors 1 and 3 spin opposite to 2 and 4).  The kernel is compiled with numba.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.model.packing import (
    C_ARM,
    C_CD,
    C_CD2,
    C_G,
    C_HAS_ARM,
    C_JA,
    C_JB,
    C_JR,
    C_KM,
    C_KT,
    C_LIFT,
    C_MASS,
    C_TAU_M,
    pack_vehicle,
)
from morphquad.model.params import VehicleParams

STATE_SIZE = 19
SL_POS = slice(0, 3)
SL_VEL = slice(3, 6)
SL_QUAT = slice(6, 10)
SL_RATE = slice(10, 13)
SL_ROTOR = slice(13, 17)
IDX_ARM = 17
IDX_ARM_RATE = 18


@dataclass(frozen=True)
class PlantState:
    """Full plant state (one instant).

    Attributes
    ----------
    position_m, velocity_mps : ndarray (3,)  world frame
    quaternion_wxyz : ndarray (4,)           body -> world, scalar first
    body_rate_radps : ndarray (3,)           body frame
    rotor_speed_radps : ndarray (4,)
    arm_length_m, arm_rate_mps : float
    servo_angle_rad : float                  actual (rate-limited) servo angle
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_wxyz: np.ndarray
    body_rate_radps: np.ndarray
    rotor_speed_radps: np.ndarray
    arm_length_m: float
    arm_rate_mps: float
    servo_angle_rad: float

    def to_vector(self) -> np.ndarray:
        """Pack into the kernel's (19,) layout (servo angle excluded)."""
        x = np.empty(STATE_SIZE)
        x[SL_POS] = self.position_m
        x[SL_VEL] = self.velocity_mps
        q = np.asarray(self.quaternion_wxyz, float)
        x[SL_QUAT] = q / np.linalg.norm(q)
        x[SL_RATE] = self.body_rate_radps
        x[SL_ROTOR] = self.rotor_speed_radps
        x[IDX_ARM] = self.arm_length_m
        x[IDX_ARM_RATE] = self.arm_rate_mps
        return x

    @classmethod
    def from_vector(cls, x: np.ndarray, servo_angle_rad: float) -> PlantState:
        """Unpack a (19,) kernel vector."""
        x = np.array(x, dtype=float)
        return cls(
            x[SL_POS],
            x[SL_VEL],
            x[SL_QUAT],
            x[SL_RATE],
            x[SL_ROTOR],
            float(x[IDX_ARM]),
            float(x[IDX_ARM_RATE]),
            float(servo_angle_rad),
        )

    @classmethod
    def hover(
        cls,
        params: VehicleParams,
        position_m=(0.0, 0.0, 1.0),
        arm_length_m: float | None = None,
        servo_angle_rad: float | None = None,
    ) -> PlantState:
        """Hover at rest at ``position_m`` with rotors at hover speed.

        A morphing vehicle's arm defaults to ``arm_length_max_m`` held by the servo angle
        whose static arm length it is.
        """
        ell = params.arm_length_max_m if arm_length_m is None else float(arm_length_m)
        if servo_angle_rad is None:
            servo_angle_rad = 0.0
            if params.arm is not None:
                servo_angle_rad = float(params.arm.dynamics.servo_angle_for(ell, 0.0, 0.0))
        w = params.hover_rotor_speed_radps
        return cls(
            np.asarray(position_m, float),
            np.zeros(3),
            np.array([1.0, 0, 0, 0]),
            np.zeros(3),
            np.full(4, w),
            ell,
            0.0,
            float(servo_angle_rad),
        )


@numba.njit(cache=True)
def _derivative(x, rotor_cmd, alpha, dist, c):
    m, g, kt, km = c[C_MASS], c[C_G], c[C_KT], c[C_KM]
    tau_m, jr, cd, cd2 = c[C_TAU_M], c[C_JR], c[C_CD], c[C_CD2]
    dx = np.zeros(19)
    w1, w2, w3, w4 = x[13], x[14], x[15], x[16]
    f1, f2, f3, f4 = kt * w1 * w1, kt * w2 * w2, kt * w3 * w3, kt * w4 * w4
    ell, ell_d = x[17], x[18]
    thrust = f1 + f2 + f3 + f4
    t1 = ell * (f2 - f4)
    t2 = ell * (f3 - f1)
    t3 = km * (w1 * w1 - w2 * w2 + w3 * w3 - w4 * w4)
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    # third column of R(q): the body z axis in the world frame
    zx = 2.0 * (qx * qz + qw * qy)
    zy = 2.0 * (qy * qz - qw * qx)
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    if c[C_LIFT] > 0.0:  # translational lift: k |v_perp|^2 along body z
        vz = x[3] * zx + x[4] * zy + x[5] * zz
        thrust += c[C_LIFT] * max(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] - vz * vz, 0.0)
    a_t = thrust / m
    drag = cd + cd2 * np.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    dx[0], dx[1], dx[2] = x[3], x[4], x[5]
    dx[3] = a_t * zx - drag * x[3] + dist[0]
    dx[4] = a_t * zy - drag * x[4] + dist[1]
    dx[5] = a_t * zz - g - drag * x[5] + dist[2]
    p, q, r = x[10], x[11], x[12]
    dx[6] = 0.5 * (-qx * p - qy * q - qz * r)
    dx[7] = 0.5 * (qw * p + qy * r - qz * q)
    dx[8] = 0.5 * (qw * q + qz * p - qx * r)
    dx[9] = 0.5 * (qw * r + qx * q - qy * p)
    l2 = ell * ell
    jx, jy, jz = c[C_JB] + c[C_JA] * l2, c[C_JB + 1] + c[C_JA + 1] * l2, c[C_JB + 2] + c[C_JA + 2] * l2
    djx, djy, djz = 2.0 * c[C_JA] * ell * ell_d, 2.0 * c[C_JA + 1] * ell * ell_d, 2.0 * c[C_JA + 2] * ell * ell_d
    h = jr * (-w1 + w2 - w3 + w4)
    dx[10] = (t1 - djx * p - (q * jz * r - r * jy * q) - q * h) / jx
    dx[11] = (t2 - djy * q - (r * jx * p - p * jz * r) + p * h) / jy
    dx[12] = (t3 - djz * r - (p * jy * q - q * jx * p)) / jz
    if tau_m > 0.0:
        for j in range(4):
            dx[13 + j] = (rotor_cmd[j] - x[13 + j]) / tau_m
    if c[C_HAS_ARM] > 0.0:
        dx[17] = ell_d
        dx[18] = c[C_ARM] * ell_d + c[C_ARM + 1] * ell + c[C_ARM + 2] * alpha + c[C_ARM + 3]
    return dx


@numba.njit(cache=True)
def rk4_step(x, rotor_cmd, alpha, dist, c, dt):
    """One classical RK4 step of the plant with inputs held over the step (ZOH).

    Parameters
    ----------
    x : ndarray (19,)  packed state
    rotor_cmd : ndarray (4,)  commanded rotor speeds, rad/s (already within range)
    alpha : float  servo angle, rad
    dist : ndarray (3,)  additive translational acceleration, m/s^2
    c : ndarray  :func:`~morphquad.model.packing.pack_vehicle`
    dt : float  step, s
    """
    if c[C_TAU_M] <= 0.0:
        x = x.copy()
        for k in range(4):  # element copies (a slice assignment compiles numba's shape-error path)
            x[13 + k] = rotor_cmd[k]
    k1 = _derivative(x, rotor_cmd, alpha, dist, c)
    k2 = _derivative(x + 0.5 * dt * k1, rotor_cmd, alpha, dist, c)
    k3 = _derivative(x + 0.5 * dt * k2, rotor_cmd, alpha, dist, c)
    k4 = _derivative(x + dt * k3, rotor_cmd, alpha, dist, c)
    xn = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    nq = np.sqrt(xn[6] ** 2 + xn[7] ** 2 + xn[8] ** 2 + xn[9] ** 2)
    for i in range(6, 10):
        xn[i] /= nq
    return xn


def state_derivative(params: VehicleParams, state: PlantState, rotor_cmd_radps, disturbance_mps2=(0, 0, 0)):
    """Time derivative of the packed state for a given state and inputs (for tests/analysis).

    Returns
    -------
    ndarray (19,)  in the layout of :meth:`PlantState.to_vector`
    """
    return _derivative(
        state.to_vector(),
        np.asarray(rotor_cmd_radps, float),
        float(state.servo_angle_rad),
        np.asarray(disturbance_mps2, float),
        pack_vehicle(params),
    )


@numba.njit(cache=True)
def imu_truth(x0, x1, dt, g):
    """The true IMU sample over one step from state ``x0`` to ``x1`` (packed, (19,)).

    Returns (6,): the mean body rate (rad/s) and the mean specific force ``R^T (a + g e3)``
    (m/s^2, body frame) with ``a = (v1 - v0) / dt`` and ``R`` at the step's mid-attitude.
    """
    out = np.empty(6)
    for i in range(3):
        out[i] = 0.5 * (x0[10 + i] + x1[10 + i])
    qw, qx, qy, qz = x0[6] + x1[6], x0[7] + x1[7], x0[8] + x1[8], x0[9] + x1[9]
    n = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw / n, qx / n, qy / n, qz / n
    a0 = (x1[3] - x0[3]) / dt
    a1 = (x1[4] - x0[4]) / dt
    a2 = (x1[5] - x0[5]) / dt + g
    # R^T a
    out[3] = (1 - 2 * (qy * qy + qz * qz)) * a0 + 2 * (qx * qy + qw * qz) * a1 + 2 * (qx * qz - qw * qy) * a2
    out[4] = 2 * (qx * qy - qw * qz) * a0 + (1 - 2 * (qx * qx + qz * qz)) * a1 + 2 * (qy * qz + qw * qx) * a2
    out[5] = 2 * (qx * qz + qw * qy) * a0 + 2 * (qy * qz - qw * qx) * a1 + (1 - 2 * (qx * qx + qy * qy)) * a2
    return out
