"""Frozen vehicle parameter types (SI units) and their validation.

The inertia model is ``J(l) = diag(inertia_base_kgm2 + inertia_arm_kg * l**2)``: the
``morphing`` preset of SPEC-NOTES uses ``Jxx = Jyy = Jb_xy + 2 m_r l^2`` and
``Jzz = Jb_z + 4 m_r l^2``, i.e. ``inertia_arm_kg = (2 m_r, 2 m_r, 4 m_r)``.  A rigid
vehicle has ``arm_length_min_m == arm_length_max_m`` and no arm mechanism.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2, NUM_ROTORS
from morphquad.errors import VehicleParamsError
from morphquad.model.arm import ArmDynamics, ArmGeometry
from morphquad.model.schema import normalise, param, validate_declared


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

    geometry: ArmGeometry = param("", "linkage lengths of the arm (Fig. 1c)")
    dynamics: ArmDynamics = param("", "arm-length dynamics of eq. (4)")
    # physical bounds, generous: one turn either way; a hobby servo slews at 5-10 rad/s
    servo_angle_min_rad: float = param("rad", "smallest servo angle", default=0.0, ge=-2 * math.pi, le=2 * math.pi)
    servo_angle_max_rad: float = param("rad", "largest servo angle", default=math.pi, ge=-2 * math.pi, le=2 * math.pi)
    servo_rate_max_radps: float = param("rad/s", "servo slew-rate limit (at most 1000)", default=6.0, gt=0, le=1e3)

    def __post_init__(self) -> None:
        normalise(self)

    def validate(self, prefix: str = "arm") -> None:
        """Raise :class:`VehicleParamsError` naming the first invalid field."""
        validate_declared(self, f"{prefix}.")
        self.geometry.validate(f"{prefix}.geometry")
        self.dynamics.validate(f"{prefix}.dynamics")
        if self.servo_angle_min_rad >= self.servo_angle_max_rad:
            raise VehicleParamsError(
                f"{prefix}.servo_angle_min_rad",
                f"must be < servo_angle_max_rad ({self.servo_angle_max_rad}), got {self.servo_angle_min_rad}",
            )


@dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Parameters of a (morphing) "+" quadrotor, SI units, world z-up.

    Every field is declared once here (unit, description, bounds); the vehicle-file schema,
    ``vehicle show`` and the packed kernel constants are derived from these declarations
    (:mod:`morphquad.model.schema`).  The inertia model is
    ``J(l) = diag(inertia_base_kgm2 + inertia_arm_kg * l**2)``.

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
        Isotropic linear drag: acceleration ``-drag_coeff_per_s * v`` (plant, flatness map,
        planner and controller).
    drag_quadratic_per_m : float
        Isotropic quadratic drag: acceleration ``-drag_quadratic_per_m * |v| v`` (plant and the
        controller's feed-forward; the planner's flatness map uses the linear term only).
    translational_lift_n_per_mps2 : float
        Translational lift of the rotors: extra thrust ``k |v_perp|^2`` along the body z axis,
        ``v_perp`` the airspeed in the rotor plane (plant, flatness map, planner and controller;
        RotorPy's ``k_h`` times four).
    frame_margin_m : float
        Frame radius beyond the arm length (propellers, guards): the footprint that must fit
        through a gate is a disc of radius ``arm length + frame_margin_m`` (default 0: the
        paper's frame of radius l).
    frame_thickness_m : float
        Rotor-plane thickness ``h`` (propellers, motors): in a map the frame is the disc above
        swept ``h/2`` either side of its plane, and every corridor face keeps
        ``(l + m) sqrt(1 - (u . z_b)^2) + (h/2) |u . z_b|`` (default 0: a flat disc; gates
        check the disc only).
    max_body_rate_radps : tuple of 3 floats or None
        Body-rate limits used by the planner (|w_x|, |w_y|, |w_z|), None for none.
    arm : ArmMechanism or None
        The arm mechanism; None for a rigid vehicle.
    assumptions : tuple of str
        Human-readable statements of every assumed value.
    """

    name: str = param("", "preset or file name")
    # upper bounds: far beyond any multirotor, low enough that no derived quantity overflows
    mass_kg: float = param("kg", "total mass", gt=0, le=1e4)
    arm_length_min_m: float = param("m", "shortest arm (centre to rotor axis)", gt=0, le=100)
    arm_length_max_m: float = param("m", "longest arm (equal to the shortest: rigid)", gt=0, le=100)
    # ge 1e-9: a 30 g drone has about 1.4e-5 kg m^2; below 1e-9 the attitude dynamics are degenerate
    inertia_base_kgm2: tuple[float, float, float] = param(
        "kg m^2", "diagonal inertia at zero arm length", ge=1e-9, le=1e6
    )
    inertia_arm_kg: tuple[float, float, float] = param(
        "kg", "coefficients of l^2 in the diagonal inertia", ge=0, le=1e6
    )
    thrust_coeff_n_per_radps2: float = param("N/(rad/s)^2", "rotor thrust coefficient k_T", gt=0, le=1.0)
    moment_coeff_nm_per_radps2: float = param("N m/(rad/s)^2", "rotor drag-moment coefficient k_M", gt=0, le=1.0)
    # le: no motor comes near 1e5 rad/s (~1e6 rpm); beyond it k_T w^2 can overflow
    rotor_speed_min_radps: float = param("rad/s", "smallest rotor speed", ge=0, le=1e5)
    rotor_speed_max_radps: float = param("rad/s", "largest rotor speed", gt=0, le=1e5)
    # physical upper bounds, generous: a multirotor's motor lag is 10-100 ms, its rotor inertia
    # 1e-6..1e-2 kg m^2, its linear drag 0.05-1 1/s, its quadratic drag 0.01-0.5 1/m; translational
    # lift is bounded by the weight in validate()
    motor_time_constant_s: float = param(
        "s", "first-order motor lag (0: instantaneous; at most 0.5)", default=0.02, ge=0, le=0.5
    )
    rotor_inertia_kgm2: float = param(
        "kg m^2", "rotor + propeller inertia (gyroscopic term; at most 1)", default=0.0, ge=0, le=1.0
    )
    drag_coeff_per_s: float = param("1/s", "isotropic linear drag -c v (at most 10)", default=0.0, ge=0, le=10.0)
    drag_quadratic_per_m: float = param(
        "1/m", "isotropic quadratic drag -c |v| v (at most 10)", default=0.0, ge=0, le=10.0
    )
    translational_lift_n_per_mps2: float = param(
        "N/(m/s)^2", "translational lift k |v_perp|^2 along body z (at 1 m/s at most the weight)", default=0.0, ge=0
    )
    frame_margin_m: float = param(
        "m", "frame radius beyond the arm length (propellers, guards; at most 10)", default=0.0, ge=0, le=10
    )
    frame_thickness_m: float = param("m", "rotor-plane thickness of the frame (maps)", default=0.0, ge=0, le=1)
    max_body_rate_radps: tuple[float, float, float] | None = param(
        "rad/s", "body-rate limits for the planner (none: unlimited; at most 1000)", default=None, gt=0, le=1e3
    )
    arm: ArmMechanism | None = param("", "arm mechanism (none: rigid)", default=None)
    assumptions: tuple[str, ...] = param("", "statements of every assumed value", default=(), compare=False)

    def __post_init__(self) -> None:
        normalise(self)
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Check every field; raise :class:`VehicleParamsError` naming the first bad one."""
        validate_declared(self)
        if self.arm_length_min_m > self.arm_length_max_m:
            raise VehicleParamsError(
                "arm_length_min_m",
                f"must be <= arm_length_max_m ({self.arm_length_max_m}), got {self.arm_length_min_m}",
            )
        if self.rotor_speed_min_radps >= self.rotor_speed_max_radps:
            raise VehicleParamsError(
                "rotor_speed_min_radps",
                f"must be < rotor_speed_max_radps ({self.rotor_speed_max_radps}), got {self.rotor_speed_min_radps}",
            )
        hover = self.hover_rotor_speed_radps
        if not (self.rotor_speed_min_radps <= hover <= self.rotor_speed_max_radps):
            low = hover < self.rotor_speed_min_radps
            thrust = NUM_ROTORS * (self.rotor_thrust_min_n if low else self.rotor_thrust_max_n)
            raise VehicleParamsError(
                "rotor_speed_min_radps" if low else "rotor_speed_max_radps",
                f"the vehicle cannot hover: the four rotors give {thrust:.4g} N at their "
                f"{'lowest' if low else 'highest'} speed, {'more' if low else 'less'} than the weight "
                f"{self.weight_n:.4g} N (hover needs {hover:.4g} rad/s, the range is "
                f"[{self.rotor_speed_min_radps:.4g}, {self.rotor_speed_max_radps:.4g}] rad/s); check mass_kg, "
                "thrust_coeff_n_per_radps2 and the rotor speeds",
            )
        lift_max = self.weight_n  # N/(m/s)^2: the lift at 1 m/s may not exceed the weight
        if self.translational_lift_n_per_mps2 > lift_max:
            raise VehicleParamsError(
                "translational_lift_n_per_mps2",
                f"must be at most {lift_max:.4g} N/(m/s)^2 (the weight over 1 (m/s)^2: at 1 m/s the lift would "
                f"exceed the weight; RotorPy's 0.5 kg Hummingbird has 0.0136), "
                f"got {self.translational_lift_n_per_mps2:.4g}",
            )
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
    def servo_range_rad(self) -> tuple[float, float]:
        """The servo angles the plant's servo can hold, rad: its own range narrowed to the angles
        whose static arm length (eq. 4 at rest, ``-(c alpha + d) / b``) lies in
        ``[arm_length_min_m, arm_length_max_m]``, so a servo saturated there cannot drive the arm
        past its range.  A side is narrowed only where the static line passes the arm range by
        more than 1e-9 m.  ``(0, 0)`` for a rigid vehicle."""
        if self.arm is None:
            return (0.0, 0.0)
        arm = self.arm
        lo, hi = arm.servo_angle_min_rad, arm.servo_angle_max_rad
        dyn = arm.dynamics
        at = sorted(float(dyn.servo_angle_for(ell, 0.0, 0.0)) for ell in (self.arm_length_min_m, self.arm_length_max_m))
        tol = 1e-9 * abs(dyn.b_per_s2 / dyn.c_m_per_rad_s2)  # 1e-9 m of static arm length, in rad
        if at[0] > lo + tol:
            lo = min(at[0], hi)
        if at[1] < hi - tol:
            hi = max(at[1], lo)
        return (lo, hi)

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

    def hover_rotor_thrust_n(
        self,
        push_mps2: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
        acceleration_mps2: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
    ) -> float:
        """Per-rotor thrust (N) that gives the acceleration ``acceleration_mps2`` (world, z up)
        while the environment adds the acceleration ``push_mps2`` (an updraft, a calibrated
        bias): ``m |a + g e3 - push| / 4``.  With both zero: the weight over four."""
        specific = np.asarray(acceleration_mps2, dtype=float) + [0.0, 0.0, GRAVITY_MPS2] - np.asarray(push_mps2)
        return self.mass_kg * float(np.linalg.norm(specific)) / NUM_ROTORS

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
