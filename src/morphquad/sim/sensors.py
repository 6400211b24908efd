"""Sensors of the simulated vehicle: an IMU, a delayed pose sensor, an arm encoder and the
rotor-speed telemetry of the ESCs, all seeded by an ``np.random.Generator``.

What each measures (world frame z up, body frame as in :mod:`morphquad`):

* **IMU**, every simulator step: gyro ``w_m = w + b_g + n_g`` (the mean body rate over the step)
  and accelerometer ``f_m = R^T (a + g e3) + b_a + n_a`` (the specific force, ``a`` the mean
  acceleration over the step).  ``n`` is white with the given standard deviation per sample;
  each bias starts at a draw of ``*_bias_init`` and walks with ``*_bias_walk`` per sqrt(s).
* **pose sensor** (motion capture, or a VIO / GNSS-INS output): position and attitude sampled at
  ``rate_hz``, white noise (``attitude_noise_deg`` is a rotation vector, per axis), delivered
  ``latency_s`` after it was taken (with its time stamp).
* **arm encoder**: the arm length every step, white noise.
* **rotor telemetry** (bidirectional DShot / ESC RPM): the four rotor speeds every step, white noise.

The presets (:func:`sensor_preset`) are ``ideal`` (the controller reads the true state: today's
perfect world), ``mocap`` (a lab with motion capture) and ``onboard`` (a visual-inertial estimate
on board).  Every value is a parameter with its unit; :data:`SENSOR_PRESETS` documents them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from morphquad.errors import OptionsError, UnknownNameError


@dataclass(frozen=True, kw_only=True)
class ImuSpec:
    """IMU noise model (per sample at the simulator rate, default 1 kHz).

    Parameters
    ----------
    gyro_noise_radps : float          white-noise standard deviation per sample, rad/s
    gyro_bias_init_radps : float      standard deviation of the initial gyro bias, rad/s
    gyro_bias_walk_radps_per_sqrt_s : float   bias random walk, rad/s per sqrt(s)
    accel_noise_mps2 : float          white-noise standard deviation per sample, m/s^2
    accel_bias_init_mps2 : float      standard deviation of the initial accelerometer bias, m/s^2
    accel_bias_walk_mps2_per_sqrt_s : float   bias random walk, m/s^2 per sqrt(s)
    """

    gyro_noise_radps: float = 0.0
    gyro_bias_init_radps: float = 0.0
    gyro_bias_walk_radps_per_sqrt_s: float = 0.0
    accel_noise_mps2: float = 0.0
    accel_bias_init_mps2: float = 0.0
    accel_bias_walk_mps2_per_sqrt_s: float = 0.0


@dataclass(frozen=True, kw_only=True)
class PoseSensorSpec:
    """Position and attitude measurements.

    Parameters
    ----------
    rate_hz : float               sample rate (default 200 Hz)
    position_noise_m : float      white noise per axis, m
    attitude_noise_deg : float    white rotation-vector noise per axis, deg
    latency_s : float             delay from sampling to delivery, s
    """

    rate_hz: float = 200.0
    position_noise_m: float = 0.0
    attitude_noise_deg: float = 0.0
    latency_s: float = 0.0


@dataclass(frozen=True, kw_only=True)
class SensorSuite:
    """All sensors of a flight.

    Parameters
    ----------
    name : str
    ideal : bool
        The controller reads the true state (no estimator, no noise): the perfect world.
    imu : ImuSpec
    pose : PoseSensorSpec
    arm_length_noise_m : float        arm-encoder white noise, m
    rotor_speed_noise_radps : float   rotor-telemetry white noise, rad/s
    """

    name: str = "custom"
    ideal: bool = False
    imu: ImuSpec = field(default_factory=ImuSpec)
    pose: PoseSensorSpec = field(default_factory=PoseSensorSpec)
    arm_length_noise_m: float = 0.0
    rotor_speed_noise_radps: float = 0.0

    def __post_init__(self) -> None:
        for owner, prefix in ((self.imu, "imu."), (self.pose, "pose."), (self, "")):
            for f in owner.__dataclass_fields__:
                v = getattr(owner, f)
                if isinstance(v, float) and not (math.isfinite(v) and v >= 0):
                    raise OptionsError(f"sensors.{prefix}{f} must be finite and >= 0, got {v!r}")
        if not 0 < self.pose.rate_hz <= 1000:
            raise OptionsError(f"sensors.pose.rate_hz must be in (0, 1000] Hz, got {self.pose.rate_hz!r}")
        if self.pose.latency_s > 0.2:
            raise OptionsError(f"sensors.pose.latency_s must be <= 0.2 s, got {self.pose.latency_s!r}")


SENSOR_PRESETS: dict[str, SensorSuite] = {
    "ideal": SensorSuite(name="ideal", ideal=True),
    "mocap": SensorSuite(
        name="mocap",
        imu=ImuSpec(
            gyro_noise_radps=0.005,
            gyro_bias_init_radps=0.002,
            gyro_bias_walk_radps_per_sqrt_s=1e-4,
            accel_noise_mps2=0.05,
            accel_bias_init_mps2=0.02,
            accel_bias_walk_mps2_per_sqrt_s=1e-3,
        ),
        pose=PoseSensorSpec(rate_hz=200.0, position_noise_m=0.001, attitude_noise_deg=0.1, latency_s=0.005),
        arm_length_noise_m=1e-4,
        rotor_speed_noise_radps=1.0,
    ),
    "onboard": SensorSuite(
        name="onboard",
        imu=ImuSpec(
            gyro_noise_radps=0.02,
            gyro_bias_init_radps=0.01,
            gyro_bias_walk_radps_per_sqrt_s=5e-4,
            accel_noise_mps2=0.1,
            accel_bias_init_mps2=0.1,
            accel_bias_walk_mps2_per_sqrt_s=5e-3,
        ),
        pose=PoseSensorSpec(rate_hz=100.0, position_noise_m=0.01, attitude_noise_deg=0.5, latency_s=0.020),
        arm_length_noise_m=3e-4,
        rotor_speed_noise_radps=3.0,
    ),
}
"""The sensor presets (values with units in :class:`ImuSpec`, :class:`PoseSensorSpec`, :class:`SensorSuite`):

