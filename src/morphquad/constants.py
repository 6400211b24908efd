"""Physical constants shared by the whole package (the single source of gravity)."""

GRAVITY_MPS2: float = 9.81
"""Gravitational acceleration in m/s^2, acting along world -z (SPEC-NOTES)."""

NUM_ROTORS: int = 4
"""Rotor count of the "+" quadrotor of paper eq. (2)."""
