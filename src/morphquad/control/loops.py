"""The outer (position), inner (attitude) and arm-length loops, each an :class:`AugmentedMpc`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.control.models import arm_model, attitude_lag_model, double_integrator, outer_paper_model
from morphquad.control.mpc import AugmentedMpc, MpcSpec, MpcStep
from morphquad.control.reference import tilt_angles_from_z
from morphquad.errors import OptionsError
from morphquad.model.allocation import torque_bounds_nm
from morphquad.model.params import VehicleParams


@dataclass(frozen=True)
class OuterCommand:
    """Outer-loop output.

    Attributes
    ----------
    roll_rad, pitch_rad, thrust_n : float   after the optional median filter (sent inward; the
                                            improved loop's roll and pitch are the yaw-0 angles
                                            of its thrust vector)
    raw : (3,)                              roll, pitch, thrust before the filter
    step : MpcStep
    thrust_vector_mps2 : (3,) or None       improved loop: the thrust per unit mass asked for
                                            (world frame), within the tilt and thrust bounds
    """

    roll_rad: float
    pitch_rad: float
    thrust_n: float
    raw: np.ndarray
    step: MpcStep
    thrust_vector_mps2: np.ndarray | None = None


class OuterLoop:
    """Position loop.

    ``paper``: small-angle model, inputs (phi, theta, T) with phi, theta in [-pi/5, pi/5],
    T in [0, 2 m g], increments <= 60 % of the maxima; outputs the position; eq. (5)'s
    incremental form on the measured state.
    ``improved``: double integrator on the acceleration correction ``u`` to the plan (state: the
    position and velocity errors from the estimator, both weighted), in the positional form; the
    command ``a = a_plan + u - d_hat`` (``d_hat`` the estimator's acceleration disturbance) is
    inverted exactly into thrust and attitude (``T = m |a + g e3|``, body z along ``a + g e3``),
    which stays right at tilts where the small-angle model is wrong.  The bounds on ``a`` become
    time-varying bounds on ``u``.
    """

    def __init__(
        self,
        params: VehicleParams,
        *,
        kind: str,
        dt_s: float,
        ny: int,
        nu: int,
        tilt_max_rad: float,
        thrust_max_n: float,
        change_fraction: float,
        position_weight: float,
        velocity_weight: float,
        rate_weights: np.ndarray,
        median_window: int,
        thrust_min_n: float = 0.0,
    ):
        self.params, self.kind, self.dt_s = params, kind, dt_s
        self.tilt_max, self.thrust_max, self.thrust_min = tilt_max_rad, thrust_max_n, thrust_min_n
        m = params.mass_kg
        if kind == "paper":
            a0, b0, c0 = outer_paper_model(m, dt_s)
            u_max = np.array([tilt_max_rad, tilt_max_rad, thrust_max_n])
            u_min = np.array([-tilt_max_rad, -tilt_max_rad, 0.0])
            q = np.full(3, position_weight)
        elif kind == "improved":
            a0, b0, c0 = double_integrator(np.ones(3), dt_s)
            c0 = np.eye(6)
            a_xy = GRAVITY_MPS2 * np.tan(tilt_max_rad)
            a_up = thrust_max_n / m - GRAVITY_MPS2
            # the rotors' floor bounds the descent: commanding less would wind the loop up
            a_down = thrust_min_n / m - GRAVITY_MPS2
            u_max = np.array([a_xy, a_xy, a_up])
            u_min = np.array([-a_xy, -a_xy, a_down])
            q = np.r_[np.full(3, position_weight), np.full(3, velocity_weight)]
        else:
            raise OptionsError(f"controller kind must be 'paper' or 'improved', got {kind!r}")
        span = change_fraction * np.maximum(np.abs(u_max), np.abs(u_min))
        self.mpc = AugmentedMpc(
            MpcSpec(
                a0=a0,
                b0=b0,
                c0=c0,
                ny=ny,
                nu=nu,
                output_weight=q,
                rate_weight=np.asarray(rate_weights, float),
                u_min=u_min,
                u_max=u_max,
                du_min=-span,
                du_max=span,
                incremental=kind == "paper",
            )
        )
        self._a_bounds = (u_min.copy(), u_max.copy())
        self.median_window = max(1, int(median_window))
        self._history: list[np.ndarray] = []

    def reset(self, position, velocity, u0: np.ndarray, plan_accel=None) -> None:
        """Initial state (the error to the plan for ``improved``) and previous input."""
        self.mpc.reset(np.r_[position, velocity], u0)
        self._history = [self._to_attitude(u0)] * self.median_window if self.kind == "paper" else []

    def _to_attitude(self, u: np.ndarray) -> np.ndarray:
        """Paper: ``u`` is already (phi, theta, T), clipped to the bounds."""
        lim = self.tilt_max
        return np.array(
            [
                min(max(float(u[0]), -lim), lim),
                min(max(float(u[1]), -lim), lim),
                min(max(float(u[2]), 0.0), self.thrust_max),
            ]
        )

    def thrust_vector(self, accel: np.ndarray) -> np.ndarray:
        """Improved: the thrust per unit mass ``a + g e3`` for the acceleration ``accel``, within
        the bounds: the tilt (angle to vertical) at most ``tilt_max`` with the vertical part kept,
        then the magnitude in ``[T_min, T_max] / m``: at the top the vertical part is kept and the
        horizontal one shortened, at the floor the horizontal part is kept and the vertical one
        raised (what the rotors cannot take away)."""
        m = self.params.mass_kg
        t = np.array([float(accel[0]), float(accel[1]), max(float(accel[2]) + GRAVITY_MPS2, 1e-3)])
        h = math.hypot(t[0], t[1])
        h_max = math.tan(self.tilt_max) * t[2]
        if h > h_max:
            t[:2] *= h_max / h
            h = h_max
        n = math.sqrt(h * h + t[2] * t[2])
        hi, lo = self.thrust_max / m, self.thrust_min / m
        if n > hi:
            if t[2] >= hi:
                t = np.array([0.0, 0.0, hi])
            else:
                t[:2] *= math.sqrt(hi * hi - t[2] * t[2]) / h
        elif n < lo:  # the rotors' floor: the vertical part is what cannot be less
            t[2] = math.sqrt(lo * lo - h * h) if h < lo else t[2] * lo / n
        return t

    def step(self, position, velocity, reference: np.ndarray, feed_forward=None) -> OuterCommand:
        """One outer step.

        ``paper``: ``position``/``velocity`` measured, ``reference`` (3,) or (ny, 3) positions.
        ``improved``: ``position``/``velocity`` are the errors to the plan, ``reference`` zeros
        (6,), ``feed_forward`` the acceleration the plan and the disturbance estimate ask for
        (``a_plan - d_hat`` plus the modelled drag beyond the plan's).
        """
        if feed_forward is not None:
            lo, hi = self._a_bounds[0].copy(), self._a_bounds[1].copy()
            # the tilt bound limits a_x, a_y relative to the vertical specific thrust a_z + g (a
            # box at hover thrust would forbid what a plan does at 2 m g)
            vertical = max(float(feed_forward[2]) + GRAVITY_MPS2, 0.0)
            a_xy = math.tan(self.tilt_max) * vertical
            lo[0] = lo[1] = -a_xy
            hi[0] = hi[1] = a_xy
            if self.thrust_min > 0.0:
                # the rotors' floor bounds |a + g e3| from below: with the horizontal acceleration
                # the plan asks for, the least vertical acceleration is sqrt((T_min/m)^2 - a_h^2) - g
                f_min = self.thrust_min / self.params.mass_kg
                a_h2 = float(feed_forward[0] ** 2 + feed_forward[1] ** 2)
                lo[2] = math.sqrt(max(f_min * f_min - a_h2, 0.0)) - GRAVITY_MPS2
            self.mpc.set_bounds(lo - feed_forward, hi - feed_forward, self.mpc.du_min, self.mpc.du_max)
        st = self.mpc.step(np.r_[position, velocity], reference)
        if self.kind == "improved":
            t = self.thrust_vector(st.u if feed_forward is None else feed_forward + st.u)
            n = float(np.linalg.norm(t))
            roll, pitch = tilt_angles_from_z(t / n)
            raw = np.array([float(roll), float(pitch), self.params.mass_kg * n])
            return OuterCommand(raw[0], raw[1], raw[2], raw, st, t)
        raw = self._to_attitude(st.u)
        self._history.append(raw)
        self._history = self._history[-self.median_window :]
        filt = np.median(np.array(self._history), axis=0) if self.median_window > 1 else raw
        return OuterCommand(float(filt[0]), float(filt[1]), float(filt[2]), raw, st)


class InnerLoop:
    """Attitude loop on eq. (3): ``Theta'' = tau / J_hat(l)`` with ``J_hat`` at the current arm
    length and torque bounds recomputed every step from the rotor limits at the current arm length
    and thrust (the paper's dynamically adjusted inner constraints).  Increments <= the
    ``change_fraction`` of the current bound.

    With ``motor_lag_s > 0`` the model also carries the motor lag (the torque reaches the body
    through ``tau_m``), and the measured rotor speeds give the torque state: this lets the loop
    be fast without the limit cycle the lag causes on the paper's double integrator.
    ``incremental=False`` uses the positional form on the estimated state; ``torque_disturbance``
    (the estimator's) then adds to the torque state and is subtracted from the command, so that
    the loop acts on the attitude dynamics its model describes."""

    def __init__(
        self,
        params: VehicleParams,
        *,
        dt_s: float,
        ny: int,
        nu: int,
        attitude_weight: np.ndarray,
        rate_weights: np.ndarray,
        change_fraction: float,
        motor_lag_s: float = 0.0,
        incremental: bool = True,
        collective_shift_n: tuple[float, float] = (0.0, 0.0),
    ):
        self.params = params
        self.collective_shift_n = collective_shift_n
        self.lag = motor_lag_s > 0
        if self.lag:
            a0, b0, c0 = attitude_lag_model(motor_lag_s, dt_s)
        else:
            a0, b0, c0 = double_integrator(np.ones(3), dt_s)
        big = np.full(3, 1e3)
        self.change_fraction = change_fraction
        self.mpc = AugmentedMpc(
            MpcSpec(
                a0=a0,
                b0=b0,
                c0=c0,
                ny=ny,
                nu=nu,
                output_weight=np.asarray(attitude_weight, float),
                rate_weight=np.asarray(rate_weights, float),
                u_min=-big,
                u_max=big,
                du_min=-big,
                du_max=big,
                incremental=incremental,
            )
        )
        self.torque_bound = np.zeros(3)
        self._jb = np.asarray(params.inertia_base_kgm2, dtype=float)
        self._ja = np.asarray(params.inertia_arm_kg, dtype=float)
        self._gain_arm = -1.0

    def _state(self, attitude, rates, torque, inertia):
        if self.lag:
            return np.concatenate([attitude, rates, torque / inertia])
        return np.concatenate([attitude, rates])

    def reset(self, attitude, rates, torque0, arm_length_m: float) -> None:
        """Initial Euler angles, rates and previous (and current) torque."""
        self.mpc.reset(self._state(attitude, rates, torque0, self.params.inertia_diag_kgm2(arm_length_m)), torque0)

    def step(
        self,
        attitude,
        rates,
        torque,
        arm_length_m: float,
        thrust_n: float,
        reference: np.ndarray,
        torque_disturbance=None,
    ) -> MpcStep:
        """One inner step at the measured arm length; ``torque`` is the torque the rotors give now
        (used by the motor-lag model); ``reference`` (3,) or (ny, 3).  The returned ``u`` is the
        rotor torque to command (the disturbance estimate already taken off)."""
        p = self.params
        l2 = arm_length_m * arm_length_m
        j = self._jb + self._ja * l2
        if abs(arm_length_m - self._gain_arm) > 1e-4:  # re-scale the model when the arm moved 0.1 mm
            self.mpc.set_input_gain(1.0 / j)
            self._gain_arm = arm_length_m
        bound = np.maximum(torque_bounds_nm(p, thrust_n, arm_length_m, *self.collective_shift_n), 1e-6)
        self.torque_bound = bound
        d = np.zeros(3) if torque_disturbance is None else np.asarray(torque_disturbance, float)
        # the MPC's input is the torque acting on its model, rotor torque + disturbance
        self.mpc.set_bounds(d - bound, d + bound, -self.change_fraction * bound, self.change_fraction * bound)
        st = self.mpc.step(self._state(attitude, rates, torque + d, j), reference)
        if torque_disturbance is None:
            return st
        return MpcStep(st.u - d, st.du, st.fallback, st.qp_status, st.iterations)


class ArmLoop:
    """Arm-length loop on eq. (4) with the servo angle as input, within the servo's angle range
    and rate limit (``|d alpha| <= rate_max dt``); the planned arm length over the horizon is the
    reference (feed-forward through the incremental form)."""

    def __init__(self, params: VehicleParams, *, dt_s: float, ny: int, nu: int, weight: float, rate_weight: float):
        arm = params.arm
        assert arm is not None
        d = arm.dynamics
        a0, b0, c0 = arm_model(d.a_per_s, d.b_per_s2, d.c_m_per_rad_s2, dt_s)
        step = arm.servo_rate_max_radps * dt_s
        self.mpc = AugmentedMpc(
            MpcSpec(
                a0=a0,
                b0=b0,
                c0=c0,
                ny=ny,
                nu=nu,
                output_weight=np.array([weight]),
                rate_weight=np.array([rate_weight]),
                u_min=np.array([arm.servo_angle_min_rad]),
                u_max=np.array([arm.servo_angle_max_rad]),
                du_min=np.array([-step]),
                du_max=np.array([step]),
            )
        )

    def reset(self, arm_length_m: float, arm_rate_mps: float, servo_angle_rad: float) -> None:
        """Initial arm state and servo angle."""
        self.mpc.reset(np.array([arm_length_m, arm_rate_mps]), np.array([servo_angle_rad]))

    def step(self, arm_length_m: float, arm_rate_mps: float, reference: np.ndarray) -> MpcStep:
        """One arm step; ``reference`` (ny, 1) of planned arm lengths."""
        return self.mpc.step(np.array([arm_length_m, arm_rate_mps]), reference)
