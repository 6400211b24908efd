"""The tracking reference: a planned trajectory pre-sampled on the inner-loop grid.

Everything the loops need is computed once through the flatness map (vectorised), then read
by index: no polynomial evaluation inside the controller's step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.flatness.map import FlatnessOptions, flat_state
from morphquad.flatness.outputs import FlatOutputs
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_rotmat


def tilt_angles_from_z(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roll and pitch (ZYX, yaw 0) whose body z axis is ``z`` (..., 3): ``phi = -asin(z_y)``,
    ``theta = atan2(z_x, z_z)``."""
    z = np.asarray(z, dtype=float)
    return -np.arcsin(np.clip(z[..., 1], -1.0, 1.0)), np.arctan2(z[..., 0], z[..., 2])


@dataclass(frozen=True)
class TrackingReference:
    """Reference samples at ``time_s = k * dt_s`` (K samples, time-major).

    Attributes
    ----------
    dt_s : float
    time_s : (K,)
    position_m, velocity_mps, acceleration_mps2 : (K, 3)
    attitude_rad : (K, 3)       roll, pitch (yaw-0 ZYX angles of the planned thrust axis), yaw 0
                                (the paper controller's attitude reference)
    quaternion_wxyz : (K, 4)    the planned attitude, body -> world (heading included)
    yaw_rad : (K,)              the planned heading psi of the flatness map
    specific_thrust_mps2 : (K, 3)   the planned thrust vector per unit mass,
                                ``a + g e3 + c_d v - a_ext`` (world frame, along the body z axis)
    drag_coeff_per_s : float    ``c_d`` of the plan's vehicle
    external_acceleration_mps2 : (3,)   ``a_ext`` of the plan's flatness map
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
    quaternion_wxyz: np.ndarray
    yaw_rad: np.ndarray
    specific_thrust_mps2: np.ndarray
    drag_coeff_per_s: float = 0.0
    external_acceleration_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))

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
        ext = np.asarray((flatness or FlatnessOptions()).external_acceleration_mps2, dtype=float)
        thrust_vec = flat.acceleration_mps2 + params.drag_coeff_per_s * flat.velocity_mps - ext
        thrust_vec[:, 2] += GRAVITY_MPS2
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
            st.quaternion_wxyz,
            np.asarray(flat.yaw_rad, dtype=float) * np.ones(n),
            thrust_vec,
            float(params.drag_coeff_per_s),
            ext,
        )

    def thrust_vector(self, idx, sigma: float = 1.0, sigma_dot: float = 0.0) -> np.ndarray:
        """The thrust per unit mass at samples ``idx`` of the plan flown at the rate ``sigma``
        (changing at ``sigma_dot`` per second): ``sigma^2 a + sigma' v + g e3 + c_d sigma v - a_ext``
        (world frame, shape of ``idx`` + (3,))."""
        if sigma == 1.0 and sigma_dot == 0.0:
            return self.specific_thrust_mps2[idx]
        v = self.velocity_mps[idx]
        out = sigma * sigma * self.acceleration_mps2[idx] + (sigma_dot + self.drag_coeff_per_s * sigma) * v
        out = out - self.external_acceleration_mps2
        out[..., 2] += GRAVITY_MPS2
        return out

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
