"""Flat outputs of the morphing quadrotor: position, yaw and arm length with their derivatives.

All arrays are time-major: ``(N, 3)`` for vectors, ``(N,)`` for scalars, N samples.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class FlatOutputs:
    """Samples of the flat outputs ``xi = (p, psi, l)`` and the derivatives the map needs.

    Attributes
    ----------
    time_s : (N,)
    position_m, velocity_mps, acceleration_mps2, jerk_mps3, snap_mps4 : (N, 3)
        World frame, z up.
    yaw_rad, yaw_rate_radps, yaw_acc_radps2 : (N,)
        Heading of the Hopf attitude parametrisation (see :mod:`morphquad.flatness.map`).
    arm_length_m, arm_rate_mps, arm_acc_mps2, arm_jerk_mps3 : (N,)
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    jerk_mps3: np.ndarray
    snap_mps4: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    yaw_acc_radps2: np.ndarray
    arm_length_m: np.ndarray
    arm_rate_mps: np.ndarray
    arm_acc_mps2: np.ndarray
    arm_jerk_mps3: np.ndarray

    def __post_init__(self) -> None:
        t = np.atleast_1d(np.asarray(self.time_s, dtype=float))
        n = t.size
        object.__setattr__(self, "time_s", t)
        for f in fields(self)[1:]:
            arr = np.asarray(getattr(self, f.name), dtype=float)
            want = (n, 3) if f.name in _VECTOR_FIELDS else (n,)
            arr = np.broadcast_to(arr, want).copy() if arr.shape != want else arr
            object.__setattr__(self, f.name, arr)

    @property
    def num_samples(self) -> int:
        """N."""
        return int(self.time_s.size)

    @classmethod
    def from_position(
        cls,
        time_s,
        position_m,
        velocity_mps,
        acceleration_mps2,
        jerk_mps3,
        snap_mps4,
        arm_length_m,
        arm_rate_mps=0.0,
        arm_acc_mps2=0.0,
        arm_jerk_mps3=0.0,
        yaw_rad=0.0,
        yaw_rate_radps=0.0,
        yaw_acc_radps2=0.0,
    ) -> FlatOutputs:
        """Keyword-friendly constructor; scalars broadcast over samples."""
        return cls(
            time_s,
            position_m,
            velocity_mps,
            acceleration_mps2,
            jerk_mps3,
            snap_mps4,
            yaw_rad,
            yaw_rate_radps,
            yaw_acc_radps2,
            arm_length_m,
            arm_rate_mps,
            arm_acc_mps2,
            arm_jerk_mps3,
        )

    def at(self, index: int) -> FlatOutputs:
        """A one-sample view."""
        return FlatOutputs(*(getattr(self, f.name)[index : index + 1] for f in fields(self)))


_VECTOR_FIELDS = {"position_m", "velocity_mps", "acceleration_mps2", "jerk_mps3", "snap_mps4"}


@dataclass(frozen=True)
class FlatOutputsGrad:
    """Gradient of a scalar w.r.t. the flat-output samples (same shapes as :class:`FlatOutputs`).

    The position itself never enters the map, so it has no field here.
    """

    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    jerk_mps3: np.ndarray
    snap_mps4: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_radps: np.ndarray
    yaw_acc_radps2: np.ndarray
    arm_length_m: np.ndarray
    arm_rate_mps: np.ndarray
    arm_acc_mps2: np.ndarray
    arm_jerk_mps3: np.ndarray
