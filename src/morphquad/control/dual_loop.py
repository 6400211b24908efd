"""Dual-loop MPC (paper Fig. 1a, Sec. II.C, IV.C): outer position MPC -> (T, phi, theta); inner
attitude MPC -> tau and arm-length MPC -> servo angle; allocation with the current arm length.

The controller reads a :class:`~morphquad.estimation.estimator.StateEstimate`, never the true
state (with ``ideal`` sensors the estimate *is* the true state).  It is stepped at the inner-loop
rate (:meth:`DualLoopController.due` says when) and runs the outer loop every few inner steps,
holding its outputs in between.  It never raises mid-flight: a failed QP falls back to the
projected unconstrained move and is counted.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from morphquad.control.attitude import attitude_from_thrust, local_attitude_error, relative_quaternion
from morphquad.control.loops import ArmLoop, InnerLoop, OuterLoop
from morphquad.control.options import ControllerOptions, ControllerSettings
from morphquad.control.progress import ProgressClock, ProgressLimits
from morphquad.control.reference import TrackingReference
from morphquad.errors import OptionsError
from morphquad.estimation.estimator import StateEstimate
from morphquad.flatness.map import FlatnessOptions
from morphquad.model.allocation import allocate, wrench_from_rotor_speeds
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_euler_zyx
from morphquad.sim.simulator import ActuatorCommand

T = TypeVar("T")

__all__ = ["ControllerOptions", "ControllerSettings", "ControllerTrace", "DualLoopController"]


@dataclass
class ControllerTrace:
    """What the controller did (appended during flight; arrays via :meth:`arrays`)."""

    outer_time_s: list = field(default_factory=list)
    outer_raw: list = field(default_factory=list)  # roll, pitch, thrust before the filter
    outer_filtered: list = field(default_factory=list)  # after the median filter
    outer_us: list = field(default_factory=list)
    inner_time_s: list = field(default_factory=list)
    reference_time_s: list = field(default_factory=list)  # the reference's clock at each inner step
    torque_nm: list = field(default_factory=list)
    torque_bound_nm: list = field(default_factory=list)
    desired_attitude_rad: list = field(default_factory=list)
    servo_cmd_rad: list = field(default_factory=list)
    saturated: list = field(default_factory=list)
    inner_us: list = field(default_factory=list)
    fallbacks_outer: int = 0
    fallbacks_inner: int = 0
    fallbacks_arm: int = 0

    def arrays(self) -> dict[str, np.ndarray]:
        """The lists as arrays (time-major)."""
        return {k: np.asarray(v) for k, v in self.__dict__.items() if isinstance(v, list)}

    @property
    def qp_fallbacks(self) -> int:
        """Fallbacks over all loops."""
        return self.fallbacks_outer + self.fallbacks_inner + self.fallbacks_arm


class DualLoopController:
    """Fly a planned trajectory (anything with ``duration_s`` and ``sample(t)``).

    Parameters
    ----------
    params : VehicleParams
        The controller's model of the vehicle.
    trajectory : PolyTrajectory or FlatTrajectory
    options : ControllerOptions, optional
    flatness : FlatnessOptions, optional
        The flatness map the plan was made with (``PlanResult.flatness``).
    gate_times_s : sequence of float
        The plan's gate pass times (the improved outer loop weighs its error there).

    Call :meth:`step` with the current estimate whenever :meth:`due` is true (every inner-loop
    period); it returns the actuator command to hold until the next call.  The improved
    controller's attitude reference is the plan's attitude with its thrust axis moved to the
    thrust vector the outer loop asks for (:mod:`morphquad.control.attitude`); the paper's is
    the yaw-0 roll and pitch of its outer loop.
    """

    def __init__(
        self,
        params: VehicleParams,
        trajectory,
        options: ControllerOptions | None = None,
        flatness: FlatnessOptions | None = None,
        gate_times_s=(),
    ):
        self.params = params
        self.options = options or ControllerOptions()
        self.settings = s = self.options.resolve(params)
        self.dt_in = 1.0 / s.inner_rate_hz
        self.dt_out = 1.0 / s.outer_rate_hz
        self.ratio = max(1, int(round(s.inner_rate_hz / s.outer_rate_hz)))
        self._ref = TrackingReference.from_trajectory(params, trajectory, self.dt_in, flatness=flatness)
        improved = s.improved
        self._thrust_lo = s.thrust_command_min_n
        self._thrust_hi = s.thrust_command_max_n
        self.outer = OuterLoop(
            params,
            kind=s.kind,
            dt_s=self.dt_out,
            ny=s.outer_ny,
            nu=s.outer_nu,
            tilt_max_rad=s.tilt_max_rad,
            thrust_max_n=s.thrust_max_n,
            thrust_min_n=self._thrust_lo if improved else 0.0,
            change_fraction=s.change_fraction,
            position_weight=s.outer_position_weight,
            velocity_weight=s.outer_velocity_weight,
            rate_weights=np.asarray(s.outer_rate_weights),
            median_window=s.median_window,
        )
        lag = s.inner_motor_lag
        span = params.rotor_thrust_max_n - params.rotor_thrust_min_n
        self._span = span
        att_w = np.full(3, s.inner_attitude_weight)
        if improved:
            att_w[2] *= s.inner_yaw_weight
        self.inner = InnerLoop(
            params,
            dt_s=self.dt_in,
            ny=s.inner_ny,
            nu=s.inner_nu,
            attitude_weight=att_w,
            rate_weights=np.asarray(s.inner_rate_weights),
            change_fraction=s.change_fraction,
            motor_lag_s=params.motor_time_constant_s if lag else 0.0,
            incremental=not improved,
            collective_shift_n=(
                (s.collective_shift_up * span, s.collective_shift_down * span)
                if s.allocation_priority == "torque"
                else (0.0, 0.0)
            ),
        )
        self.arm = (
            None
            if params.arm is None
            else ArmLoop(
                params,
                dt_s=self.dt_in,
                ny=s.arm_ny,
                nu=s.arm_nu,
                weight=s.arm_weight,
                rate_weight=s.arm_rate_weight,
            )
        )
        self._zero6 = np.zeros(6)
        self._zero3 = np.zeros(3)
        self._lead = int(round(params.motor_time_constant_s / self.dt_in)) if lag else 0
        self._reject = s.disturbance_rejection
        self._priority = s.allocation_priority
        self._gates = np.asarray(gate_times_s, dtype=float) if improved and s.gate_weight > 1 else np.zeros(0)
        self._horizon = (np.arange(s.outer_ny) + 1) * self.dt_out
        self._window = np.arange(s.inner_ny + 1)
        self.clock = ProgressClock(
            self.ref,
            params,
            ProgressLimits(
                sigma_min=s.time_scale_min if s.time_scaling else 1.0,
                lag_tolerance_m=s.lag_tolerance_m,
                lag_gain_per_m=s.lag_gain_per_m if s.time_scaling else 0.0,
                rate_per_s=s.time_scale_rate_per_s,
                rate_accel_mps2=s.time_scale_accel_mps2,
                thrust_min_n=self._thrust_lo,
                thrust_max_n=min(s.thrust_max_n, self._thrust_hi - 4.0 * s.time_scale_reserve * span),
                tilt_max_rad=s.tilt_max_rad,
                rotor_min_n=0.25 * self._thrust_lo,
                rotor_max_n=0.25 * self._thrust_hi - s.time_scale_reserve * span,
            ),
        )
        self.trace = ControllerTrace()
        self._started = False
        self._next_inner = 0.0
        self._inner_count = 0
        self._cmd: ActuatorCommand | None = None
        self._outer_cmd: Any = None

    # ------------------------------------------------------------------ helpers
    def _start(self, est: StateEstimate) -> None:
        r = self.ref
        k = 0
        if not self.settings.improved:
            u0 = np.array([r.attitude_rad[k, 0], r.attitude_rad[k, 1], r.thrust_n[k]])
            self.outer.reset(est.position_m, est.velocity_mps, u0)
        else:
            self.outer.reset(
                est.position_m - r.position_m[k],
                est.velocity_mps - r.velocity_mps[k],
                np.zeros(3),
                r.acceleration_mps2[k],
            )
        euler = quat_to_euler_zyx(est.quaternion_wxyz)
        self.inner.reset(euler, est.body_rate_radps, r.torque_nm[k], est.arm_length_m)
        if self.arm is not None:
            self.arm.reset(est.arm_length_m, est.arm_rate_mps, est.servo_angle_rad)
        self._thrust = float(r.thrust_n[k])
        self._att_des = r.attitude_rad[k].copy()
        self._att_offset = np.zeros(3)
        self._thrust_offset = 0.0
        self._thrust_shift = np.zeros(3)
        self._q_des = np.array([1.0, 0.0, 0.0, 0.0])
        self._servo = float(est.servo_angle_rad)
        self._started = True

    def _outer_step(self, t: float, est: StateEstimate) -> None:
        r, s = self.ref, self.settings
        k = r.index(t)
        if not s.improved:
            ref = r.window(r.position_m, k, s.outer_ny, self.ratio) if s.preview else r.position_m[k]
            cmd = self.outer.step(est.position_m, est.velocity_mps, ref)
            self._thrust = cmd.thrust_n * self._thrust_gain(est)
            self._att_des = np.array([cmd.roll_rad, cmd.pitch_rad, 0.0])
            # offsets of the outer command from the plan's attitude and thrust, carried between
            # outer steps and over the inner preview (with ``preview``)
            self._att_offset = self._att_des - r.attitude_rad[k]
            self._thrust_offset = self._thrust - r.thrust_n[k]
        else:  # error to the plan at the reference's clock, driven to zero; its acceleration is the feed-forward
            clk = self.clock
            if s.time_scaling:
                clk.update(est, self.dt_out)
            k = r.index(clk.tau)
            sig, sig_dot = clk.sigma, clk.sigma_dot
            if self._gates.size:
                self.outer.mpc.set_output_weights(self._weights(clk.tau, sig))
            ff = sig * sig * r.acceleration_mps2[k] + sig_dot * r.velocity_mps[k]
            if self._reject:  # what the thrust does not explain: aerodynamics, pushes, model errors
                ff = ff - est.accel_disturbance_mps2
                if not s.drag_feed_forward and est.aero_accel_mps2 is not None:
                    ff += est.aero_accel_mps2
            cmd = self.outer.step(
                est.position_m - r.position_m[k], est.velocity_mps - sig * r.velocity_mps[k], self._zero6, ff
            )
            # the thrust vector asked for, as a shift of the plan's, held over the inner preview
            tv = cmd.thrust_vector_mps2
            assert tv is not None
            self._thrust_shift = tv - r.thrust_vector(k, sig, sig_dot)
            self._thrust = cmd.thrust_n * self._thrust_gain(est)
        self._outer_cmd = cmd
        tr = self.trace
        tr.outer_time_s.append(t)
        tr.outer_raw.append(cmd.raw)
        tr.outer_filtered.append([cmd.roll_rad, cmd.pitch_rad, cmd.thrust_n])
        tr.fallbacks_outer += int(cmd.step.fallback)

    def _thrust_gain(self, est: StateEstimate) -> float:
        """The estimator's thrust-scale error taken out of the thrust command (disturbance
        rejection on; the scale kept within +-50 %)."""
        if not self._reject:
            return 1.0
        return 1.0 / (1.0 + min(max(est.thrust_scale, -0.5), 0.5))

    def _weights(self, tau: float, sigma: float):
        """Per-step output weight factors of the outer horizon, the gate emphasis (None when
        no gate is near); ``tau`` the reference time, ``sigma`` its rate."""
        ahead = tau + sigma * self._horizon
        d = np.abs(ahead[:, None] - self._gates[None, :]).min(axis=1)
        bump = np.exp(-0.5 * (d / self.settings.gate_window_s) ** 2)
        if bump.max() < 1e-3:
            return None
        f = np.full((self._horizon.size, 6), 1.0)
        f[:, :3] = 1.0 + (self.settings.gate_weight - 1.0) * bump[:, None]
        return f

    def _attitude_reference(self, k: int, est: StateEstimate) -> tuple[np.ndarray, np.ndarray]:
        """Improved controller: the attitude now and over the inner horizon in local coordinates
        around the desired attitude now (:mod:`morphquad.control.attitude`), ``(3,)`` and
        ``(ny, 3)``; sets the collective from the thrust vector one motor time constant ahead."""
        r, clk = self.ref, self.clock
        last = r.time_s.size - 1
        sig, sig_dot = clk.sigma, clk.sigma_dot
        idx = np.minimum(k + np.rint(sig * self._window).astype(int), last)
        wanted = r.thrust_vector(idx, sig, sig_dot) + self._thrust_shift
        q_des = attitude_from_thrust(wanted, r.yaw_rad[idx])
        now = local_attitude_error(relative_quaternion(q_des[0], est.quaternion_wxyz))
        ahead = local_attitude_error(relative_quaternion(q_des[0], q_des[1:]))
        lead = r.thrust_vector(min(k + int(round(sig * self._lead)), last), sig, sig_dot) + self._thrust_shift
        self._thrust = self.params.mass_kg * float(np.linalg.norm(lead)) * self._thrust_gain(est)
        self._q_des = q_des[0]
        return now, ahead

    def _inner_step(self, t: float, est: StateEstimate) -> None:
        r, s = self.ref, self.settings
        k = r.index(self.clock.tau if s.improved else t)
        if s.improved:
            attitude, ref = self._attitude_reference(k, est)
        else:
            attitude = quat_to_euler_zyx(est.quaternion_wxyz)
            if s.preview:
                ref = r.window(r.attitude_rad, k, s.inner_ny, 1) + self._att_offset
                ref[:, 2] = 0.0
                # the planned thrust one motor time constant ahead cancels the motor lag on T
                self._thrust = float(r.thrust_n[min(k + self._lead, r.thrust_n.size - 1)]) + self._thrust_offset
            else:
                ref = self._att_des
        # the torque the rotors give now: the motor-lag model's state (unused by the paper's model)
        torque_now = (
            wrench_from_rotor_speeds(self.params, est.rotor_speed_radps, est.arm_length_m)[1]
            if self.inner.lag
            else self._zero3
        )
        thrust = min(max(self._thrust, self._thrust_lo), self._thrust_hi)
        if s.improved:  # the attitude first: the further the thrust axis is off, the more the collective may rise
            up = s.collective_shift_up + s.collective_shift_per_rad * float(np.hypot(attitude[0], attitude[1]))
            self.inner.collective_shift_n = (min(up, 0.5) * self._span, s.collective_shift_down * self._span)
        st = self.inner.step(
            attitude,
            est.body_rate_radps,
            torque_now,
            est.arm_length_m,
            thrust,
            ref,
            est.torque_disturbance_nm if self._reject else None,
        )
        tau = st.u
        self._arm_step(k, est)
        alloc = allocate(self.params, thrust, tau, est.arm_length_m, self._priority)
        self._cmd = ActuatorCommand(alloc.rotor_speed_radps, self._servo)
        tr = self.trace
        tr.inner_time_s.append(t)
        tr.reference_time_s.append(self.clock.tau if s.improved else t)
        tr.torque_nm.append(tau)
        tr.torque_bound_nm.append(self.inner.torque_bound.copy())
        tr.desired_attitude_rad.append(quat_to_euler_zyx(self._q_des) if s.improved else self._att_des.copy())
        tr.servo_cmd_rad.append(self._servo)
        tr.saturated.append(bool(alloc.saturated))
        tr.fallbacks_inner += int(st.fallback)

    def _arm_step(self, k: int, est: StateEstimate) -> None:
        """The arm-length loop on the reference from sample ``k`` (read at the reference clock's
        pace): the servo command to hold."""
        if self.arm is not None:
            r, ny = self.ref, self.settings.arm_ny
            if self.clock.sigma == 1.0:
                arm_ref = r.window(r.arm_length_m, k, ny, 1)[:, None]
            else:
                steps = np.rint(self.clock.sigma * np.arange(1, ny + 1)).astype(int)
                arm_ref = r.arm_length_m[np.minimum(k + steps, r.time_s.size - 1)][:, None]
            ast = self.arm.step(est.arm_length_m, est.arm_rate_mps, arm_ref)
            self._servo = float(ast.u[0])
            self.trace.fallbacks_arm += int(ast.fallback)

    # ------------------------------------------------------------------ the controller
    def due(self, time_s: float) -> bool:
        """True when :meth:`step` must run for the plant step starting at ``time_s``."""
        return self._cmd is None or time_s + 1e-9 >= self._next_inner

    def step(self, time_s: float, estimate: StateEstimate) -> ActuatorCommand:
        """Run the loops on ``estimate`` (the outer one every ``ratio`` inner steps): the
        estimate and the time in, the actuator command out."""
        self._period(time_s, estimate, lambda: self._inner_step(time_s, estimate))
        assert self._cmd is not None
        return self._cmd

    def _period(self, time_s: float, estimate: StateEstimate, inner: Callable[[], T]) -> T:
        """One inner-loop period: the outer step when due, then ``inner()`` (timed), then the
        counters and the reference clock move on; returns what ``inner`` returns."""
        if not self._started:
            self._start(estimate)
        t0 = time.perf_counter()
        if self._inner_count % self.ratio == 0:
            self._outer_step(time_s, estimate)
            self.trace.outer_us.append(1e6 * (time.perf_counter() - t0))
        t1 = time.perf_counter()
        out = inner()
        self.trace.inner_us.append(1e6 * (time.perf_counter() - t1))
        self._inner_count += 1
        self._next_inner += self.dt_in
        self.clock.advance(self.dt_in)
        return out

    @property
    def ref(self) -> TrackingReference:
        """The reference being flown (assigning one splices it in, :meth:`splice`)."""
        return self._ref

    @ref.setter
    def ref(self, reference: TrackingReference) -> None:
        self.splice(reference)

    def splice(self, reference: TrackingReference, gate_times_s=None) -> None:
        """Fly ``reference`` from now on (a replanned lap sampled on the same inner-loop grid and
        clock: its time 0 is the flight's start); ``gate_times_s`` replaces the gate pass times the
        improved outer loop weighs (None: kept).  Loop states and the held command carry on.
        Raises :class:`OptionsError` for a reference on another grid than ``dt_in``."""
        if not np.isclose(reference.dt_s, self.dt_in, rtol=0.0, atol=1e-12):
            raise OptionsError(
                f"splice: the reference's step {reference.dt_s} s is not the inner loop's {self.dt_in} s"
            )
        self._ref = reference
        self.clock.set_reference(reference)
        if gate_times_s is not None and self.settings.improved and self.settings.gate_weight > 1:
            self._gates = np.asarray(gate_times_s, dtype=float)

    @property
    def reference_time_s(self) -> float:
        """The reference's clock: the plan's time being flown now, s (the paper's controller and a
        flight at the plan's pace: the time since the start)."""
        return self.clock.tau

    @property
    def command(self) -> ActuatorCommand | None:
        """The command being held (None before the first step)."""
        return self._cmd
