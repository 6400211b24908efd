"""The tracking reference: a planned trajectory pre-sampled on the inner-loop grid.

Everything the loops need is computed once through the flatness map (vectorised), then read
by index: no polynomial evaluation inside the controller's step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.flatness.map import FlatnessOptions, flat_state
from morphquad.flatness.outputs import FlatOutputs
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat


def tilt_angles_from_z(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (ZYX, yaw 0) whose body z axis is ``z`` (..., 3): ``phi = -asin(z_y)``,
    ``theta = atan2(z_x, z_z)``."""
    z = np.asarray(z, dtype=float)
    return -np.arcsin(np.clip(z[..., 1], -1.0, 1.0)), np.arctan2(z[..., 0], z[..., 2])


def tilt_angles_at_yaw(roll: np.ndarray, pitch: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (ZYX) that, at heading ``yaw`` (rad), give the body z axis that ``roll``,
    ``pitch`` (...,) give at heading 0: the axis ``z = (sin t cos f, -sin f, cos t cos f)`` is
    rotated by ``-yaw`` about world z and decomposed again (:func:`tilt_angles_from_z`).  A
    controller that holds the yaw-0 angles while its vehicle has turned by ``yaw`` tilts its
    thrust the wrong way by that angle (at 35 deg of tilt in level flight, 14 deg of yaw error
    is 2 g tan(35 deg) sin(7 deg) = 1.7 m/s^2 sideways)."""
    roll = np.asarray(roll, dtype=float)
    pitch = np.asarray(pitch, dtype=float)
    cf = np.cos(roll)
    zx, zy, zz = np.sin(pitch) * cf, -np.sin(roll), np.cos(pitch) * cf
    c, s = np.cos(yaw), np.sin(yaw)
    return tilt_angles_from_z(np.stack([c * zx + s * zy, -s * zx + c * zy, zz], axis=-1))


@dataclass(frozen=True)
class TrackingReference:
    """Reference samples at ``time_s = k * dt_s`` (K samples, time-major).

    Attributes
    ----------
    dt_s : float
    time_s : (K,)
    position_m, velocity_mps, acceleration_mps2 : (K, 3)
    attitude_rad : (K, 3)       roll, pitch (yaw-0 ZYX angles of the planned thrust axis), yaw 0
    body_rate_radps : (K, 3)
    torque_nm : (K, 3)          flatness torque
    thrust_n : (K,)
    arm_length_m, arm_rate_mps : (K,)
    servo_angle_rad : (K,)      eq. (4) solved for alpha (zeros for a rigid vehicle)
    """

    dt_s: float
    time_s: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    attitude_rad: np.ndarray
    body_rate_radps: np.ndarray
    torque_nm: np.ndarray
    thrust_n: np.ndarray
    arm_length_m: np.ndarray
    arm_rate_mps: np.ndarray
    servo_angle_rad: np.ndarray

    @classmethod
    def from_trajectory(
        cls,
        params: VehicleParams,
        trajectory,
        dt_s: float,
        tail_s: float = 1.0,
        flatness: FlatnessOptions | None = None,
    ) -> TrackingReference:
        """Sample ``trajectory.sample(t)`` every ``dt_s`` up to its end plus ``tail_s`` (held);
        ``flatness`` is the map the plan was made with (its external acceleration)."""
        n = int(np.ceil((trajectory.duration_s + tail_s) / dt_s)) + 1
        t = np.arange(n) * dt_s
        flat: FlatOutputs = trajectory.sample(np.minimum(t, trajectory.duration_s))
        past = t > trajectory.duration_s
        if past.any():  # hold the final point at rest
            for arr in (flat.velocity_mps, flat.acceleration_mps2, flat.jerk_mps3, flat.snap_mps4):
                arr[past] = 0.0
            for arr in (flat.arm_rate_mps, flat.arm_acc_mps2, flat.arm_jerk_mps3):
                arr[past] = 0.0
        st = flat_state(params, flat, flatness)
        z = quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]
        roll, pitch = tilt_angles_from_z(z)
        att = np.stack([roll, pitch, np.zeros(n)], axis=1)
        servo = st.servo_angle_rad if st.servo_angle_rad is not None else np.zeros(n)
        return cls(
            dt_s,
            t,
            flat.position_m,
            flat.velocity_mps,
            flat.acceleration_mps2,
            att,
            st.body_rate_radps,
            st.torque_nm,
            st.thrust_n,
            flat.arm_length_m,
            flat.arm_rate_mps,
            servo,
        )

    def index(self, time_s: float) -> int:
        """Sample index at (or just before) ``time_s``, clamped."""
        return min(max(int(round(time_s / self.dt_s)), 0), self.time_s.size - 1)

    def window(self, array: np.ndarray, start: int, count: int, stride: int) -> np.ndarray:
        """``array[start + stride, start + 2 stride, ...]`` (count rows), clamped at the end."""
        last = start + stride * count
        if last < self.time_s.size:
            return array[start + stride : last + 1 : stride]
        idx = np.minimum(start + stride * np.arange(1, count + 1), self.time_s.size - 1)
        return array[idx]
