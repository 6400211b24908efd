"""The rigid-body model of the full-dynamics reference, as CasADi expressions (eqs. 1-4).

Each stage ``k`` of the optimal-control problem carries a state vector and a control vector
whose components are named here once (:class:`StageLayout`); no other module indexes them by
number.  States: position ``p`` (m, world, z up), velocity ``v`` (m/s), the body -> world
quaternion ``q`` (scalar first), body rates ``w`` (rad/s); for a morphing vehicle the arm length
``l`` (m), its rate ``l'`` (m/s) and the servo angle ``alpha`` (rad); last, the duration ``T``
(s) of the segment the node's interval belongs to (each of its ``K`` intervals lasts ``T / K``).
Controls: the four rotor thrusts ``f`` (N); for a morphing vehicle the servo rate ``alpha'``
(rad/s); last, the step ``dT`` of the segment duration to the next node (fixed at zero inside a
segment, free where a new segment starts).  Carrying the segment duration as a state keeps every
constraint stage-wise, the structure that ``fatrop`` exploits, and keeps that variable of order
one second (well scaled, unlike ``T / K``).

Dynamics (eq. 1): ``v' = R e3 (sum f + k_L (|v|^2 - (v . z_b)^2)) / m - g e3 - c_d v - c_q |v| v``,
``q' = q (x) (0, w) / 2``, ``J(l) w' = tau - J'(l) w - w x J(l) w`` with
``tau = (l (f2 - f4), l (f3 - f1), kappa (f1 - f2 + f3 - f4))`` (the allocation of eq. 2),
``J(l) = J_base + J_arm l^2``, and eq. (4) ``l'' = a l' + b l + c alpha + d`` for the arm.  One
step is RK4 over ``T / K`` with the controls held (no rotor dynamics), its quaternion renormalised
(a projection: the unit norm holds at every node without a constraint row, whose gradient RK4's
tiny norm drift would make nearly degenerate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.model.params import VehicleParams

POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
QUATERNION = slice(6, 10)
QUATERNION_TILT = slice(7, 9)  # (qx, qy): zero for a level attitude of any yaw
BODY_RATE = slice(10, 13)
ROTOR_THRUST = slice(0, 4)


@dataclass(frozen=True)
class StageLayout:
    """Named components of one stage's state and control vectors (module docstring).

    Attributes
    ----------
    morphing : bool
    nx, nu : int                     state and control sizes
    arm_length, arm_rate, servo_angle : int or None   state indices (None: rigid)
    segment_time : int               state index of the segment duration ``T``, s
    servo_rate : int or None         control index (None: rigid)
    segment_step : int               control index of ``dT``, s
    """

    morphing: bool
    nx: int
    nu: int
    arm_length: int | None
    arm_rate: int | None
    servo_angle: int | None
    segment_time: int
    servo_rate: int | None
    segment_step: int

    @classmethod
    def for_vehicle(cls, morphing: bool) -> StageLayout:
        """The layout of a morphing (arm states and servo rate) or a rigid vehicle."""
        if morphing:
            return cls(True, 17, 6, 13, 14, 15, 16, 4, 5)
        return cls(False, 14, 5, None, None, None, 13, None, 4)

    @property
    def physical(self) -> slice:
        """The states the dynamics integrate (all but the segment duration)."""
        return slice(0, self.segment_time)


def quaternion_product(ca, q, r):
    """Hamilton product ``q (x) r`` of scalar-first quaternions (CasADi expressions)."""
    return ca.vertcat(
        q[0] * r[0] - q[1] * r[1] - q[2] * r[2] - q[3] * r[3],
        q[0] * r[1] + q[1] * r[0] + q[2] * r[3] - q[3] * r[2],
        q[0] * r[2] - q[1] * r[3] + q[2] * r[0] + q[3] * r[1],
        q[0] * r[3] + q[1] * r[2] - q[2] * r[1] + q[3] * r[0],
    )


def body_z_axis(ca, q):
    """World body z axis of the (normalised) quaternion ``q``: RK4's norm drift earns no thrust."""
    zb = ca.vertcat(
        2 * (q[1] * q[3] + q[0] * q[2]),
        2 * (q[2] * q[3] - q[0] * q[1]),
        q[0] ** 2 - q[1] ** 2 - q[2] ** 2 + q[3] ** 2,
    )
    return zb / ca.sumsqr(q)