========== ========================== =================================================================
preset     pose sensor                IMU (per sample at 1 kHz), encoder, rotor telemetry
========== ========================== =================================================================
ideal      the true state             --
mocap      200 Hz, 1 mm, 0.1 deg,     gyro 0.005 rad/s (bias 0.002, walk 1e-4 /sqrt s), accel 0.05 m/s^2
           5 ms latency               (bias 0.02, walk 1e-3); arm 0.1 mm; rotors 1 rad/s
onboard    100 Hz, 1 cm, 0.5 deg,     gyro 0.02 rad/s (bias 0.01, walk 5e-4), accel 0.1 m/s^2 (bias 0.1,
           20 ms latency              walk 5e-3); arm 0.3 mm; rotors 3 rad/s
========== ========================== =================================================================
"""

SENSOR_NAMES = tuple(SENSOR_PRESETS)


def sensor_preset(name: str) -> SensorSuite:
    """A sensor preset by name (``ideal``, ``mocap``, ``onboard``).

    Raises
    ------
    UnknownNameError
    """
    try:
        return SENSOR_PRESETS[name]
    except KeyError:
        raise UnknownNameError(f"unknown sensor preset {name!r}; known: {', '.join(SENSOR_PRESETS)}") from None


@dataclass(frozen=True)
class PoseMeasurement:
    """One pose measurement.

    Attributes
    ----------
    stamp_s : float               when it was taken (simulation time), s
    position_m : ndarray (3,)     world frame
    quaternion_wxyz : ndarray (4,)   body -> world
    """

    stamp_s: float
    position_m: np.ndarray
    quaternion_wxyz: np.ndarray


def _rotvec_quat(v: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) of rotation vectors (N, 3)."""
    ang = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * ang
    s = np.where(ang > 1e-12, np.sin(half) / np.maximum(ang, 1e-300), 0.5)
    return np.concatenate([np.cos(half), s * v], axis=-1)


