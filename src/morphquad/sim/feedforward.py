"""Open-loop feed-forward controller: flatness rotor speeds and servo angle, no feedback.

Used to cross-check the flatness map, the allocation, the inertia model and the simulator
against each other.  Commands are precomputed on the simulator grid: the flat state is taken
at mid-step (``t_k + dt/2``, which removes the zero-order hold's half-step delay) and the
rotor command gets a first-order lead ``w_cmd = w + tau_m dw/dt`` that cancels the motor lag.
The rotor gyroscopic torque, which the flatness map leaves out, is cancelled by re-allocating
``tau - tau_gyro(w_rotor)`` a few times (a fixed point that converges in 2-3 passes).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from morphquad.flatness.map import flat_state
from morphquad.flatness.outputs import FlatOutputs
from morphquad.model.allocation import gyroscopic_torque_nm, rotor_thrusts_from_wrench
from morphquad.model.params import VehicleParams
from morphquad.sim.simulator import ActuatorCommand, SensorFrame


class FlatTrajectory(Protocol):
    """Anything with ``duration_s`` and ``sample(time_s) -> FlatOutputs``."""

    duration_s: float

    def sample(self, time_s) -> FlatOutputs:  # pragma: no cover
        ...


class FeedForwardController:
    """Replay the flatness inputs of a trajectory on the simulator grid.

    Parameters
    ----------
    params : VehicleParams
    trajectory : FlatTrajectory
    dt_s : float
        Simulator step the commands are computed for (default 0.001 s).
    motor_lead : bool
        Add ``tau_m dw/dt`` to cancel the motor lag (default True).
    gyro_passes : int
        Fixed-point passes cancelling the rotor gyroscopic torque (default 3; 0 disables).
    """

    def __init__(
        self,
        params: VehicleParams,
        trajectory: FlatTrajectory,
        dt_s: float = 0.001,
        motor_lead: bool = True,
        gyro_passes: int = 3,
    ):
        self.params = params
        self.dt_s = float(dt_s)
        n = int(np.ceil(trajectory.duration_s / dt_s)) + 1
        t_mid = (np.arange(n) + 0.5) * dt_s
        h = 0.25 * dt_s
        st = flat_state(params, trajectory.sample(t_mid))
        w = self._rotor_speeds(params, st, gyro_passes)
        if motor_lead and params.motor_time_constant_s > 0:
            w_plus = self._rotor_speeds(params, flat_state(params, trajectory.sample(t_mid + h)), gyro_passes)
            w_minus = self._rotor_speeds(params, flat_state(params, trajectory.sample(t_mid - h)), gyro_passes)
            w = w + params.motor_time_constant_s * (w_plus - w_minus) / (2 * h)
        self._rotor = w
        self._servo = st.servo_angle_rad if st.servo_angle_rad is not None else np.zeros(n)

    @staticmethod
    def _rotor_speeds(params: VehicleParams, st, passes: int) -> np.ndarray:
        w = st.rotor_speed_radps
        for _ in range(passes if params.rotor_inertia_kgm2 > 0 else 0):
            tau = st.torque_nm - gyroscopic_torque_nm(params, st.body_rate_radps, w)
            f = rotor_thrusts_from_wrench(params, st.thrust_n, tau, st.flat.arm_length_m)
            w = np.sqrt(np.maximum(f, 0.0) / params.thrust_coeff_n_per_radps2)
        return w

    def __call__(self, time_s: float, frame: SensorFrame) -> ActuatorCommand:
        """Command for the step starting at ``time_s`` (held at the last one past the end); the
        measurements are not used (open loop)."""
        k = min(int(round(time_s / self.dt_s)), self._rotor.shape[0] - 1)
        return ActuatorCommand(self._rotor[k], float(self._servo[k]))