def _translational(ca, v: VehicleParams, x, thrust):
    """``v'`` of eq. (1b): thrust (with translational lift) along body z, gravity and drag."""
    vel, zb = x[VELOCITY], body_z_axis(ca, x[QUATERNION])
    speed2 = ca.sumsqr(vel)
    force = thrust
    if v.translational_lift_n_per_mps2 > 0:
        force = force + v.translational_lift_n_per_mps2 * (speed2 - ca.dot(vel, zb) ** 2)
    acc = zb * force / v.mass_kg - ca.vertcat(0, 0, GRAVITY_MPS2) - v.drag_coeff_per_s * vel
    if v.drag_quadratic_per_m > 0:
        acc = acc - v.drag_quadratic_per_m * ca.sqrt(speed2 + 1e-9) * vel
    return acc


def _rotational(ca, v: VehicleParams, w, f, arm_m, arm_rate_mps):
    """``w'`` of eq. (1c) with ``J(l)`` and ``J'(l) = 2 J_arm l l'``."""
    kappa = v.moment_coeff_nm_per_radps2 / v.thrust_coeff_n_per_radps2
    jb, ja = np.asarray(v.inertia_base_kgm2, float), np.asarray(v.inertia_arm_kg, float)
    j = [jb[k] + ja[k] * arm_m**2 for k in range(3)]
    jd = [2 * ja[k] * arm_m * arm_rate_mps for k in range(3)]
    tau = ca.vertcat(arm_m * (f[1] - f[3]), arm_m * (f[2] - f[0]), kappa * (f[0] - f[1] + f[2] - f[3]))
    cross = ca.cross(w, ca.vertcat(j[0] * w[0], j[1] * w[1], j[2] * w[2]))
    return ca.vertcat(*[(tau[k] - jd[k] * w[k] - cross[k]) / j[k] for k in range(3)])


def state_derivative(ca, v: VehicleParams, layout: StageLayout, fixed_arm_m: float):
    """``x' = f(x, u)`` over the physical states as a CasADi SX function (module docstring)."""
    x = ca.SX.sym("x", layout.physical.stop)
    u = ca.SX.sym("u", layout.nu)
    f = u[ROTOR_THRUST]
    w = x[BODY_RATE]
    arm = x[layout.arm_length] if layout.morphing else fixed_arm_m
    arm_rate = x[layout.arm_rate] if layout.morphing else 0.0
    parts = [
        x[VELOCITY],
        _translational(ca, v, x, f[0] + f[1] + f[2] + f[3]),
        0.5 * quaternion_product(ca, x[QUATERNION], ca.vertcat(0, w)),
        _rotational(ca, v, w, f, arm, arm_rate),
    ]
    if layout.morphing:
        assert v.arm is not None
        servo = x[layout.servo_angle]
        parts += [arm_rate, v.arm.dynamics.acceleration(arm, arm_rate, servo), u[layout.servo_rate]]
    return ca.Function("f", [x, u], [ca.vertcat(*parts)])


def rk4_step(ca, v: VehicleParams, layout: StageLayout, fixed_arm_m: float, intervals_per_segment: int):
    """One RK4 step over ``T / K``: ``x_{k+1} = F(x_k, u_k)`` (SX function, module docstring).

    The segment duration carries over, plus the control ``dT``.
    """
    f = state_derivative(ca, v, layout, fixed_arm_m)
    x = ca.SX.sym("x", layout.nx)
    u = ca.SX.sym("u", layout.nu)
    y, seg_t = x[layout.physical], x[layout.segment_time]
    h = seg_t / intervals_per_segment
    k1 = f(y, u)
    k2 = f(y + 0.5 * h * k1, u)
    k3 = f(y + 0.5 * h * k2, u)
    k4 = f(y + h * k3, u)
    nxt = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    q = nxt[QUATERNION]
    nxt[QUATERNION] = q / ca.sqrt(ca.sumsqr(q))
    return ca.Function("F", [x, u], [ca.vertcat(nxt, seg_t + u[layout.segment_step])])
