"""Arm mechanism: servo-angle geometry (paper Sec. II.B, Fig. 1c) and arm dynamics (eq. 4).

Geometry (SPEC-NOTES fixes the paper's misprint: ``l_p`` is a constant)::

    l1(alpha) = sqrt((lx sin alpha)^2 + (lf - lx cos alpha)^2)
    l(alpha)  = ld + lp + lf - l1(alpha)

Dynamics, eq. (4) with the offset ``d`` that SPEC-NOTES adds::

    l'' = a l' + b l + c alpha + d
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.errors import InputError, VehicleParamsError
from morphquad.model.schema import normalise, param, validate_declared


@dataclass(frozen=True, kw_only=True)
class ArmGeometry:
    """Linkage lengths of the morphing arm (Fig. 1c), all in m.

    Parameters
    ----------
    lx_m, lf_m, ld_m, lp_m : float
        The paper's ``l_x``, ``l_f``, ``l_d`` and (constant) ``l_p``.
    """

    # le 100 m: the arm's own bound (VehicleParams.arm_length_max_m)
    lx_m: float = param("m", "crank length l_x (Fig. 1c)", gt=0, le=100)
    lf_m: float = param("m", "fixed link length l_f", gt=0, le=100)
    ld_m: float = param("m", "offset l_d", gt=0, le=100)
    lp_m: float = param("m", "constant l_p (SPEC-NOTES: the paper's l_p = l1 + l2 is a misprint)", gt=0, le=100)

    def __post_init__(self) -> None:
        normalise(self)

    def validate(self, prefix: str = "geometry") -> None:
        """Raise :class:`VehicleParamsError` on a non-positive or non-finite length."""
        validate_declared(self, f"{prefix}.")

    def _l1(self, alpha_rad: np.ndarray) -> np.ndarray:
        return np.sqrt(self.lx_m**2 + self.lf_m**2 - 2.0 * self.lx_m * self.lf_m * np.cos(alpha_rad))

    def arm_length_m(self, servo_angle_rad: np.ndarray | float) -> np.ndarray:
        """Arm length ``l(alpha)`` in m; any shape, elementwise."""
        alpha = np.asarray(servo_angle_rad, dtype=float)
        return self.ld_m + self.lp_m + self.lf_m - self._l1(alpha)

    def arm_length_gradient(self, servo_angle_rad: np.ndarray | float) -> np.ndarray:
        """``dl/dalpha = -lx lf sin(alpha) / l1(alpha)`` in m/rad; elementwise."""
        alpha = np.asarray(servo_angle_rad, dtype=float)
        return -self.lx_m * self.lf_m * np.sin(alpha) / self._l1(alpha)

    def servo_angle_rad(self, arm_length_m: np.ndarray | float) -> np.ndarray:
        """Inverse map on ``alpha in [0, pi]``; raises :class:`InputError` outside the reachable range."""
        ell = np.asarray(arm_length_m, dtype=float)
        lo, hi = float(self.arm_length_m(math.pi)), float(self.arm_length_m(0.0))
        tol = 1e-12
        if np.any(~np.isfinite(ell)) or np.any(ell < lo - tol) or np.any(ell > hi + tol):
            raise InputError(
                f"arm length outside the mechanism's reachable range [{lo:.4f}, {hi:.4f}] m: "
                f"got min {np.nanmin(ell):.4f}, max {np.nanmax(ell):.4f}"
            )
        l1 = self.ld_m + self.lp_m + self.lf_m - ell
        cos_a = (self.lx_m**2 + self.lf_m**2 - l1**2) / (2.0 * self.lx_m * self.lf_m)
        return np.arccos(np.clip(cos_a, -1.0, 1.0))


@dataclass(frozen=True, kw_only=True)
class ArmDynamics:
    """Linear arm-length dynamics ``l'' = a l' + b l + c alpha + d`` (eq. 4 plus offset).

    Parameters
    ----------
    a_per_s : float
        Damping term ``a`` (1/s), negative for a stable arm.
    b_per_s2 : float
        Stiffness term ``b`` (1/s^2), negative for a stable arm.
    c_m_per_rad_s2 : float
        Servo gain ``c`` (m/(rad s^2)), non-zero.
    d_m_per_s2 : float
        Offset ``d`` (m/s^2); 0 reproduces the paper's form.
    """

    # physical bounds, generous: an arm's natural frequency sqrt(-b) of at most 1000 rad/s (the
    # paper's is 15), a damping ratio of at most 5 there, a static gain of at most 1 m/rad
    a_per_s: float = param("1/s", "damping term a of eq. (4) (< 0: stable; at least -1e4)", lt=0, ge=-1e4)
    b_per_s2: float = param("1/s^2", "stiffness term b of eq. (4) (< 0: stable; at least -1e6)", lt=0, ge=-1e6)
    c_m_per_rad_s2: float = param("m/(rad s^2)", "servo gain c of eq. (4) (non-zero; |c| <= 1e6)", ge=-1e6, le=1e6)
    d_m_per_s2: float = param(
        "m/s^2", "offset d (SPEC-NOTES; 0 is the paper's form; |d| <= 1e6)", default=0.0, ge=-1e6, le=1e6
    )

    def __post_init__(self) -> None:
        normalise(self)

    @classmethod
    def from_second_order(
        cls,
        *,
        natural_frequency_radps: float,
        damping_ratio: float,
        arm_length_at_min_servo_m: float,
        arm_length_at_max_servo_m: float,
        servo_angle_min_rad: float = 0.0,
        servo_angle_max_rad: float = math.pi,
    ) -> ArmDynamics:
        """Build ``(a, b, c, d)`` from a natural frequency, a damping ratio and a static line.

        The static gain is the straight line through the two geometric end points
        ``(alpha_min, l_at_min)`` and ``(alpha_max, l_at_max)`` (SPEC-NOTES).
        """
        wn2 = natural_frequency_radps**2
        slope = (arm_length_at_max_servo_m - arm_length_at_min_servo_m) / (servo_angle_max_rad - servo_angle_min_rad)
        intercept = arm_length_at_min_servo_m - slope * servo_angle_min_rad
        return cls(
            a_per_s=-2.0 * damping_ratio * natural_frequency_radps,
            b_per_s2=-wn2,
            c_m_per_rad_s2=wn2 * slope,
            d_m_per_s2=wn2 * intercept,
        )

    def validate(self, prefix: str = "dynamics") -> None:
        """Raise :class:`VehicleParamsError` for non-finite, unstable or input-free models."""
        validate_declared(self, f"{prefix}.")
        if self.c_m_per_rad_s2 == 0:
            raise VehicleParamsError(f"{prefix}.c_m_per_rad_s2", "must be non-zero")

    @property
    def natural_frequency_radps(self) -> float:
        """``sqrt(-b)`` in rad/s."""
        return math.sqrt(-self.b_per_s2)

    @property
    def damping_ratio(self) -> float:
        """``-a / (2 sqrt(-b))``."""
        return -self.a_per_s / (2.0 * self.natural_frequency_radps)

    def acceleration(self, arm_length_m, arm_rate_mps, servo_angle_rad):
        """Right-hand side of eq. (4): ``l''`` in m/s^2; elementwise."""
        return (
            self.a_per_s * np.asarray(arm_rate_mps)
            + self.b_per_s2 * np.asarray(arm_length_m)
            + self.c_m_per_rad_s2 * np.asarray(servo_angle_rad)
            + self.d_m_per_s2
        )

    def static_arm_length_m(self, servo_angle_rad):
        """Equilibrium arm length for a constant servo angle, ``-(c alpha + d) / b``."""
        return -(self.c_m_per_rad_s2 * np.asarray(servo_angle_rad) + self.d_m_per_s2) / self.b_per_s2

    def servo_angle_for(self, arm_length_m, arm_rate_mps, arm_acc_mps2):
        """Eq. (4) solved for the servo angle: ``alpha = (l'' - a l' - b l - d) / c``.

        Linear, so its gradient is ``(-b, -a, 1) / c`` w.r.t. ``(l, l', l'')``
        (:meth:`servo_angle_gradient`).
        """
        return (
            np.asarray(arm_acc_mps2)
            - self.a_per_s * np.asarray(arm_rate_mps)
            - self.b_per_s2 * np.asarray(arm_length_m)
            - self.d_m_per_s2
        ) / self.c_m_per_rad_s2

    def servo_rate_for(self, arm_rate_mps, arm_acc_mps2, arm_jerk_mps3):
        """Time derivative of :meth:`servo_angle_for`: ``(l''' - a l'' - b l') / c``, rad/s."""
        return (
            np.asarray(arm_jerk_mps3)
            - self.a_per_s * np.asarray(arm_acc_mps2)
            - self.b_per_s2 * np.asarray(arm_rate_mps)
        ) / self.c_m_per_rad_s2

    def servo_angle_gradient(self) -> tuple[float, float, float]:
        """``d alpha / d(l, l', l'')``; the same coefficients map ``(l', l'', l''')`` to the rate."""
        c = self.c_m_per_rad_s2
        return (-self.b_per_s2 / c, -self.a_per_s / c, 1.0 / c)
