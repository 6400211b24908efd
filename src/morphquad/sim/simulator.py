"""Fixed-step simulator of the nonlinear morphing-quadrotor plant (RK4, default 1 kHz).

Each step: the sensors deliver a :class:`SensorFrame` (what the vehicle measures, never more);
the autopilot answers with an :class:`ActuatorCommand`; rotor commands are clipped to the rotor
range; the servo moves toward its command within its rate limit and angle range (exactly, per
step), the range narrowed to the angles that hold the arm inside its length range
(:attr:`~morphquad.model.params.VehicleParams.servo_range_rad`, servo saturation; a flight's
:func:`arm_saturation_s` reports how long the arm was held there); the disturbance is drawn;
then one RK4 step of :mod:`morphquad.model.dynamics` integrates the plant with the inputs held.
A flight can be stopped early by a ``stop`` test (divergence).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import OptionsError
from morphquad.model.dynamics import PlantState, imu_truth, rk4_step
from morphquad.model.packing import pack_vehicle
from morphquad.model.params import VehicleParams
from morphquad.sim.disturbance import Disturbance, draw_disturbance
from morphquad.sim.log import SimLog
from morphquad.sim.sensors import PoseMeasurement, SensorStream


@dataclass(frozen=True)
class ActuatorCommand:
    """What a controller sends to the plant.

    Attributes
    ----------
    rotor_speed_radps : ndarray (4,)
        Commanded rotor speeds (clipped to the vehicle's range by the simulator).
    servo_angle_rad : float
        Commanded servo angle (ignored by a rigid vehicle).
    """

    rotor_speed_radps: np.ndarray
    servo_angle_rad: float = 0.0


@dataclass(frozen=True)
class SensorFrame:
    """What the sensors deliver at one simulator step.

    Attributes
    ----------
    time_s : float
    imu : ndarray (6,) or None        gyro (rad/s) and accelerometer (m/s^2) over the last step
                                      (None at the first step)
    poses : list of PoseMeasurement   pose measurements delivered now (taken earlier: latency)
    arm_length_m : float              arm encoder
    servo_angle_rad : float           servo position feedback
    rotor_speed_radps : ndarray (4,)  rotor telemetry
    truth : PlantState or None        the true state, only with ``ideal`` sensors
    """

    time_s: float
    imu: np.ndarray | None
    poses: list[PoseMeasurement]
    arm_length_m: float
    servo_angle_rad: float
    rotor_speed_radps: np.ndarray
    truth: PlantState | None = None


class Autopilot(Protocol):
    """Anything called once per simulator step with the sensor frame."""

    def __call__(self, time_s: float, frame: SensorFrame) -> ActuatorCommand:  # pragma: no cover
        ...


@dataclass(frozen=True, kw_only=True)
class SimOptions:
    """Simulator options.

    Parameters
    ----------
    dt_s : float
        Integration step (default 0.001 s, i.e. 1 kHz).
    """

    dt_s: float = 0.001

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt_s) and 0 < self.dt_s <= 0.05):
            raise OptionsError(f"dt_s must be in (0, 0.05] s, got {self.dt_s}")


class Simulator:
    """Nonlinear simulator of a (morphing) quadrotor.

    Parameters
    ----------
    params : VehicleParams
        The *plant* (may differ from the controller's model: model error).
    options : SimOptions, optional
    """

    def __init__(self, params: VehicleParams, options: SimOptions | None = None):
        self.params = params
        self.options = options or SimOptions()
        self._consts = pack_vehicle(params)

    def _advance(
        self, x: np.ndarray, rotor_cmd: np.ndarray, servo_angle: float, disturbance: np.ndarray, dt: float
    ) -> np.ndarray:
        """One plant step of the packed state (inputs held); plants other than ours override this."""
        return rk4_step(x, rotor_cmd, servo_angle, disturbance, self._consts, dt)

    def run(
        self,
        autopilot: Autopilot,
        duration_s: float,
        initial_state: PlantState,
        disturbance: Disturbance | None = None,
        rng: np.random.Generator | None = None,
        sensors: SensorStream | None = None,
        on_progress=None,
        stop=None,
        finish=None,
    ) -> SimLog:
        """Simulate ``duration_s`` seconds from ``initial_state``.

        Parameters
        ----------
        autopilot : Autopilot
            Called every step with the :class:`SensorFrame`.
        duration_s : float
        initial_state : PlantState
        disturbance : Disturbance, optional
            Additive translational acceleration, drawn once per step.
        rng : numpy.random.Generator, optional
            Source of randomness for the disturbance (default: seed 0).
        sensors : SensorStream, optional
            The flight's sensors; None gives ideal sensors (the frame carries the true state and
            a perfect IMU).
        on_progress : callable(fraction), optional
            Called about 100 times during the run.
        stop : callable(time_s, position_m) -> bool, optional
            Checked every 10 steps; True ends the run there, aborted (the log is truncated).
        finish : callable(time_s) -> bool, optional
            Checked every 10 steps; True ends the run there, complete (a flight whose reference
            ran slower than the clock ends when it is done, before ``duration_s``).

        Returns
        -------
        SimLog
        """
        p = self.params
        dt = self.options.dt_s
        steps = int(round(duration_s / dt))
        if steps < 1:
            raise OptionsError(f"duration_s must be at least one step ({dt} s), got {duration_s}")
        rng = rng if rng is not None else np.random.default_rng(0)
        n = steps + 1
        xs = np.empty((n, 19))
        servo = np.empty(n)
        rotor_cmd = np.empty((n, 4))
        servo_cmd = np.empty(n)
        dist_log = np.zeros((n, 3))
        x = initial_state.to_vector()
        alpha = float(initial_state.servo_angle_rad)
        lo, hi = p.rotor_speed_min_radps, p.rotor_speed_max_radps
        arm = p.arm
        max_step = 0.0 if arm is None else arm.servo_rate_max_radps * dt
        servo_lo, servo_hi = p.servo_range_rad  # servo saturation: the arm stays in its range
        report_every = max(1, steps // 100)
        zero = np.zeros(3)
        imu = None
        no_poses: list[PoseMeasurement] = []
        dist_all = None if disturbance is None else draw_disturbance(disturbance, np.arange(steps) * dt, rng)
        last = steps
        finished = False
        for k in range(steps):
            t = k * dt
            xs[k] = x
            servo[k] = alpha
            if sensors is None:
                frame = SensorFrame(
                    t, imu, no_poses, float(x[17]), alpha, x[13:17].copy(), PlantState.from_vector(x, alpha)
                )
            else:
                if sensors.pose_due(k):
                    sensors.take_pose(k, x[0:3].copy(), x[6:10].copy())
                noisy = None
                if imu is not None:
                    noisy = imu.copy()
                    noisy[:3] += sensors.gyro_bias[k] + sensors.gyro_noise[k]
                    noisy[3:] += sensors.accel_bias[k] + sensors.accel_noise[k]
                frame = SensorFrame(
                    t,
                    noisy,
                    sensors.delivered(k),
                    float(x[17]) + sensors.arm_noise[k],
                    alpha,
                    x[13:17] + sensors.rotor_noise[k],
                )
            cmd = autopilot(t, frame)
            w_cmd = np.minimum(np.maximum(cmd.rotor_speed_radps, lo), hi)
            rotor_cmd[k] = w_cmd
            servo_cmd[k] = cmd.servo_angle_rad
            if arm is not None:
                alpha += min(max(cmd.servo_angle_rad - alpha, -max_step), max_step)
                alpha = min(max(alpha, servo_lo), servo_hi)
            d = zero if dist_all is None else dist_all[k]
            dist_log[k] = d
            x_new = self._advance(x, w_cmd, alpha, d, dt)
            imu = imu_truth(x, x_new, dt, GRAVITY_MPS2)
            x = x_new
            if on_progress is not None and k % report_every == 0:
                on_progress(k / steps)
            if stop is not None and k % 10 == 9 and (not np.all(np.isfinite(x)) or stop((k + 1) * dt, x[0:3])):
                last = k + 1
                break
            if finish is not None and k % 10 == 9 and finish((k + 1) * dt):
                last = k + 1
                finished = True
                break
        n = last + 1
        xs[last] = x
        servo[last] = alpha
        rotor_cmd[last] = rotor_cmd[last - 1]
        servo_cmd[last] = servo_cmd[last - 1]
        dist_log[last] = dist_log[last - 1]
        if on_progress is not None:
            on_progress(1.0)
        xs, servo, rotor_cmd, servo_cmd, dist_log = xs[:n], servo[:n], rotor_cmd[:n], servo_cmd[:n], dist_log[:n]
        return SimLog(
            time_s=np.arange(n) * dt,
            position_m=xs[:, 0:3],
            velocity_mps=xs[:, 3:6],
            quaternion_wxyz=xs[:, 6:10],
            body_rate_radps=xs[:, 10:13],
            rotor_speed_radps=xs[:, 13:17],
            arm_length_m=xs[:, 17],
            arm_rate_mps=xs[:, 18],
            servo_angle_rad=servo,
            rotor_speed_cmd_radps=rotor_cmd,
            servo_angle_cmd_rad=servo_cmd,
            disturbance_mps2=dist_log,
            vehicle_name=p.name,
            aborted=last < steps and not finished,
        )


def arm_saturation_s(log: SimLog, params: VehicleParams) -> float:
    """Time (s) the servo of ``params`` (the simulated vehicle that flew ``log``) was held at a
    side of :attr:`~morphquad.model.params.VehicleParams.servo_range_rad` narrowed by its arm
    range while commanded beyond it: how long the arm could not follow its commands."""
    if params.arm is None or log.num_samples < 2:
        return 0.0
    lo, hi = params.servo_range_rad
    own_lo, own_hi = params.arm.servo_angle_min_rad, params.arm.servo_angle_max_rad
    alpha, cmd = log.servo_angle_rad[:-1], log.servo_angle_cmd_rad[:-1]
    eps = 1e-9
    held = np.zeros(alpha.shape, dtype=bool)
    if lo > own_lo:
        held |= (alpha <= lo + eps) & (cmd < lo - eps)
    if hi < own_hi:
        held |= (alpha >= hi - eps) & (cmd > hi + eps)
    return float(np.count_nonzero(held) * (log.time_s[1] - log.time_s[0]))
