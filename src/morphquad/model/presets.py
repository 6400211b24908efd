"""Vehicle presets.  This module is the single place where assumed values live (SPEC-NOTES).

* ``morphing``: the paper's morphing quadrotor (mass, arm range and rotor range from the paper,
  the rest assumed as SPEC-NOTES prescribes).
* ``cpc``: the rigid research quadrotor of CPC and TOGT (Foehn et al. 2021).
"""

from __future__ import annotations

import math

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import UnknownNameError
from morphquad.model.arm import ArmDynamics, ArmGeometry
from morphquad.model.params import ArmMechanism, VehicleParams

RPM_TO_RADPS = 2.0 * math.pi / 60.0


def _morphing() -> VehicleParams:
    k_t = 1.7066e-5
    m_r = 0.05
    geometry = ArmGeometry(lx_m=0.045, lf_m=0.060, ld_m=0.050, lp_m=0.105)
    l_at_0 = float(geometry.arm_length_m(0.0))
    l_at_pi = float(geometry.arm_length_m(math.pi))
    dynamics = ArmDynamics.from_second_order(
        natural_frequency_radps=15.0,
        damping_ratio=0.9,
        arm_length_at_min_servo_m=l_at_0,
        arm_length_at_max_servo_m=l_at_pi,
    )
    return VehicleParams(
        name="morphing",
        mass_kg=0.85,
        arm_length_min_m=0.11,
        arm_length_max_m=0.20,
        inertia_base_kgm2=(2.5e-3, 2.5e-3, 4.0e-3),
        inertia_arm_kg=(2 * m_r, 2 * m_r, 4 * m_r),
        thrust_coeff_n_per_radps2=k_t,
        moment_coeff_nm_per_radps2=0.016 * k_t,
        rotor_speed_min_radps=3093.0 * RPM_TO_RADPS,
        rotor_speed_max_radps=4720.0 * RPM_TO_RADPS,
        motor_time_constant_s=0.02,
        rotor_inertia_kgm2=3.0e-5,
        drag_coeff_per_s=0.0,
        max_body_rate_radps=None,
        arm=ArmMechanism(
            geometry=geometry,
            dynamics=dynamics,
            servo_angle_min_rad=0.0,
            servo_angle_max_rad=math.pi,
            servo_rate_max_radps=6.0,
        ),
        assumptions=(
            "paper: mass 0.85 kg, arm 0.11-0.20 m, rotor speed 3093-4720 rpm",
            "assumed: k_T = 1.7066e-5 N/(rad/s)^2 so that 4 rotors at 4720 rpm give 2 m g",
            "assumed: k_M = 0.016 m * k_T",
            "assumed: motor first-order time constant 0.02 s",
            "assumed: J = diag(2.5e-3 + 2 m_r l^2, 2.5e-3 + 2 m_r l^2, 4.0e-3 + 4 m_r l^2) kg m^2, m_r = 0.05 kg",
            "assumed: arm geometry lx = 0.045, lf = 0.060, ld = 0.050, lp = 0.105 m (alpha 0..pi -> l 0.20..0.11 m)",
            "assumed: arm dynamics natural frequency 15 rad/s, damping 0.9, static gain = straight line "
            "through the geometric end points; servo rate limit 6 rad/s",
            "assumed: rotor inertia 3e-5 kg m^2 (gyroscopic term), no aerodynamic drag",
        ),
    )


def _cpc() -> VehicleParams:
    # Only per-rotor thrust matters to CPC/TOGT; k_T is assumed so that the rotor
    # speed range maps to the published thrust range 0 .. 6.879 N.
    k_t = 1.0e-5
    thrust_max = 6.879
    return VehicleParams(
        name="cpc",
        mass_kg=0.85,
        arm_length_min_m=0.15,
        arm_length_max_m=0.15,
        inertia_base_kgm2=(0.001, 0.001, 0.0017),
        inertia_arm_kg=(0.0, 0.0, 0.0),
        thrust_coeff_n_per_radps2=k_t,
        moment_coeff_nm_per_radps2=0.05 * k_t,
        rotor_speed_min_radps=0.0,
        rotor_speed_max_radps=math.sqrt(thrust_max / k_t),
        motor_time_constant_s=0.02,
        rotor_inertia_kgm2=0.0,
        drag_coeff_per_s=0.0,
        max_body_rate_radps=(15.0, 15.0, 3.0),
        arm=None,
        assumptions=(
            "CPC/TOGT quadrotor: 0.85 kg, arm 0.15 m (rigid), J = diag(0.001, 0.001, 0.0017) kg m^2",
            "per-rotor thrust 0-6.879 N (thrust-to-weight %.2f)" % (4 * thrust_max / (0.85 * GRAVITY_MPS2)),
            "body rates |w_x|, |w_y| <= 15 rad/s, |w_z| <= 3 rad/s; yaw torque 0.05 m x rotor thrust",
            "assumed: k_T = 1e-5 N/(rad/s)^2 (only thrust is published), motor time constant 0.02 s",
        ),
    )


_PRESETS = {"morphing": _morphing, "cpc": _cpc}


def preset_names() -> tuple[str, ...]:
    """Names of the built-in vehicle presets."""
    return tuple(_PRESETS)


def get_preset(name: str) -> VehicleParams:
    """Return a built-in preset by name (``morphing`` or ``cpc``).

    Raises
    ------
    UnknownNameError
        With the list of known names (also a ``KeyError``).
    """
    try:
        make = _PRESETS[name]
    except KeyError:
        raise UnknownNameError(f"unknown vehicle preset {name!r}; known: {', '.join(_PRESETS)}") from None
    return make()