class SensorStream:
    """The measurements of one flight, drawn up front (vectorised) from one generator.

    The simulator calls :meth:`record` with the true state at every step and :meth:`frame` to
    get what the sensors deliver at that step.

    Parameters
    ----------
    suite : SensorSuite
    steps : int          simulator steps of the flight
    dt_s : float         simulator step
    rng : numpy.random.Generator
    """

    def __init__(self, suite: SensorSuite, steps: int, dt_s: float, rng: np.random.Generator):
        self.suite = suite
        self.dt = float(dt_s)
        n = steps + 1
        imu = suite.imu
        self.gyro_bias = rng.normal(0.0, imu.gyro_bias_init_radps, 3) + np.cumsum(
            rng.normal(0.0, imu.gyro_bias_walk_radps_per_sqrt_s * math.sqrt(dt_s), (n, 3)), axis=0
        )
        self.accel_bias = rng.normal(0.0, imu.accel_bias_init_mps2, 3) + np.cumsum(
            rng.normal(0.0, imu.accel_bias_walk_mps2_per_sqrt_s * math.sqrt(dt_s), (n, 3)), axis=0
        )
        self.gyro_noise = rng.normal(0.0, imu.gyro_noise_radps, (n, 3))
        self.accel_noise = rng.normal(0.0, imu.accel_noise_mps2, (n, 3))
        self.arm_noise = rng.normal(0.0, suite.arm_length_noise_m, n)
        self.rotor_noise = rng.normal(0.0, suite.rotor_speed_noise_radps, (n, 4))
        pose = suite.pose
        self.pose_every = max(1, int(round(1.0 / (pose.rate_hz * dt_s))))
        self.latency_steps = int(round(pose.latency_s / dt_s))
        m = n // self.pose_every + 2
        self.pos_noise = rng.normal(0.0, pose.position_noise_m, (m, 3))
        self.att_noise = _rotvec_quat(rng.normal(0.0, math.radians(pose.attitude_noise_deg), (m, 3)))
        self._pending: list[tuple[int, PoseMeasurement]] = []

    def pose_due(self, k: int) -> bool:
        """True when a pose sample is taken at step ``k``."""
        return k % self.pose_every == 0

    def take_pose(self, k: int, position_m: np.ndarray, quaternion_wxyz: np.ndarray) -> None:
        """Sample the pose at step ``k`` (true values); it is delivered ``latency`` steps later."""
        j = k // self.pose_every
        q = quaternion_wxyz
        e = self.att_noise[j]
        # q_meas = q * exp(noise): the noise is a small body-frame rotation
        qm = np.array(
            [
                q[0] * e[0] - q[1] * e[1] - q[2] * e[2] - q[3] * e[3],
                q[0] * e[1] + q[1] * e[0] + q[2] * e[3] - q[3] * e[2],
                q[0] * e[2] - q[1] * e[3] + q[2] * e[0] + q[3] * e[1],
                q[0] * e[3] + q[1] * e[2] - q[2] * e[1] + q[3] * e[0],
            ]
        )
        self._pending.append((k + self.latency_steps, PoseMeasurement(k * self.dt, position_m + self.pos_noise[j], qm)))

    def delivered(self, k: int) -> list[PoseMeasurement]:
        """Pose measurements delivered at step ``k`` (oldest first)."""
        if not self._pending or self._pending[0][0] > k:
            return []
        out = []
        while self._pending and self._pending[0][0] <= k:
            out.append(self._pending.pop(0)[1])
        return out


def with_overrides(suite: SensorSuite, **changes: float) -> SensorSuite:
    """A copy of ``suite`` with top-level fields replaced (e.g. ``rotor_speed_noise_radps``)."""
    kw: dict[str, Any] = dict(changes)
    return replace(suite, **kw)
