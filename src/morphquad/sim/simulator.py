"""Fixed-step simulator of the nonlinear morphing-quadrotor plant (RK4, default 1 kHz).

Each step: the controller is asked for an :class:`ActuatorCommand` given the current state;
rotor commands are clipped to the rotor range; the servo moves toward its command within its
rate limit and angle range (exactly, per step); the disturbance is drawn; then one RK4 step of
:mod:`morphquad.model.dynamics` integrates the plant with the inputs held.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from morphquad.model.dynamics import PlantState, rk4_step
from morphquad.model.packing import pack_vehicle
from morphquad.model.params import VehicleParams
from morphquad.sim.disturbance import Disturbance
from morphquad.sim.log import SimLog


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


class Controller(Protocol):
    """A controller is called once per simulator step."""

    def __call__(self, time_s: float, state: PlantState) -> ActuatorCommand:  # pragma: no cover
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
            raise ValueError(f"dt_s must be in (0, 0.05] s, got {self.dt_s}")


class Simulator:
    """Nonlinear simulator of a (morphing) quadrotor.

    Parameters
    ----------
    params : VehicleParams
    options : SimOptions, optional
    """

    def __init__(self, params: VehicleParams, options: SimOptions | None = None):
        self.params = params
        self.options = options or SimOptions()
        self._consts = pack_vehicle(params)

    def _advance(self, x: np.ndarray, rotor_cmd: np.ndarray, servo_angle: float, disturbance: np.ndarray,
                 dt: float) -> np.ndarray:
        """One plant step of the packed state (inputs held); plants other than ours override this."""
        return rk4_step(x, rotor_cmd, servo_angle, disturbance, self._consts, dt)

    def run(self, controller: Controller, duration_s: float, initial_state: PlantState,
            disturbance: Disturbance | None = None, rng: np.random.Generator | None = None,
            on_progress=None) -> SimLog:
        """Simulate ``duration_s`` seconds from ``initial_state``.

        Parameters
        ----------
        controller : Controller
        duration_s : float
        initial_state : PlantState
        disturbance : Disturbance, optional
            Additive translational acceleration, drawn once per step.
        rng : numpy.random.Generator, optional
            Source of randomness for the disturbance (default: seed 0).
        on_progress : callable(fraction), optional
            Called about 100 times during the run.

        Returns
        -------
        SimLog
        """
        p = self.params
        dt = self.options.dt_s
        steps = int(round(duration_s / dt))
        if steps < 1:
            raise ValueError(f"duration_s must be at least one step ({dt} s), got {duration_s}")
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
        report_every = max(1, steps // 100)
        zero = np.zeros(3)
        for k in range(steps):
            t = k * dt
            xs[k] = x
            servo[k] = alpha
            cmd = controller(t, PlantState.from_vector(x, alpha))
            w_cmd = np.clip(np.asarray(cmd.rotor_speed_radps, dtype=float), lo, hi)
            rotor_cmd[k] = w_cmd
            servo_cmd[k] = cmd.servo_angle_rad
            if arm is not None:
                alpha += float(np.clip(cmd.servo_angle_rad - alpha, -max_step, max_step))
                alpha = min(max(alpha, arm.servo_angle_min_rad), arm.servo_angle_max_rad)
            d = zero if disturbance is None else disturbance.sample(t, rng)
            dist_log[k] = d
            x = self._advance(x, w_cmd, alpha, d, dt)
            if on_progress is not None and k % report_every == 0:
                on_progress(k / steps)
        xs[steps] = x
        servo[steps] = alpha
        rotor_cmd[steps] = rotor_cmd[steps - 1]
        servo_cmd[steps] = servo_cmd[steps - 1]
        dist_log[steps] = dist_log[steps - 1]
        if on_progress is not None:
            on_progress(1.0)
        return SimLog(
            time_s=np.arange(n) * dt, position_m=xs[:, 0:3], velocity_mps=xs[:, 3:6],
            quaternion_wxyz=xs[:, 6:10], body_rate_radps=xs[:, 10:13], rotor_speed_radps=xs[:, 13:17],
            arm_length_m=xs[:, 17], arm_rate_mps=xs[:, 18], servo_angle_rad=servo,
            rotor_speed_cmd_radps=rotor_cmd, servo_angle_cmd_rad=servo_cmd, disturbance_mps2=dist_log,
            vehicle_name=p.name)
