"""The state estimate the controller flies on, from the sensors of :mod:`morphquad.sim.sensors`.

Three parts, fed every simulator step and read at every controller tick:

1. **INS error-state Kalman filter** (:mod:`morphquad.estimation.eskf`): position, velocity,
   attitude and both IMU biases from the IMU, corrected by the delayed pose measurements with
   re-propagation (latency compensation).
2. **Arm filter**: a two-state Kalman filter on eq. (4) driven by the servo-angle feedback and
   corrected by the arm encoder: arm length and rate.
3. **Disturbance observers** (what the controller's models miss, so it can reject it):
   the translational one takes the measured specific force ``f_m - b_a`` less the thrust per unit
   mass the rotor telemetry gives, ``(T / m) e3``: what the thrust does not explain.  By default a
   Kalman filter fits an aerodynamic model to it in flight (rotor drag across and along the thrust
   axis, translational lift, a thrust-scale error and a steady push,
   :mod:`morphquad.estimation.aero`), and the disturbance is that model's value at the current
   velocity and attitude; with ``adapt_aero=False`` it is the vehicle's own aerodynamic model at the
   current velocity plus the low-passed rest (the world-frame acceleration disturbance: drag
   beyond the model, mass and thrust errors, wind).  The rotational one compares ``J(l) w'``
   (w' from a second-order filter on the bias-corrected gyro) with the rotor torque of eq. (2) from
   the telemetry, both through the same filter (INDI-style synchronisation): the body torque the
   attitude model ``J w' = tau`` misses (inertia error, gyroscopic and drag moments).

With the ``ideal`` sensor preset, :class:`TruthEstimator` passes the true state through and
runs the same disturbance observers on perfect measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morphquad.constants import GRAVITY_MPS2
from morphquad.errors import OptionsError
from morphquad.estimation import aero, eskf
from morphquad.model.dynamics import PlantState
from morphquad.model.packing import pack_vehicle
from morphquad.model.params import VehicleParams
from morphquad.sim.sensors import PoseMeasurement, SensorSuite


@dataclass(frozen=True, kw_only=True)
class EstimatorOptions:
    """Options of :class:`StateEstimator` (documented defaults; unknown keywords raise).

    Parameters
    ----------
    gate_nis : float
        Pose measurements whose normalised innovation exceeds this are rejected (default 40;
        the chi-square(6) 99.999 % point is 35.9).
    accel_disturbance_tau_s : float
        Time constant of the translational disturbance low-pass (default 0.08 s).
    torque_filter_hz : float
        Cut-off of the second-order filter on the gyro and the rotor torque (default 25 Hz).
    torque_disturbance_tau_s : float
        Time constant of the torque-disturbance low-pass (default 0.03 s).
    initial_velocity_std_mps : float
        Initial velocity uncertainty (default 0.05 m/s; a flight starts from a known state).
    arm_accel_std_mps2 : float
        Process noise of the arm filter, on the arm acceleration (default 0.05 m/s^2).
    history : int
        Extra samples kept in the latency ring beyond the latency (default 16).
    compensate_latency : bool
        Apply a pose at the step it was taken and re-propagate (default True); False applies it
        as if it had been taken when it arrived (what a filter unaware of the delay does; kept
        to measure what the compensation buys).
    adapt_aero : bool
        Fit the aerodynamic model in flight (default True; module docstring, part 3).
    aero_drag_std_per_s, aero_drag_walk_per_s : float
        Prior standard deviation of the two drag coefficients around the vehicle's linear drag
        (default 0.3 1/s) and their random walk (default 0.05 1/s per sqrt(s)).
    aero_lift_std_per_m : float
        Prior standard deviation of the lift per unit mass (default 0.02 1/m; random walk a tenth
        of it per sqrt(s)).
    aero_thrust_scale_std : float
        Prior standard deviation of the thrust-scale error (default 0.1; random walk a tenth of it
        per sqrt(s)).
    aero_push_std_mps2, aero_push_walk_mps2 : float
        Prior standard deviation of the steady push around the initial disturbance (default
        1 m/s^2) and its random walk (default 0.4 m/s^2 per sqrt(s): with the residual noise below,
        a bandwidth of about 2 Hz).
    aero_residual_std_mps2 : float
        Standard deviation of what the model leaves per axis and controller tick (default 0.5 m/s^2).
    """

    gate_nis: float = 40.0
    accel_disturbance_tau_s: float = 0.08
    torque_filter_hz: float = 25.0
    torque_disturbance_tau_s: float = 0.03
    initial_velocity_std_mps: float = 0.05
    arm_accel_std_mps2: float = 0.05
    history: int = 16
    compensate_latency: bool = True
    adapt_aero: bool = True
    aero_drag_std_per_s: float = 0.3
    aero_drag_walk_per_s: float = 0.05
    aero_lift_std_per_m: float = 0.02
    aero_thrust_scale_std: float = 0.1
    aero_push_std_mps2: float = 1.0
    aero_push_walk_mps2: float = 0.4
    aero_residual_std_mps2: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "aero_drag_std_per_s",
            "aero_drag_walk_per_s",
            "aero_lift_std_per_m",
            "aero_thrust_scale_std",
            "aero_push_std_mps2",
            "aero_push_walk_mps2",
            "aero_residual_std_mps2",
            "gate_nis",
            "accel_disturbance_tau_s",
            "torque_filter_hz",
            "torque_disturbance_tau_s",
            "initial_velocity_std_mps",
            "arm_accel_std_mps2",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionsError(f"estimator.{name} must be finite and > 0, got {v!r}")


@dataclass(frozen=True)
class StateEstimate:
    """What the controller knows at one instant (world frame z up, body frame, SI).

    Attributes
    ----------
    time_s : float
    position_m, velocity_mps : (3,)
    quaternion_wxyz : (4,)            body -> world
    body_rate_radps : (3,)            bias-corrected
    arm_length_m, arm_rate_mps : float
    servo_angle_rad : float
    rotor_speed_radps : (4,)          telemetry
    accel_disturbance_mps2 : (3,)     world frame, the acceleration the rotors' thrust does not
                                      explain (aerodynamics, mass and thrust errors, pushes)
    torque_disturbance_nm : (3,)      body frame, torque the attitude model misses
    error_std : (15,) or None         sqrt of the filter covariance diagonal (dp, dv, dtheta, b_a, b_g)
    aero_accel_mps2 : (3,) or None    world frame, the velocity-dependent part of the disturbance
    thrust_scale : float              the rotors give ``1 + thrust_scale`` times the model's thrust
    aero_parameters : (7,) or None    the fitted aerodynamic parameters
                                      (:func:`~morphquad.estimation.aero.parameter_names`)
    """

    time_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    quaternion_wxyz: np.ndarray
    body_rate_radps: np.ndarray
    arm_length_m: float
    arm_rate_mps: float
    servo_angle_rad: float
    rotor_speed_radps: np.ndarray
    accel_disturbance_mps2: np.ndarray
    torque_disturbance_nm: np.ndarray
    error_std: np.ndarray | None = None
    aero_accel_mps2: np.ndarray | None = None
    aero_parameters: np.ndarray | None = None
    thrust_scale: float = 0.0

    @classmethod
    def from_state(cls, time_s: float, state: PlantState) -> StateEstimate:
        """The true state as an estimate, with no disturbance estimate."""
        return cls(
            time_s,
            state.position_m,
            state.velocity_mps,
            state.quaternion_wxyz,
            state.body_rate_radps,
            state.arm_length_m,
            state.arm_rate_mps,
            state.servo_angle_rad,
            state.rotor_speed_radps,
            np.zeros(3),
            np.zeros(3),
        )


class _Observers:
    """The disturbance observers, run at every controller tick (module docstring, part 3)."""

    def __init__(self, vehicle: VehicleParams, options: EstimatorOptions, d_acc0=None):
        self.o = o = options
        self.v = vehicle
        self.c = pack_vehicle(vehicle)
        self.state = np.zeros(18)
        push = np.zeros(3) if d_acc0 is None else np.asarray(d_acc0, dtype=float).reshape(3)
        self.state[0:3] = push
        self._started = False
        self._wn = 2.0 * math.pi * options.torque_filter_hz
        drag = vehicle.drag_coeff_per_s
        self.theta = np.array([drag, drag, vehicle.translational_lift_n_per_mps2 / vehicle.mass_kg, 0.0, *push])
        std = np.array(
            [o.aero_drag_std_per_s] * 2 + [o.aero_lift_std_per_m, o.aero_thrust_scale_std] + [o.aero_push_std_mps2] * 3
        )
        self.cov = np.diag(std**2)
        walk = np.array(
            [o.aero_drag_walk_per_s] * 2
            + [0.1 * o.aero_lift_std_per_m, 0.1 * o.aero_thrust_scale_std]
            + [o.aero_push_walk_mps2] * 3
        )
        self.q_rate = walk**2
        self.out = np.r_[push, np.zeros(3)]

    @property
    def d_acc(self) -> np.ndarray:
        """World-frame acceleration the thrust does not explain, m/s^2."""
        return self.out[0:3]

    @property
    def d_aero(self) -> np.ndarray:
        """Its velocity-dependent (aerodynamic) part, m/s^2."""
        return self.out[3:6]

    @property
    def d_tau(self) -> np.ndarray:
        return self.state[3:6]

    @property
    def thrust_scale(self) -> float:
        """The thrust-scale error (0 without adaptation)."""
        return float(self.theta[3]) if self.o.adapt_aero else 0.0

    def update(
        self,
        dt: float,
        q: np.ndarray,
        vel: np.ndarray,
        accel_b: np.ndarray,
        rate_b: np.ndarray,
        rotors: np.ndarray,
        ell: float,
    ) -> None:
        if not self._started:
            eskf.observer_init(self.state, rate_b, rotors, ell, self.c)
            self._started = True
        o = self.o
        eskf.observer_update(
            self.state,
            dt,
            q,
            vel,
            accel_b,
            rate_b,
            rotors,
            ell,
            self.c,
            o.accel_disturbance_tau_s,
            self._wn,
            o.torque_disturbance_tau_s,
        )
        v = self.v
        if o.adapt_aero:
            thrust = v.thrust_coeff_n_per_radps2 * float(rotors @ rotors)
            aero.aero_update(
                self.theta,
                self.cov,
                self.out,
                dt,
                q,
                vel,
                accel_b,
                thrust,
                float(rotors.mean()) / v.hover_rotor_speed_radps,
                v.mass_kg,
                v.drag_quadratic_per_m,
                self.q_rate,
                o.aero_residual_std_mps2**2,
            )
        else:  # the vehicle's model now plus the low-passed rest
            lift = v.translational_lift_n_per_mps2 / v.mass_kg
            model = aero.model_acceleration(q, vel, v.drag_coeff_per_s, v.drag_quadratic_per_m, lift)
            self.out[3:6] = model
            self.out[0:3] = model + self.state[0:3]


class TruthEstimator:
    """``ideal`` sensors: the true state, and the disturbance observers on perfect measurements.

    ``initial_disturbance_mps2`` (3,), optional: the acceleration-disturbance estimate at the
    start (world frame; default zero), e.g. what a hover before the lap measured.
    """

    def __init__(
        self, vehicle: VehicleParams, options: EstimatorOptions | None = None, *, initial_disturbance_mps2=None
    ):
        self.options = options or EstimatorOptions()
        self._obs = _Observers(vehicle, self.options, initial_disturbance_mps2)
        self._acc = np.zeros(3)
        self._rate = np.zeros(3)
        self._rot = np.zeros(4)
        self._n = 0
        self._state: PlantState | None = None
        self._last_t: float | None = None
        self.nis: list[float] = []

    def push(
        self,
        time_s: float,
        imu: np.ndarray | None,
        poses: list[PoseMeasurement],
        arm_length_m: float,
        servo_angle_rad: float,
        rotor_speed_radps: np.ndarray,
        truth: PlantState | None,
    ) -> None:
        """One simulator step of measurements (``truth`` is what the ideal sensor reads)."""
        self._state = truth
        if imu is not None:
            self._rate += imu[:3]
            self._acc += imu[3:]
            self._rot += rotor_speed_radps
            self._n += 1

    def estimate(self, time_s: float) -> StateEstimate:
        """The estimate now (the true state plus the disturbance estimates)."""
        s = self._state
        assert s is not None
        if self._n:
            dt = time_s - self._last_t if self._last_t is not None else self._n * 1e-3
            self._obs.update(
                max(dt, 1e-4),
                s.quaternion_wxyz,
                s.velocity_mps,
                self._acc / self._n,
                self._rate / self._n,
                self._rot / self._n,  # over the same samples as the IMU's
                s.arm_length_m,
            )
            self._acc[:] = 0.0
            self._rate[:] = 0.0
            self._rot[:] = 0.0
            self._n = 0
        self._last_t = time_s
        return StateEstimate(
            time_s,
            s.position_m,
            s.velocity_mps,
            s.quaternion_wxyz,
            s.body_rate_radps,
            s.arm_length_m,
            s.arm_rate_mps,
            s.servo_angle_rad,
            s.rotor_speed_radps,
            self._obs.d_acc.copy(),
            self._obs.d_tau.copy(),
            None,
            self._obs.d_aero.copy(),
            self._obs.theta.copy(),
            self._obs.thrust_scale,
        )


class StateEstimator:
    """INS error-state Kalman filter with delayed pose updates, arm filter and disturbance
    observers (module docstring).

    Parameters
    ----------
    vehicle : VehicleParams
        The controller's model of the vehicle.
    suite : SensorSuite
        The sensors' noise figures (the filter's noise model).
    dt_s : float
        Simulator (IMU) step.
    initial : PlantState
        The known start (a flight starts from rest at the plan's start, plus the sensors' error).
    rng : numpy.random.Generator
        Draws the initial estimation error (one pose fix).
    options : EstimatorOptions, optional
    initial_disturbance_mps2 : (3,) array, optional
        The acceleration-disturbance estimate at the start (world frame; default zero): a lap
        that continues a hover starts from what the hover measured.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        suite: SensorSuite,
        dt_s: float,
        initial: PlantState,
        rng: np.random.Generator,
        options: EstimatorOptions | None = None,
        *,
        initial_disturbance_mps2=None,
    ):
        self.v = vehicle
        self.o = o = options or EstimatorOptions()
        self.dt = float(dt_s)
        imu, pose = suite.imu, suite.pose
        self.noise = np.array(
            [
                max(imu.gyro_noise_radps, 1e-5),
                max(imu.accel_noise_mps2, 1e-4),
                max(imu.gyro_bias_walk_radps_per_sqrt_s, 1e-7),
                max(imu.accel_bias_walk_mps2_per_sqrt_s, 1e-6),
            ]
        )
        sp, sa = max(pose.position_noise_m, 1e-4), max(math.radians(pose.attitude_noise_deg), 1e-4)
        self.r_diag = np.array([sp * sp] * 3 + [sa * sa] * 3)
        size = int(round(pose.latency_s / dt_s)) + int(round(1.0 / (pose.rate_hz * dt_s))) + o.history
        self.hx = np.zeros((size, eskf.NX))
        self.hp = np.zeros((size, eskf.NE, eskf.NE))
        self.himu = np.zeros((size, 6))
        self.hstep = np.full(size, -(10**9), dtype=np.int64)
        x0 = np.zeros(eskf.NX)
        x0[0:3] = initial.position_m + rng.normal(0.0, sp, 3)
        x0[3:6] = initial.velocity_mps
        e = rng.normal(0.0, sa, 3)
        q = np.empty(4)
        eskf._qmul_exp(np.asarray(initial.quaternion_wxyz, float), e, q)
        x0[6:10] = q
        p0 = np.zeros(eskf.NE)
        p0[0:3] = sp * sp
        p0[3:6] = o.initial_velocity_std_mps**2
        p0[6:9] = sa * sa
        p0[9:12] = max(imu.accel_bias_init_mps2, 1e-3) ** 2
        p0[12:15] = max(imu.gyro_bias_init_radps, 1e-4) ** 2
        self.head = 0
        self.hx[0] = x0
        self.hp[0] = np.diag(p0)
        self.hstep[0] = 0
        self._imu = np.zeros((64, 6))
        self._has_imu = np.zeros(64, dtype=np.bool_)
        self._steps = np.zeros(64, dtype=np.int64)
        self._enc = np.zeros((64, 2))
        self._rot = np.zeros((64, 4))
        self._rotors_n = 0
        self._n = 0
        self._poses: list[PoseMeasurement] = []
        self._step = 0
        self.nis: list[float] = []
        self.rejected = 0
        # arm filter: x = [l, l'] with eq. (4) discretised exactly (servo angle held over a step)
        self._arm = vehicle.arm
        self._arm_x = np.array([initial.arm_length_m, initial.arm_rate_mps])
        self._arm_p = np.diag([suite.arm_length_noise_m**2 + 1e-8, 1e-4])
        self._arm_r = max(suite.arm_length_noise_m, 1e-5) ** 2
        if self._arm is not None:
            from scipy.linalg import expm

            d = self._arm.dynamics
            m = np.zeros((4, 4))
            m[0, 1] = 1.0
            m[1, :] = [d.b_per_s2, d.a_per_s, d.c_m_per_rad_s2, d.d_m_per_s2]
            e4 = expm(m * dt_s)
            self._arm_phi, self._arm_u = e4[:2, :2], e4[:2, 2:]
            g = np.array([0.5 * dt_s * dt_s, dt_s])
            self._arm_q = np.outer(g, g) * o.arm_accel_std_mps2**2
        else:
            self._arm_phi = self._arm_u = self._arm_q = np.zeros((2, 2))
        self._servo = float(initial.servo_angle_rad)
        self._rot_sum = np.zeros(4)
        self._acc_sum = np.zeros(3)
        self._rate_sum = np.zeros(3)
        self._nsum = 0
        self._obs = _Observers(vehicle, o, initial_disturbance_mps2)
        self._last_t: float | None = None

    # ------------------------------------------------------------------ input
    def push(
        self,
        time_s: float,
        imu: np.ndarray | None,
        poses: list[PoseMeasurement],
        arm_length_m: float,
        servo_angle_rad: float,
        rotor_speed_radps: np.ndarray,
        truth: PlantState | None = None,
    ) -> None:
        """One simulator step of measurements (``truth`` is ignored: the filter never reads it)."""
        n = self._n
        if n == self._imu.shape[0]:
            self._flush()
            n = 0
        if imu is not None:
            self._step += 1
            self._imu[n] = imu
        self._has_imu[n] = imu is not None
        self._steps[n] = self._step
        self._enc[n, 0] = arm_length_m
        self._enc[n, 1] = servo_angle_rad
        self._rot[n] = rotor_speed_radps
        self._n = n + 1
        if poses:
            self._poses.extend(poses)

    def _flush(self) -> None:
        n = self._n
        if n:
            sel = self._has_imu[:n]
            imu, steps = self._imu[:n][sel], self._steps[:n][sel]
            if imu.shape[0]:
                self.head = eskf.run_batch(
                    self.hx, self.hp, self.himu, self.hstep, self.head, imu, steps, self.dt, GRAVITY_MPS2, self.noise
                )
                self._acc_sum += imu[:, 3:].sum(axis=0)
                self._rate_sum += imu[:, :3].sum(axis=0)
                self._nsum += imu.shape[0]
            self._rot_sum += self._rot[:n].sum(axis=0)
            self._rotors_n += n
            if self._arm is not None:
                eskf.arm_filter(
                    self._arm_x, self._arm_p, self._enc[:n], self._arm_phi, self._arm_u, self._arm_q, self._arm_r
                )
            else:
                self._arm_x[0], self._arm_x[1] = self._enc[n - 1, 0], 0.0
            self._servo = float(self._enc[n - 1, 1])
            self._n = 0
        for m in self._poses:
            stamp = int(round(m.stamp_s / self.dt)) if self.o.compensate_latency else self._step
            nis = eskf.delayed_update(
                self.hx,
                self.hp,
                self.himu,
                self.hstep,
                self.head,
                stamp,
                np.asarray(m.position_m, float),
                np.asarray(m.quaternion_wxyz, float),
                self.r_diag,
                self.o.gate_nis,
                self.dt,
                GRAVITY_MPS2,
                self.noise,
            )
            if nis < 0:
                self.rejected += 1
            if np.isfinite(nis):
                self.nis.append(abs(float(nis)))
        self._poses.clear()

    # ------------------------------------------------------------------ output
    def estimate(self, time_s: float) -> StateEstimate:
        """Process what was pushed and return the estimate now."""
        self._flush()
        x = self.hx[self.head]
        q = x[6:10].copy()
        bg = x[13:16]
        n = max(self._nsum, 1)
        rate = self._rate_sum / n - bg
        acc = self._acc_sum / n - x[10:13]
        rotors = self._rot_sum / max(self._rotors_n, 1)
        if self._nsum:
            dt = time_s - self._last_t if self._last_t is not None else self._nsum * self.dt
            self._obs.update(max(dt, 1e-4), q, x[3:6], acc, rate, rotors, float(self._arm_x[0]))
        self._last_t = time_s
        self._acc_sum[:] = 0.0
        self._rate_sum[:] = 0.0
        self._rot_sum[:] = 0.0
        self._nsum = 0
        self._rotors_n = 0
        return StateEstimate(
            time_s,
            x[0:3].copy(),
            x[3:6].copy(),
            q,
            rate,
            float(self._arm_x[0]),
            float(self._arm_x[1]),
            self._servo,
            rotors,
            self._obs.d_acc.copy(),
            self._obs.d_tau.copy(),
            np.sqrt(np.maximum(np.diag(self.hp[self.head]), 0.0)),
            self._obs.d_aero.copy(),
            self._obs.theta.copy(),
            self._obs.thrust_scale,
        )

    def covariance(self) -> np.ndarray:
        """The error-state covariance now (15, 15)."""
        self._flush()
        return self.hp[self.head].copy()

    def nominal(self) -> np.ndarray:
        """The nominal state now (16,): p, v, q, b_a, b_g."""
        self._flush()
        return self.hx[self.head].copy()
