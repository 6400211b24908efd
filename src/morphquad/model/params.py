"""Frozen vehicle parameter types (SI units) and their validation.

The inertia model is ``J(l) = diag(inertia_base_kgm2 + inertia_arm_kg * l**2)``: the
``morphing`` preset of SPEC-NOTES uses ``Jxx = Jyy = Jb_xy + 2 m_r l^2`` and
``Jzz = Jb_z + 4 m_r l^2``, i.e. ``inertia_arm_kg = (2 m_r, 2 m_r, 4 m_r)``.  A rigid
vehicle has ``arm_length_min_m == arm_length_max_m`` and no arm mechanism.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from morphquad.constants import GRAVITY_MPS2, NUM_ROTORS
from morphquad.errors import VehicleParamsError
from morphquad.model.arm import ArmDynamics, ArmGeometry


def _check_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise VehicleParamsError(name, f"must be finite, got {value!r}")


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    _check_finite(name, value)
    if value < 0 or (value == 0 and not allow_zero):
        raise VehicleParamsError(name, f"must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class ArmMechanism:
    """Servo-driven arm mechanism: geometry (Fig. 1c), dynamics (eq. 4) and servo limits.

    Parameters
    ----------
    geometry : ArmGeometry
        Linkage lengths mapping servo angle to arm length.
    dynamics : ArmDynamics
        Second-order arm-length dynamics of eq. (4) with offset ``d``.
    servo_angle_min_rad, servo_angle_max_rad : float
        Servo angle range (default 0 .. pi).
    servo_rate_max_radps : float
        Servo slew-rate limit in rad/s (default 6).
    """

    geometry: ArmGeometry
    dynamics: ArmDynamics
    servo_angle_min_rad: float = 0.0
    servo_angle_max_rad: float = math.pi
    servo_rate_max_radps: float = 6.0

    def validate(self, prefix: str = "arm") -> None:
        """Raise :class:`VehicleParamsError` naming the first invalid field."""
        self.geometry.validate(f"{prefix}.geometry")
        self.dynamics.validate(f"{prefix}.dynamics")
        for name in ("servo_angle_min_rad", "servo_angle_max_rad"):
            _check_finite(f"{prefix}.{name}", getattr(self, name))
        if self.servo_angle_min_rad >= self.servo_angle_max_rad:
            raise VehicleParamsError(
                f"{prefix}.servo_angle_min_rad",
                f"must be < servo_angle_max_rad ({self.servo_angle_max_rad}), "
                f"got {self.servo_angle_min_rad}",
            )
        _check_positive(f"{prefix}.servo_rate_max_radps", self.servo_rate_max_radps)


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Parameters of a (morphing) "+" quadrotor, SI units, world z-up.

    Parameters
    ----------
    name : str
        Preset or file name.
    mass_kg : float
        Total mass.
    arm_length_min_m, arm_length_max_m : float
        Arm-length range (centre to rotor axis).  Equal for a rigid vehicle.
    inertia_base_kgm2 : tuple of 3 floats
        Diagonal inertia at zero arm length (body x, y, z).
    inertia_arm_kg : tuple of 3 floats
        Coefficients of ``l**2`` in the diagonal inertia.
    thrust_coeff_n_per_radps2 : float
        ``k_T``: rotor thrust ``f = k_T w**2``, N/(rad/s)^2.
    moment_coeff_nm_per_radps2 : float
        ``k_M``: rotor drag moment ``k_M w**2``, N m/(rad/s)^2 (eq. 2).
    rotor_speed_min_radps, rotor_speed_max_radps : float
        Rotor speed range.
    motor_time_constant_s : float
        First-order motor lag (0 means instantaneous).
    rotor_inertia_kgm2 : float
        Rotor + propeller inertia about its spin axis (gyroscopic term).
    drag_coeff_per_s : float
        Optional isotropic linear drag: acceleration ``-drag_coeff_per_s * v``.
    max_body_rate_radps : tuple of 3 floats or None
        Body-rate limits used by the planner (|w_x|, |w_y|, |w_z|), None for none.
    arm : ArmMechanism or None
        The arm mechanism; None for a rigid vehicle.
    assumptions : tuple of str
        Human-readable statements of every assumed value.
    """

    name: str
    mass_kg: float
    arm_length_min_m: float
    arm_length_max_m: float
    inertia_base_kgm2: tuple[float, float, float]
    inertia_arm_kg: tuple[float, float, float]
    thrust_coeff_n_per_radps2: float
    moment_coeff_nm_per_radps2: float
    rotor_speed_min_radps: float
    rotor_speed_max_radps: float
    motor_time_constant_s: float = 0.02
    rotor_inertia_kgm2: float = 0.0
    drag_coeff_per_s: float = 0.0
    max_body_rate_radps: tuple[float, float, float] | None = None
    arm: ArmMechanism | None = None
    assumptions: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia_base_kgm2", tuple(float(x) for x in self.inertia_base_kgm2))
        object.__setattr__(self, "inertia_arm_kg", tuple(float(x) for x in self.inertia_arm_kg))
        if self.max_body_rate_radps is not None:
            object.__setattr__(
                self, "max_body_rate_radps", tuple(float(x) for x in self.max_body_rate_radps)
            )
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Check every field; raise :class:`VehicleParamsError` naming the first bad one."""
        _check_positive("mass_kg", self.mass_kg)
        _check_positive("arm_length_min_m", self.arm_length_min_m)
        _check_positive("arm_length_max_m", self.arm_length_max_m)
        if self.arm_length_min_m > self.arm_length_max_m:
            raise VehicleParamsError(
                "arm_length_min_m",
                f"must be <= arm_length_max_m ({self.arm_length_max_m}), got {self.arm_length_min_m}",
            )
        for name in ("inertia_base_kgm2", "inertia_arm_kg"):
            vals = getattr(self, name)
            if len(vals) != 3:
                raise VehicleParamsError(name, f"must have 3 entries, got {len(vals)}")
            for k, v in enumerate(vals):
                _check_positive(f"{name}[{k}]", v, allow_zero=(name == "inertia_arm_kg"))
        _check_positive("thrust_coeff_n_per_radps2", self.thrust_coeff_n_per_radps2)
        _check_positive("moment_coeff_nm_per_radps2", self.moment_coeff_nm_per_radps2)
        _check_positive("rotor_speed_min_radps", self.rotor_speed_min_radps, allow_zero=True)
        _check_positive("rotor_speed_max_radps", self.rotor_speed_max_radps)
        if self.rotor_speed_min_radps >= self.rotor_speed_max_radps:
            raise VehicleParamsError(
                "rotor_speed_min_radps",
                f"must be < rotor_speed_max_radps ({self.rotor_speed_max_radps}), "
                f"got {self.rotor_speed_min_radps}",
            )
        hover = self.hover_rotor_speed_radps
        if not (self.rotor_speed_min_radps <= hover <= self.rotor_speed_max_radps):
            raise VehicleParamsError(
                "rotor_speed_max_radps" if hover > self.rotor_speed_max_radps else "rotor_speed_min_radps",
                f"rotor range [{self.rotor_speed_min_radps:.1f}, {self.rotor_speed_max_radps:.1f}] rad/s "
                f"cannot hover: hover needs {hover:.1f} rad/s",
            )
        _check_positive("motor_time_constant_s", self.motor_time_constant_s, allow_zero=True)
        _check_positive("rotor_inertia_kgm2", self.rotor_inertia_kgm2, allow_zero=True)
        _check_positive("drag_coeff_per_s", self.drag_coeff_per_s, allow_zero=True)
        if self.max_body_rate_radps is not None:
            if len(self.max_body_rate_radps) != 3:
                raise VehicleParamsError("max_body_rate_radps", "must have 3 entries")
            for k, v in enumerate(self.max_body_rate_radps):
                _check_positive(f"max_body_rate_radps[{k}]", v)
        if self.arm is not None:
            self.arm.validate("arm")
            if self.is_rigid:
                raise VehicleParamsError(
                    "arm", "a rigid vehicle (arm_length_min_m == arm_length_max_m) has no arm mechanism"
                )
        elif not self.is_rigid:
            raise VehicleParamsError(
                "arm", "a morphing vehicle (arm_length_min_m < arm_length_max_m) needs an arm mechanism"
            )

    # ------------------------------------------------------------------ derived
    @property
    def is_rigid(self) -> bool:
        """True when the arm length is fixed."""
        return self.arm_length_min_m == self.arm_length_max_m

    @property
    def weight_n(self) -> float:
        """Weight ``m g`` in N."""
        return self.mass_kg * GRAVITY_MPS2

    @property
    def rotor_thrust_min_n(self) -> float:
        """Per-rotor thrust at the minimum rotor speed, N."""
        return self.thrust_coeff_n_per_radps2 * self.rotor_speed_min_radps**2

    @property
    def rotor_thrust_max_n(self) -> float:
        """Per-rotor thrust at the maximum rotor speed, N."""
        return self.thrust_coeff_n_per_radps2 * self.rotor_speed_max_radps**2

    @property
    def hover_rotor_speed_radps(self) -> float:
        """Rotor speed at which four rotors carry the weight, rad/s."""
        return math.sqrt(self.weight_n / (NUM_ROTORS * self.thrust_coeff_n_per_radps2))

    @property
    def thrust_to_weight(self) -> float:
        """Maximum total thrust over weight."""
        return NUM_ROTORS * self.rotor_thrust_max_n / self.weight_n

    @property
    def moment_to_thrust_m(self) -> float:
        """``kappa = k_M / k_T`` in m: yaw moment per newton of rotor thrust."""
        return self.moment_coeff_nm_per_radps2 / self.thrust_coeff_n_per_radps2

    def inertia_diag_kgm2(self, arm_length_m: np.ndarray | float) -> np.ndarray:
        """Diagonal inertia ``J(l)``.

        Parameters
        ----------
        arm_length_m : float or array, shape (N,)

        Returns
        -------
        ndarray, shape (3,) or (N, 3)
        """
        ell = np.asarray(arm_length_m, dtype=float)
        return np.asarray(self.inertia_base_kgm2) + np.multiply.outer(ell**2, self.inertia_arm_kg)

    def inertia_diag_derivative(self, arm_length_m: np.ndarray | float) -> np.ndarray:
        """``dJ/dl`` (diagonal), kg m, shape (3,) or (N, 3)."""
        ell = np.asarray(arm_length_m, dtype=float)
        return np.multiply.outer(2.0 * ell, self.inertia_arm_kg)
