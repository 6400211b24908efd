"""The vehicle constants the compiled kernels read, packed once into a float array.

One layout shared by every kernel (the plant's dynamics, the flatness map and its VJP): the
index names below are module constants, which numba folds into the compiled code.  The values
come from the declared fields of :class:`~morphquad.model.params.VehicleParams`.

=============  =====================================  ==============
index          value                                  unit
=============  =====================================  ==============
C_MASS         mass                                   kg
C_G            gravity (``GRAVITY_MPS2``)             m/s^2
C_CD           linear drag                            1/s
C_JB .. +2     inertia at zero arm (x, y, z)          kg m^2
C_JA .. +2     inertia coefficients of l^2            kg
C_KAPPA        k_M / k_T                              m
C_HAS_ARM      1 with an arm mechanism, else 0
C_ARM .. +3    eq. (4) a, b, c, d                     1/s, 1/s^2, m/(rad s^2), m/s^2
C_KT           thrust coefficient k_T                 N/(rad/s)^2
C_KM           moment coefficient k_M                 N m/(rad/s)^2
C_TAU_M        motor time constant                    s
C_JR           rotor inertia                          kg m^2
C_CD2          quadratic drag                         1/m
C_EXT .. +2    steady external acceleration (world)   m/s^2
C_LIFT         translational lift coefficient         N/(m/s)^2
=============  =====================================  ==============

The external acceleration is not a vehicle parameter but the environment the model assumes (a
known steady wind or updraft, or a calibrated bias): the flatness map then plans the thrust for
``a + g e3 + c_d v - a_ext``.  It is zero unless a caller passes one.
"""

from __future__ import annotations

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.model.params import VehicleParams

C_MASS, C_G, C_CD, C_JB, C_JA, C_KAPPA, C_HAS_ARM, C_ARM = 0, 1, 2, 3, 6, 9, 10, 11
C_KT, C_KM, C_TAU_M, C_JR, C_CD2, C_EXT, C_LIFT = 15, 16, 17, 18, 19, 20, 23
NUM_CONSTS = 24


def pack_vehicle(params: VehicleParams, external_acceleration_mps2=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The packed constants of ``params`` (layout in the module docstring), shape (NUM_CONSTS,)."""
    c = np.zeros(NUM_CONSTS)
    c[C_MASS], c[C_G], c[C_CD] = params.mass_kg, GRAVITY_MPS2, params.drag_coeff_per_s
    c[C_JB : C_JB + 3] = params.inertia_base_kgm2
    c[C_JA : C_JA + 3] = params.inertia_arm_kg
    c[C_KAPPA] = params.moment_to_thrust_m
    if params.arm is not None:
        d = params.arm.dynamics
        c[C_HAS_ARM] = 1.0
        c[C_ARM : C_ARM + 4] = (d.a_per_s, d.b_per_s2, d.c_m_per_rad_s2, d.d_m_per_s2)
    c[C_KT], c[C_KM] = params.thrust_coeff_n_per_radps2, params.moment_coeff_nm_per_radps2
    c[C_TAU_M], c[C_JR], c[C_CD2] = params.motor_time_constant_s, params.rotor_inertia_kgm2, params.drag_quadratic_per_m
    c[C_EXT : C_EXT + 3] = external_acceleration_mps2
    c[C_LIFT] = params.translational_lift_n_per_mps2
    return c
