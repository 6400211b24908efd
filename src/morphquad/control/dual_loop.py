"""Dual-loop MPC (paper Fig. 1a, Sec. II.C, IV.C): outer position MPC -> (T, phi, theta); inner
attitude MPC -> tau and arm-length MPC -> servo angle; allocation with the current arm length.

The controller is called by the simulator every plant step and runs each loop at its own rate,
holding its outputs in between.  It never raises mid-flight: a failed QP falls back to the
projected unconstrained move and is counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from morphquad.control.loops import ArmLoop, InnerLoop, OuterLoop
from morphquad.control.reference import TrackingReference
from morphquad.model.allocation import allocate, wrench_from_rotor_speeds
from morphquad.model.dynamics import PlantState
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_euler_zyx
from morphquad.sim.simulator import ActuatorCommand


@dataclass(frozen=True, kw_only=True)
class ControllerOptions:
    """Options of :class:`DualLoopController` (defaults documented; unknown keywords raise).

    Parameters
    ----------
    kind : str
        ``"paper"``: small-angle outer model, constant reference r(k) over the horizon (eq. 6's
        R_s), median filter on the outer outputs.  ``"improved"``: acceleration outer model with
        exact thrust-vector inversion, planned reference over the horizon (preview) for all loops.
    outer_rate_hz, inner_rate_hz : float
        Loop rates (defaults 50 and 250 Hz; SPEC-NOTES: 50-100 and 200-500 Hz).
    outer_ny, outer_nu : int
        Outer horizons (paper: 20 and 3).
    inner_ny, inner_nu, arm_ny, arm_nu : int
        Inner and arm horizons (defaults 25/3 and 10/2).
    tilt_max_rad : float
        |phi|, |theta| bound (paper: pi/5).
    thrust_max_factor : float
        Total thrust <= factor * m g (paper: 2).
    change_fraction : float
        Per-step change <= this fraction of each bound (paper: 0.6).
    median_window : int or None
        Median filter length on the outer outputs (None: 3 for paper, 1 = off for improved).
    preview : bool or None
        Planned reference over the horizon (None: False for paper, True for improved).
    torque_reserve : float
        Fraction of the per-rotor thrust range kept for the attitude loop: the total-thrust command
        is clipped to ``4 (f_min + r) .. 4 (f_max - r)``, ``r = torque_reserve (f_max - f_min)``
        (default 0.02, below the 5 % rotor margin of a trackable plan), so that the torque bounds never
        collapse to zero at the rotor floor or ceiling.
    inner_rate_weights : tuple or None
        Torque-increment weights (None: 1.0 for paper, 0.01 for improved).
    inner_motor_lag : bool or None
        Model the motor lag in the inner loop, with the torque state from the measured rotor
        speeds (None: False for paper, True for improved).
    """

    kind: str = "improved"
    outer_rate_hz: float = 50.0
    inner_rate_hz: float = 250.0
    outer_ny: int = 20
    outer_nu: int = 3
    inner_ny: int = 25
    inner_nu: int = 3
    arm_ny: int = 10
    arm_nu: int = 2
    tilt_max_rad: float = np.pi / 5
    thrust_max_factor: float = 2.0
    change_fraction: float = 0.6
    outer_position_weight: float = 1.0
    outer_velocity_weight: float = 0.05
    outer_rate_weights: tuple[float, float, float] | None = None
    inner_attitude_weight: float = 1.0
    inner_rate_weights: tuple[float, float, float] | None = None
    inner_motor_lag: bool | None = None
    arm_weight: float = 1.0
    arm_rate_weight: float = 1e-4
    median_window: int | None = None
    preview: bool | None = None
    torque_reserve: float = 0.02

    def __post_init__(self) -> None:
        if self.kind not in ("paper", "improved"):
            raise ValueError(f"kind must be 'paper' or 'improved', got {self.kind!r}")
        if not (self.inner_rate_hz >= self.outer_rate_hz > 0):
            raise ValueError("need inner_rate_hz >= outer_rate_hz > 0")

    @property
    def uses_preview(self) -> bool:
        """Effective preview flag."""
        return (self.kind == "improved") if self.preview is None else bool(self.preview)

    @property
    def effective_median_window(self) -> int:
        """Effective median-filter length."""
        return (3 if self.kind == "paper" else 1) if self.median_window is None else int(self.median_window)


@dataclass
class ControllerTrace:
    """What the controller did (appended during flight; arrays via :meth:`arrays`)."""

    outer_time_s: list = field(default_factory=list)
    outer_raw: list = field(default_factory=list)        # roll, pitch, thrust before the filter
    outer_filtered: list = field(default_factory=list)   # after the median filter
    outer_us: list = field(default_factory=list)
    inner_time_s: list = field(default_factory=list)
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
    """

    def __init__(self, params: VehicleParams, trajectory, options: ControllerOptions | None = None):
        self.params = params
        self.options = opts = options or ControllerOptions()
        self.dt_in = 1.0 / opts.inner_rate_hz
        self.dt_out = 1.0 / opts.outer_rate_hz
        self.ratio = max(1, int(round(opts.inner_rate_hz / opts.outer_rate_hz)))
        self.ref = TrackingReference.from_trajectory(params, trajectory, self.dt_in)
        thrust_max = opts.thrust_max_factor * params.weight_n
        rate_w = opts.outer_rate_weights
        if rate_w is None:
            rate_w = (3000.0, 3000.0, 10.0) if opts.kind == "paper" else (0.3, 0.3, 0.3)
        self.outer = OuterLoop(params, kind=opts.kind, dt_s=self.dt_out, ny=opts.outer_ny, nu=opts.outer_nu,
                               tilt_max_rad=opts.tilt_max_rad, thrust_max_n=thrust_max,
                               change_fraction=opts.change_fraction, position_weight=opts.outer_position_weight,
                               velocity_weight=opts.outer_velocity_weight, rate_weights=np.asarray(rate_w),
                               median_window=opts.effective_median_window)
        improved = opts.kind == "improved"
        lag = improved if opts.inner_motor_lag is None else opts.inner_motor_lag
        in_w = opts.inner_rate_weights or ((1e-2,) * 3 if improved else (1.0,) * 3)
        self.inner = InnerLoop(params, dt_s=self.dt_in, ny=opts.inner_ny, nu=opts.inner_nu,
                               attitude_weight=np.full(3, opts.inner_attitude_weight), rate_weights=np.asarray(in_w),
                               change_fraction=opts.change_fraction,
                               motor_lag_s=params.motor_time_constant_s if lag else 0.0)
        self.arm = None if params.arm is None else ArmLoop(params, dt_s=self.dt_in, ny=opts.arm_ny, nu=opts.arm_nu,
                                                           weight=opts.arm_weight, rate_weight=opts.arm_rate_weight)
        self._zero6 = np.zeros(6)
        self._zero3 = np.zeros(3)
        reserve = opts.torque_reserve * (params.rotor_thrust_max_n - params.rotor_thrust_min_n)
        self._thrust_lo = 4.0 * (params.rotor_thrust_min_n + reserve)
        self._thrust_hi = 4.0 * (params.rotor_thrust_max_n - reserve)
        self._lead = int(round(params.motor_time_constant_s / self.dt_in)) if lag else 0
        self.trace = ControllerTrace()
        self._started = False
        self._next_outer = 0.0
        self._next_inner = 0.0
        self._inner_count = 0
        self._cmd = None
        self._outer_cmd = None

    # ------------------------------------------------------------------ helpers
    def _start(self, state: PlantState) -> None:
        r = self.ref
        k = 0
        if self.options.kind == "paper":
            u0 = np.array([r.attitude_rad[k, 0], r.attitude_rad[k, 1], r.thrust_n[k]])
            self.outer.reset(state.position_m, state.velocity_mps, u0)
        else:
            self.outer.reset(state.position_m - r.position_m[k], state.velocity_mps - r.velocity_mps[k], np.zeros(3),
                             r.acceleration_mps2[k])
        euler = quat_to_euler_zyx(state.quaternion_wxyz)
        self.inner.reset(euler, state.body_rate_radps, r.torque_nm[k], state.arm_length_m)
        if self.arm is not None:
            self.arm.reset(state.arm_length_m, state.arm_rate_mps, state.servo_angle_rad)
        self._thrust = float(r.thrust_n[k])
        self._att_des = r.attitude_rad[k].copy()
        self._att_offset = np.zeros(3)
        self._thrust_offset = 0.0
        self._servo = float(state.servo_angle_rad)
        self._started = True

    def _outer_step(self, t: float, state: PlantState) -> None:
        r, opts = self.ref, self.options
        k = r.index(t)
        ny = opts.outer_ny
        if opts.kind == "paper":
            ref = r.window(r.position_m, k, ny, self.ratio) if opts.uses_preview else r.position_m[k]
            cmd = self.outer.step(state.position_m, state.velocity_mps, ref)
        else:  # error to the plan, driven to zero; the plan's acceleration is the feed-forward
            cmd = self.outer.step(state.position_m - r.position_m[k], state.velocity_mps - r.velocity_mps[k],
                                  self._zero6, r.acceleration_mps2[k])
        self._outer_cmd = cmd
        self._thrust = cmd.thrust_n
        self._att_des = np.array([cmd.roll_rad, cmd.pitch_rad, 0.0])
        # offsets of the outer command from the plan's attitude and thrust, carried between outer
        # steps and over the inner preview (improved controller)
        self._att_offset = self._att_des - r.attitude_rad[k]
        self._thrust_offset = self._thrust - r.thrust_n[k]
        tr = self.trace
        tr.outer_time_s.append(t)
        tr.outer_raw.append(cmd.raw)
        tr.outer_filtered.append([cmd.roll_rad, cmd.pitch_rad, cmd.thrust_n])
        tr.fallbacks_outer += int(cmd.step.fallback)

    def _inner_step(self, t: float, state: PlantState) -> None:
        r, opts = self.ref, self.options
        k = r.index(t)
        euler = quat_to_euler_zyx(state.quaternion_wxyz)
        if opts.uses_preview:
            ref = r.window(r.attitude_rad, k, opts.inner_ny, 1) + self._att_offset
            ref[:, 2] = 0.0
            # the planned thrust one motor time constant ahead cancels the motor lag on T
            self._thrust = float(r.thrust_n[min(k + self._lead, r.thrust_n.size - 1)]) + self._thrust_offset
        else:
            ref = self._att_des
        # the torque the rotors give now: the motor-lag model's state (unused by the paper's model)
        torque_now = (wrench_from_rotor_speeds(self.params, state.rotor_speed_radps, state.arm_length_m)[1]
                      if self.inner.lag else self._zero3)
        thrust = min(max(self._thrust, self._thrust_lo), self._thrust_hi)
        st = self.inner.step(euler, state.body_rate_radps, torque_now, state.arm_length_m, thrust, ref)
        tau = st.u
        if self.arm is not None:
            arm_ref = r.window(r.arm_length_m, k, opts.arm_ny, 1)[:, None]
            ast = self.arm.step(state.arm_length_m, state.arm_rate_mps, arm_ref)
            self._servo = float(ast.u[0])
            self.trace.fallbacks_arm += int(ast.fallback)
        alloc = allocate(self.params, thrust, tau, state.arm_length_m)
        self._cmd = ActuatorCommand(alloc.rotor_speed_radps, self._servo)
        tr = self.trace
        tr.inner_time_s.append(t)
        tr.torque_nm.append(tau)
        tr.torque_bound_nm.append(self.inner.torque_bound.copy())
        tr.desired_attitude_rad.append(self._att_des.copy())
        tr.servo_cmd_rad.append(self._servo)
        tr.saturated.append(bool(alloc.saturated))
        tr.fallbacks_inner += int(st.fallback)

    # ------------------------------------------------------------------ the controller
    def __call__(self, time_s: float, state: PlantState) -> ActuatorCommand:
        """Command for the plant step starting at ``time_s``."""
        if not self._started:
            self._start(state)
        eps = 1e-9
        if time_s + eps >= self._next_inner:
            t0 = time.perf_counter()
            if self._inner_count % self.ratio == 0:
                self._outer_step(time_s, state)
                self.trace.outer_us.append(1e6 * (time.perf_counter() - t0))
            t1 = time.perf_counter()
            self._inner_step(time_s, state)
            self.trace.inner_us.append(1e6 * (time.perf_counter() - t1))
            self._inner_count += 1
            self._next_inner += self.dt_in
        return self._cmd
