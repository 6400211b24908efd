"""The flight software of a simulated vehicle: sensors in, estimate, controller, actuators out.

:class:`Autopilot` is what the simulator calls every step: it feeds the sensor frame to the
estimator and, whenever the controller is due, asks the estimator for the estimate and the
controller for a new command.  It also keeps the estimates it flew on (time-major arrays), so a
flight can report how good its estimate was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphquad.control.dual_loop import DualLoopController
from morphquad.estimation.estimator import StateEstimate, StateEstimator, TruthEstimator
from morphquad.sim.simulator import ActuatorCommand, SensorFrame


@dataclass(frozen=True)
class EstimateLog:
    """The estimates the controller flew on (K controller ticks, time-major).

    Attributes
    ----------
    time_s : (K,)
    position_m, velocity_mps : (K, 3)
    quaternion_wxyz : (K, 4)
    arm_length_m : (K,)
    accel_disturbance_mps2 : (K, 3)   world frame
    torque_disturbance_nm : (K, 3)    body frame
    error_std : (K, 15) or None       filter standard deviations (None with ideal sensors)
    aero_accel_mps2 : (K, 3)          world frame, the aerodynamic part of the disturbance
    aero_parameters : (K, 7)          the fitted aerodynamic parameters
                                      (:func:`~morphquad.estimation.aero.parameter_names`)
    thrust_scale : (K,)               the fitted thrust-scale error
    nis : (J,)                        normalised innovation squared of each pose update
    rejected : int                    pose updates rejected by the gate
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_wxyz: np.ndarray
    arm_length_m: np.ndarray
    accel_disturbance_mps2: np.ndarray
    torque_disturbance_nm: np.ndarray
    error_std: np.ndarray | None
    nis: np.ndarray
    rejected: int
    aero_accel_mps2: np.ndarray | None = None
    aero_parameters: np.ndarray | None = None
    thrust_scale: np.ndarray | None = None


class Autopilot:
    """Estimator + dual-loop controller behind the simulator's per-step call.

    Parameters
    ----------
    controller : DualLoopController
    estimator : StateEstimator or TruthEstimator
    """

    def __init__(self, controller: DualLoopController, estimator: StateEstimator | TruthEstimator):
        self.controller = controller
        self.estimator = estimator
        self._cmd: ActuatorCommand | None = None
        self._log: list[StateEstimate] = []

    def __call__(self, time_s: float, frame: SensorFrame) -> ActuatorCommand:
        self.estimator.push(
            time_s,
            frame.imu,
            frame.poses,
            frame.arm_length_m,
            frame.servo_angle_rad,
            frame.rotor_speed_radps,
            frame.truth,
        )
        if self.controller.due(time_s):
            est = self.estimator.estimate(time_s)
            self._log.append(est)
            self._cmd = self.controller.step(time_s, est)
        assert self._cmd is not None
        return self._cmd

    def estimate_log(self) -> EstimateLog:
        """The estimates flown on so far."""
        return estimate_log(self._log, self.estimator)


def estimate_log(estimates: list[StateEstimate], estimator, time_offset_s: float = 0.0) -> EstimateLog:
    """``estimates`` (and ``estimator``'s NIS and rejections) as an :class:`EstimateLog`, their
    times shifted by ``-time_offset_s``."""
    log = estimates
    std = None if not log or log[0].error_std is None else np.array([e.error_std for e in log])
    return EstimateLog(
        time_s=np.array([e.time_s for e in log]) - time_offset_s,
        position_m=np.array([e.position_m for e in log]).reshape(-1, 3),
        velocity_mps=np.array([e.velocity_mps for e in log]).reshape(-1, 3),
        quaternion_wxyz=np.array([e.quaternion_wxyz for e in log]).reshape(-1, 4),
        arm_length_m=np.array([e.arm_length_m for e in log]),
        accel_disturbance_mps2=np.array([e.accel_disturbance_mps2 for e in log]).reshape(-1, 3),
        torque_disturbance_nm=np.array([e.torque_disturbance_nm for e in log]).reshape(-1, 3),
        error_std=std,
        nis=np.asarray(getattr(estimator, "nis", []), dtype=float),
        rejected=int(getattr(estimator, "rejected", 0)),
        aero_accel_mps2=np.array([_or_zeros(e.aero_accel_mps2, 3) for e in log]).reshape(-1, 3),
        aero_parameters=np.array([_or_zeros(e.aero_parameters, 7) for e in log]).reshape(-1, 7),
        thrust_scale=np.array([e.thrust_scale for e in log]),
    )


def _or_zeros(x: np.ndarray | None, n: int) -> np.ndarray:
    return np.zeros(n) if x is None else x
