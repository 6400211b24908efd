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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from morphquad.control.loops import ArmLoop, InnerLoop, OuterLoop
from morphquad.control.reference import TrackingReference, tilt_angles_at_yaw
from morphquad.errors import OptionsError
from morphquad.estimation.estimator import StateEstimate
from morphquad.flatness.map import FlatnessOptions
from morphquad.model.allocation import allocate, wrench_from_rotor_speeds
from morphquad.model.params import VehicleParams
from morphquad.model.rotation import quat_to_euler_zyx
from morphquad.sim.simulator import ActuatorCommand

KINDS = ("paper", "improved")

PAPER_OUTER_RATE_WEIGHTS = (30.0, 30.0, 1.0)
"""The paper's outer-loop increment weights K (not given in the paper): the lightest weights that
pass all three Fig. 2 gates; lighter ones make the small-angle loop diverge, heavier ones miss the
gate by lagging."""


@dataclass(frozen=True, kw_only=True)
class ControllerOptions:
    """Options of :class:`DualLoopController` (defaults documented; unknown keywords raise).

    Parameters
    ----------
    kind : str
        ``"paper"``: small-angle outer model, constant reference r(k) over the horizon (eq. 6's
        R_s), median filter on the outer outputs.  ``"improved"``: acceleration outer model with
        exact thrust-vector inversion, planned reference over the horizon (preview) for all loops,
        its roll/pitch references decomposed at the measured heading
        (:func:`~morphquad.control.reference.tilt_angles_at_yaw`), so that a heading error does
        not turn the thrust sideways.
    outer_rate_hz, inner_rate_hz : float
        Loop rates (defaults 50 and 250 Hz; SPEC-NOTES: 50-100 and 200-500 Hz).
    outer_ny, outer_nu : int
        Outer horizons (paper: 20 and 3).
    outer_position_weight, outer_velocity_weight : float or None, float
        Output weights of the outer MPC (position: None gives the paper's identity for paper and
        2 for improved, which takes out an initial offset twice as fast and still flies a plant 10 %
        lighter than its model; velocity 0.05, improved only).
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
        (default 0.01, below the 5 % rotor margin of a trackable plan), so that the torque bounds never
        collapse to zero at the rotor floor or ceiling.  The clip also takes descent authority away
        where there is least of it (a 1 % clip is 0.12 m/s^2 of the ~0.4 m/s^2 a lighter frame
        leaves), so the reserve is kept small.
    inner_rate_weights : tuple or None
        Torque-increment weights (None: 1.0 for paper, 0.01 for improved).
    inner_motor_lag : bool or None
        Model the motor lag in the inner loop, with the torque state from the measured rotor
        speeds (None: False for paper, True for improved).
    disturbance_rejection : bool or None
        Feed the estimator's acceleration and torque disturbances into the outer and inner loops
        (None: False for paper, True for improved).
    drag_feed_forward : bool or None
        Add the vehicle's modelled drag (linear and quadratic) to the outer command, so that the
        disturbance observer only has what the model misses (None: True for improved).
    allocation_priority : str or None
        ``"thrust"`` or ``"torque"`` (None: thrust for paper, torque for improved; see
        :func:`~morphquad.model.allocation.allocate`).
    collective_shift : float
        With the torque-priority allocation, the inner loop's roll/pitch torque bound assumes the
        collective may move by this fraction of the rotor-thrust range to carry the torque
        (default 0: a shift destabilises the outer loop at the rotor floor; kept as an option).
    gate_weight : float
        Improved controller: the outer MPC weighs its predicted position error at each gate's
        pass time by up to this factor (a Gaussian in time of width ``gate_window_s``), so the
        feedback spends its authority where the clearance is decided (default 10; 1 disables).
    gate_window_s : float
        Width of that emphasis (default 0.15 s).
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
    outer_position_weight: float | None = None
    outer_velocity_weight: float = 0.05
    outer_rate_weights: tuple[float, float, float] | None = None
    inner_attitude_weight: float = 1.0
    inner_rate_weights: tuple[float, float, float] | None = None
    inner_motor_lag: bool | None = None
    arm_weight: float = 1.0
    arm_rate_weight: float = 1e-4
    median_window: int | None = None
    preview: bool | None = None
    torque_reserve: float = 0.01
    disturbance_rejection: bool | None = None
    drag_feed_forward: bool | None = None
    allocation_priority: str | None = None
    collective_shift: float = 0.0
    gate_weight: float = 10.0
    gate_window_s: float = 0.15

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise OptionsError(f"controller kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if not (self.inner_rate_hz >= self.outer_rate_hz > 0):
            raise OptionsError(
                f"need inner_rate_hz >= outer_rate_hz > 0, got {self.inner_rate_hz}, {self.outer_rate_hz}"
            )
        if self.allocation_priority not in (None, "thrust", "torque"):
            raise OptionsError(f"allocation_priority must be 'thrust' or 'torque', got {self.allocation_priority!r}")
        if not 0 <= self.torque_reserve < 0.5:
            raise OptionsError(f"torque_reserve must be in [0, 0.5), got {self.torque_reserve}")
        if not (self.gate_weight >= 1 and self.gate_window_s > 0):
            raise OptionsError(
                f"need gate_weight >= 1 and gate_window_s > 0, got {self.gate_weight}, {self.gate_window_s}"
            )

    def _default(self, value, improved_value, paper_value):
        if value is not None:
            return value
        return improved_value if self.kind == "improved" else paper_value

    @property
    def rejects_disturbances(self) -> bool:
        """Effective disturbance-rejection flag."""
        return bool(self._default(self.disturbance_rejection, True, False))

    @property
    def effective_priority(self) -> str:
        """Effective allocation priority."""
        return str(self._default(self.allocation_priority, "torque", "thrust"))

    @property
    def uses_drag_feed_forward(self) -> bool:
        """Effective drag feed-forward flag."""
        return bool(self._default(self.drag_feed_forward, True, False))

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
    outer_raw: list = field(default_factory=list)  # roll, pitch, thrust before the filter
    outer_filtered: list = field(default_factory=list)  # after the median filter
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
    flatness : FlatnessOptions, optional
        The flatness map the plan was made with (``PlanResult.flatness``).

    Call :meth:`step` with the current estimate whenever :meth:`due` is true (every inner-loop
    period); it returns the actuator command to hold until the next call.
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
        self.options = opts = options or ControllerOptions()
        self.dt_in = 1.0 / opts.inner_rate_hz
        self.dt_out = 1.0 / opts.outer_rate_hz
        self.ratio = max(1, int(round(opts.inner_rate_hz / opts.outer_rate_hz)))
        self.ref = TrackingReference.from_trajectory(params, trajectory, self.dt_in, flatness=flatness)
        thrust_max = opts.thrust_max_factor * params.weight_n
        rate_w = opts.outer_rate_weights
        improved = opts.kind == "improved"
        if rate_w is None:
            rate_w = (0.3, 0.3, 0.3) if improved else PAPER_OUTER_RATE_WEIGHTS
        reserve = opts.torque_reserve * (params.rotor_thrust_max_n - params.rotor_thrust_min_n)
        self._thrust_lo = 4.0 * (params.rotor_thrust_min_n + reserve)
        self._thrust_hi = 4.0 * (params.rotor_thrust_max_n - reserve)
        self.outer = OuterLoop(
            params,
            kind=opts.kind,
            dt_s=self.dt_out,
            ny=opts.outer_ny,
            nu=opts.outer_nu,
            tilt_max_rad=opts.tilt_max_rad,
            thrust_max_n=min(thrust_max, self._thrust_hi),
            thrust_min_n=self._thrust_lo if improved else 0.0,
            change_fraction=opts.change_fraction,
            position_weight=opts._default(opts.outer_position_weight, 2.0, 1.0),
            velocity_weight=opts.outer_velocity_weight,
            rate_weights=np.asarray(rate_w),
            median_window=opts.effective_median_window,
        )
        lag = improved if opts.inner_motor_lag is None else opts.inner_motor_lag
        in_w = opts.inner_rate_weights or ((1e-2,) * 3 if improved else (1.0,) * 3)
        self.inner = InnerLoop(
            params,
            dt_s=self.dt_in,
            ny=opts.inner_ny,
            nu=opts.inner_nu,
            attitude_weight=np.full(3, opts.inner_attitude_weight),
            rate_weights=np.asarray(in_w),
            change_fraction=opts.change_fraction,
            motor_lag_s=params.motor_time_constant_s if lag else 0.0,
            incremental=not improved,
            collective_shift_n=(
                opts.collective_shift * (params.rotor_thrust_max_n - params.rotor_thrust_min_n)
                if self._priority_torque(opts)
                else 0.0
            ),
        )
        self.arm = (
            None
            if params.arm is None
            else ArmLoop(
                params,
                dt_s=self.dt_in,
                ny=opts.arm_ny,
                nu=opts.arm_nu,
                weight=opts.arm_weight,
                rate_weight=opts.arm_rate_weight,
            )
        )
        self._zero6 = np.zeros(6)
        self._zero3 = np.zeros(3)
        self._lead = int(round(params.motor_time_constant_s / self.dt_in)) if lag else 0
        self._reject = opts.rejects_disturbances
        self._priority = opts.effective_priority
        self._drag1 = params.drag_coeff_per_s if opts.uses_drag_feed_forward else 0.0
        self._drag2 = params.drag_quadratic_per_m if opts.uses_drag_feed_forward else 0.0
        self._lift = params.translational_lift_n_per_mps2 if improved else 0.0
        self._emphasis = improved and opts.gate_weight > 1  # the outer loop weighs its error at the gates
        self._gates = np.asarray(gate_times_s, dtype=float) if self._emphasis else np.zeros(0)
        self._horizon = (np.arange(opts.outer_ny) + 1) * self.dt_out
        self._yaw_aware = improved  # read only with preview: the paper's formulation keeps yaw-0 angles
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
        if self.options.kind == "paper":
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
        self._servo = float(est.servo_angle_rad)
        self._started = True

    def _outer_step(self, t: float, est: StateEstimate) -> None:
        r, opts = self.ref, self.options
        k = r.index(t)
        ny = opts.outer_ny
        if opts.kind == "paper":
            ref = r.window(r.position_m, k, ny, self.ratio) if opts.uses_preview else r.position_m[k]
            cmd = self.outer.step(est.position_m, est.velocity_mps, ref)
        else:  # error to the plan, driven to zero; the plan's acceleration is the feed-forward
            if self._gates.size:
                self.outer.mpc.set_output_weights(self._weights(t))
            ff = r.acceleration_mps2[k].copy()
            if self._reject:
                ff -= est.accel_disturbance_mps2
            if self._drag1 > 0.0 or self._drag2 > 0.0:  # the modelled drag the thrust must overcome
                v = est.velocity_mps
                ff += (self._drag1 + self._drag2 * float(np.sqrt(v @ v))) * v
            cmd = self.outer.step(
                est.position_m - r.position_m[k], est.velocity_mps - r.velocity_mps[k], self._zero6, ff
            )
        self._outer_cmd = cmd
        self._thrust = cmd.thrust_n
        if self._lift > 0.0:  # the rotors give the thrust less the translational lift
            q = est.quaternion_wxyz
            z = np.array(
                [
                    2.0 * (q[1] * q[3] + q[0] * q[2]),
                    2.0 * (q[2] * q[3] - q[0] * q[1]),
                    1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]),
                ]
            )
            v = est.velocity_mps
            self._thrust -= self._lift * max(float(v @ v) - float(v @ z) ** 2, 0.0)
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

    def _weights(self, t: float):
        """Per-step output weight factors of the outer horizon, the gate emphasis (None when
        no gate is near)."""
        ahead = t + self._horizon
        d = np.abs(ahead[:, None] - self._gates[None, :]).min(axis=1)
        bump = np.exp(-0.5 * (d / self.options.gate_window_s) ** 2)
        if bump.max() < 1e-3:
            return None
        f = np.full((self._horizon.size, 6), 1.0)
        f[:, :3] = 1.0 + (self.options.gate_weight - 1.0) * bump[:, None]
        return f

    def _inner_step(self, t: float, est: StateEstimate) -> None:
        r, opts = self.ref, self.options
        k = r.index(t)
        euler = quat_to_euler_zyx(est.quaternion_wxyz)
        if opts.uses_preview:
            ref = r.window(r.attitude_rad, k, opts.inner_ny, 1) + self._att_offset
            ref[:, 2] = 0.0
            if self._yaw_aware:
                # the thrust axis the outer loop asked for, at the heading the vehicle has now
                ref[:, 0], ref[:, 1] = tilt_angles_at_yaw(ref[:, 0], ref[:, 1], float(euler[2]))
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
        st = self.inner.step(
            euler,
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
        tr.torque_nm.append(tau)
        tr.torque_bound_nm.append(self.inner.torque_bound.copy())
        tr.desired_attitude_rad.append(self._att_des.copy())
        tr.servo_cmd_rad.append(self._servo)
        tr.saturated.append(bool(alloc.saturated))
        tr.fallbacks_inner += int(st.fallback)

    def _arm_step(self, k: int, est: StateEstimate) -> None:
        """The arm-length loop on the reference from sample ``k``: the servo command to hold."""
        if self.arm is not None:
            arm_ref = self.ref.window(self.ref.arm_length_m, k, self.options.arm_ny, 1)[:, None]
            ast = self.arm.step(est.arm_length_m, est.arm_rate_mps, arm_ref)
            self._servo = float(ast.u[0])
            self.trace.fallbacks_arm += int(ast.fallback)

    # ------------------------------------------------------------------ the controller
    def due(self, time_s: float) -> bool:
        """True when :meth:`step` must run for the plant step starting at ``time_s``."""
        return self._cmd is None or time_s + 1e-9 >= self._next_inner

    def step(self, time_s: float, estimate: StateEstimate) -> ActuatorCommand:
        """Run the loops on ``estimate`` (the outer one every ``ratio`` inner steps)."""
        if not self._started:
            self._start(estimate)
        t0 = time.perf_counter()
        if self._inner_count % self.ratio == 0:
            self._outer_step(time_s, estimate)
            self.trace.outer_us.append(1e6 * (time.perf_counter() - t0))
        t1 = time.perf_counter()
        self._inner_step(time_s, estimate)
        self.trace.inner_us.append(1e6 * (time.perf_counter() - t1))
        self._inner_count += 1
        self._next_inner += self.dt_in
        assert self._cmd is not None
        return self._cmd

    def splice(self, reference: TrackingReference, gate_times_s=None) -> None:
        """Fly ``reference`` (a replanned lap joined to the current one without a jump, on the
        inner-loop grid) from the next step on; ``gate_times_s``: its gate pass times (s), where the
        improved outer loop now weighs its error (None: keep).  Loop states and the held command
        carry on.  Raises :class:`OptionsError` for a reference on another grid than ``dt_in``."""
        if not np.isclose(reference.dt_s, self.dt_in, rtol=0.0, atol=1e-12):
            raise OptionsError(
                f"splice: the reference's step {reference.dt_s} s is not the inner loop's {self.dt_in} s"
            )
        self.ref = reference
        if gate_times_s is not None and self._emphasis:
            self._gates = np.asarray(gate_times_s, dtype=float)

    @staticmethod
    def _priority_torque(opts: ControllerOptions) -> bool:
        return opts.effective_priority == "torque"

    @property
    def command(self) -> ActuatorCommand | None:
        """The command being held (None before the first step)."""
        return self._cmd
