"""The companion's loop (see :mod:`morphquad.flight.realtime` for the protocol, the failsafe and
what is measured)."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from morphquad.control.attitude_setpoint import AttitudeSetpointController
from morphquad.control.dual_loop import DualLoopController
from morphquad.estimation.estimator import StateEstimate, StateEstimator
from morphquad.flight.gate_replans import GateReplans
from morphquad.flight.realtime import (
    PX4_HOLD_COMMAND,
    CompanionResult,
    LinkError,
    RealtimeOptions,
    RealtimeReport,
    _Timing,
    initial_state_for,
)
from morphquad.flight.run import FlightOptions
from morphquad.link.address import LinkAddress
from morphquad.link.messages import (
    RESULT_ACCEPTED,
    ActuatorScaling,
    ActuatorSetpoint,
    AttitudeSetpoint,
    CommandAck,
    GateUpdate,
    Heartbeat,
    ImuSample,
    MavlinkCodec,
    ServoSetpoint,
    StatusText,
    VehicleTelemetry,
    arm_command,
    set_offboard_command,
)
from morphquad.link.pauses import no_collector_pauses
from morphquad.link.transport import UdpTransport
from morphquad.model.rotation import quat_multiply, rotvec_to_quat
from morphquad.planning.result import PlanResult
from morphquad.sim.sensors import PoseMeasurement

SERVO_RESEND_RAD = 1e-4  # rad: a servo command that moved less than this is not re-sent ...
SERVO_RESEND_S = 0.02  # s: ... until this long after the last one (the outer loop's period)


class Companion:
    """Estimator + dual-loop MPC flying ``plan`` over the link at ``address`` in real time.

    Parameters
    ----------
    plan : PlanResult
    address : LinkAddress
    flight : FlightOptions, optional
        Controller, estimator, sensor noise model (the filter's), seed, tail.
    options : RealtimeOptions, optional
    on_gate_update : callable(GateUpdate, StateEstimate, lap_time_s), optional
        Called when a gate update arrives (online replanning hooks in here).
    scenario : Scenario, optional
        The plan's scenario: needed to replan when a gate moves (without it gate updates are
        reported and ignored).
    replanner : Replanner or SyncReplanner, optional
        Where replans run (:mod:`morphquad.flight.replan`); None: gate updates are ignored.
    link : object with ``send``, ``receive``, ``close`` and ``clock``, optional
        Instead of a UDP socket at ``address`` and the wall clock: e.g. a
        :class:`~morphquad.link.lockstep.LockstepLink` (simulated time, repeatable).
    """

    def __init__(
        self,
        plan: PlanResult,
        address: LinkAddress,
        flight: FlightOptions | None = None,
        options: RealtimeOptions | None = None,
        on_gate_update: Callable | None = None,
        link=None,
        scenario=None,
        replanner=None,
    ):
        self.plan = plan
        self.address = address
        self.flight = flight or FlightOptions()
        self.options = options or RealtimeOptions()
        if self.flight.sensor_suite.ideal:
            raise LinkError(
                "a flight over the link needs a sensor model for its estimator (mocap or onboard), not 'ideal'"
            )
        self.scaling = ActuatorScaling.for_vehicle(plan.vehicle)
        self.codec = MavlinkCodec(self.scaling, vehicle_side=False)
        self.on_gate_update = on_gate_update
        model = plan.vehicle
        self.attitude_mode = self.options.setpoint == "attitude"
        kind = AttitudeSetpointController if self.attitude_mode else DualLoopController
        self.controller = kind(
            model,
            plan.trajectory,
            self.flight.controller,
            plan.flatness,
            gate_times_s=[w.time_s for w in plan.waypoints],
        )
        self.period = self.controller.dt_in
        self.estimator: StateEstimator | None = None
        self.estimates: list[StateEstimate] = []
        self.events: list[tuple[float, str]] = []
        self.counts: dict[str, int] = {}
        s0 = initial_state_for(plan, self.flight)
        self._hover = np.full(4, model.hover_rotor_speed_radps)
        self._servo0 = float(s0.servo_angle_rad)
        self._servo_sent: tuple[float, float] | None = None  # (rad, vehicle time s) of the last servo command
        self._s0 = s0
        self._link = link
        self._warm = False
        self._clock: Callable[[], float] = time.perf_counter if link is None else link.clock
        self._wall0 = self._clock()
        self._last_rx = -np.inf
        self._last_pose = -np.inf
        self._t_imu: float | None = None  # newest IMU stamp, vehicle clock
        self._clock_offset = np.inf  # companion wall - vehicle clock, smallest seen (the fastest transit)
        self._t_base = 0.0  # vehicle time of the filter's step 0
        self._imu_last: np.ndarray | None = None
        self._tele: VehicleTelemetry | None = None
        self._poses: list[PoseMeasurement] = []
        self._acks: set[int] = set()
        self._heartbeat = False
        self.filled = 0
        self.discarded = 0
        self.lap_start_s: float | None = None
        self.gates = GateReplans(plan, scenario, replanner, self.options.replan_budget_s, self._event, self._wall)

    # ------------------------------------------------------------------ packets in
    def _wall(self) -> float:
        return self._clock() - self._wall0

    def _event(self, text: str) -> None:
        self.events.append((self._wall(), text))

    def _ingest(self, datagrams: list[bytes]) -> None:
        if datagrams:
            self._last_rx = self._wall()
        for data in datagrams:
            for ev in self.codec.decode(data):
                name = type(ev).__name__
                self.counts[name] = self.counts.get(name, 0) + 1
                if isinstance(ev, ImuSample):
                    self._clock_offset = min(self._clock_offset, self._last_rx - ev.time_s)
                    self._imu(ev)
                elif isinstance(ev, PoseMeasurement):
                    self._last_pose = self._wall()
                    self._poses.append(ev)
                elif isinstance(ev, VehicleTelemetry):
                    self._tele = ev
                elif isinstance(ev, Heartbeat):
                    self._heartbeat = self._heartbeat or ev.from_vehicle
                elif isinstance(ev, CommandAck):
                    if ev.result == RESULT_ACCEPTED:
                        self._acks.add(ev.command)
                    else:
                        self._event(f"command {ev.command} refused (MAV_RESULT {ev.result})")
                elif isinstance(ev, StatusText):
                    self._event(f"vehicle: {ev.text}")
                elif isinstance(ev, GateUpdate):
                    self._on_gate(ev)

    def _on_gate(self, ev: GateUpdate) -> None:
        """A gate moved: ask for a replan of the rest of the lap (repeats of an update are ignored)."""
        if not self.gates.is_new(ev):
            return
        if self.on_gate_update is not None and self.estimates:
            self.on_gate_update(ev, self.estimates[-1], self._lap_time())
        self.gates.request(ev, self._lap_time())

    def _imu(self, ev: ImuSample) -> None:
        """Push one IMU sample (filling lost ones by holding the previous, dropping late ones)."""
        dt = self.options.imu_period_s
        sample = np.concatenate([ev.gyro_radps, ev.accel_mps2])
        if self.estimator is None:
            self._imu_last, self._t_imu = sample, ev.time_s
            return
        assert self._t_imu is not None
        n = int(round((ev.time_s - self._t_imu) / dt))
        if n <= 0:
            self.discarded += 1
            return
        tele = self._tele
        rotors = self._hover if tele is None else tele.rotor_speed_radps
        arm = self._s0.arm_length_m if tele is None else tele.arm_length_m
        servo = self._servo0 if tele is None else tele.servo_angle_rad
        for j in range(1, n + 1):
            t = self._t_imu + j * dt
            fill = j < n
            self.filled += int(fill)
            poses = [] if fill else self._shifted_poses()
            self.estimator.push(t - self._t_base, self._imu_last if fill else sample, poses, arm, servo, rotors)
        self._imu_last, self._t_imu = sample, self._t_imu + n * dt

    def _shifted_poses(self) -> list[PoseMeasurement]:
        out = [PoseMeasurement(p.stamp_s - self._t_base, p.position_m, p.quaternion_wxyz) for p in self._poses]
        self._poses.clear()
        return out

    def _send(self, *events) -> None:
        """Encode and send ``events``; a servo command (a COMMAND_LONG, acknowledged) goes out only
        when it changed by more than ``SERVO_RESEND_RAD`` or ``SERVO_RESEND_S`` after the last one."""
        t = self._t_imu or 0.0
        keep = []
        for e in events:
            if isinstance(e, ServoSetpoint):
                last = self._servo_sent
                if (
                    last is not None
                    and abs(e.servo_angle_rad - last[0]) <= SERVO_RESEND_RAD
                    and t - last[1] < SERVO_RESEND_S
                ):
                    continue
                self._servo_sent = (float(e.servo_angle_rad), t)
            keep.append(e)
        self.transport.send(b"".join(self.codec.encode(e) for e in keep))

    def _hold_setpoint(self) -> tuple:
        """The setpoint streamed before the lap (PX4's proof of life): hover at the start attitude."""
        t = self._t_imu or 0.0
        if self.attitude_mode:
            c = self.scaling.thrust_to_normalised(self.plan.vehicle.weight_n)
            return (AttitudeSetpoint(t, self._s0.quaternion_wxyz, c), ServoSetpoint(self._servo0))
        return (ActuatorSetpoint(t, self._hover, self._servo0),)

    def _setpoint(self, tau: float, e: StateEstimate) -> tuple:
        """One controller step on the estimate ``e`` at lap time ``tau``: the setpoint events."""
        t = self._t_imu or 0.0
        if not self.attitude_mode:
            cmd = self.controller.step(tau, e)
            return (ActuatorSetpoint(t, cmd.rotor_speed_radps, cmd.servo_angle_rad),)
        o = self.options
        ctrl = self.controller
        assert isinstance(ctrl, AttitudeSetpointController)
        a = ctrl.attitude_step(tau, e, o.attitude_lead_s)
        w = a.body_rate_radps / o.autopilot_attitude_p_per_s  # the roll and pitch rates carried in the attitude
        q = quat_multiply(a.quaternion_wxyz, rotvec_to_quat(np.array([w[0], w[1], 0.0])))
        c = self.scaling.thrust_to_normalised(a.thrust_n)
        return (AttitudeSetpoint(t, q, c, a.body_rate_radps), ServoSetpoint(a.servo_angle_rad))

    # ------------------------------------------------------------------ phases
    def _wait(self, until: Callable[[], bool], timeout_s: float, what: str, stream: bool = False) -> None:
        """Receive until ``until()`` (streaming hover setpoints at the inner rate when ``stream``:
        one per period of the clock, however many replies arrive in between)."""
        end = self._wall() + timeout_s
        next_hb = next_sp = 0.0
        while not until():
            now = self._wall()
            if now > end:
                raise LinkError(f"{what} ({self.address}, {timeout_s:g} s)")
            self._ingest(self.transport.receive(self.period))
            now = self._wall()
            if now >= next_hb:
                self.transport.send(self.codec.heartbeat())
                next_hb = now + 1.0
            if stream and now >= next_sp:
                self._send(*self._hold_setpoint())
                next_sp = now + self.period

    def _start_estimator(self) -> None:
        """The filter from the first pose, at rest, with the vehicle's telemetry."""
        import dataclasses

        pose = self._poses[-1]
        tele = self._tele
        s0 = dataclasses.replace(
            self._s0,
            position_m=np.asarray(pose.position_m, dtype=float),
            quaternion_wxyz=np.asarray(pose.quaternion_wxyz, dtype=float),
            velocity_mps=np.zeros(3),
            body_rate_radps=np.zeros(3),
        )
        if tele is not None:
            s0 = dataclasses.replace(s0, arm_length_m=tele.arm_length_m, servo_angle_rad=tele.servo_angle_rad)
        self._poses.clear()
        assert self._t_imu is not None
        self._t_base = self._t_imu
        f = self.flight
        rng = np.random.default_rng(np.random.SeedSequence(f.seed).spawn(3)[2])
        d0 = f.initial_disturbance_mps2
        if d0 is None:
            d0 = self.plan.flatness.external_acceleration_mps2
        self.estimator = StateEstimator(
            self.plan.vehicle,
            f.sensor_suite,
            self.options.imu_period_s,
            s0,
            rng,
            f.estimator,
            initial_disturbance_mps2=d0,
        )
        self._event("estimator started from the first pose")

    def _engage(self) -> None:
        """OFFBOARD and ARM, resent until both are acknowledged."""
        o = self.options
        end = self._wall() + o.command_timeout_s
        last = -np.inf
        while not {176, 400} <= self._acks:
            now = self._wall()
            if now > end:
                missing = sorted({176, 400} - self._acks)
                raise LinkError(
                    f"the vehicle did not accept {' and '.join({176: 'OFFBOARD', 400: 'ARM'}[m] for m in missing)} "
                    f"within {o.command_timeout_s:g} s ({self.address})"
                )
            if now - last >= o.command_retry_s:
                todo = [c for c in (set_offboard_command(), arm_command()) if c.command not in self._acks]
                self._send(*todo)
                last = now
            self._ingest(self.transport.receive(self.period))
            self._send(*self._hold_setpoint())
        self.lap_start_s = self._t_imu
        self._event(f"OFFBOARD and armed: lap starts at vehicle time {self.lap_start_s:.3f} s")

    def _lap_time(self) -> float:
        if self.lap_start_s is None or self._t_imu is None:
            return 0.0
        return self._t_imu - self.lap_start_s

    def _receive(self, timeout_s: float, due: float, arrived: float) -> float:
        """Receive and ingest what comes within ``timeout_s``; returns when it was received while
        the sample due at vehicle time ``due`` was not here yet (else ``arrived``, unchanged)."""
        waiting = self._t_imu is None or self._t_imu + 1e-9 < due
        packets = self.transport.receive(timeout_s)
        now = self._wall()
        self._ingest(packets)
        return now if waiting and packets else arrived

    def _lap(self, lap_s: float | None) -> tuple[str, str, float | None]:
        """The real-time loop (module docstring of :mod:`morphquad.flight.realtime`)."""
        o, ctrl, est = self.options, self.controller, self.estimator
        assert est is not None and self.lap_start_s is not None
        period, timing = self.period, self.timing
        due = self.lap_start_s  # vehicle time of the next tick's IMU sample
        next_hb = arrived = self._wall() + 1.0
        while True:
            arrived = self._receive(0.0, due, arrived)  # what arrived during the last tick, before judging silence
            start = self._wall()
            quiet, no_pose = start - self._last_rx, start - self._last_pose
            if quiet > o.link_timeout_s or no_pose > o.pose_timeout_s:
                what = "link silent" if quiet > o.link_timeout_s else "no pose"
                return (
                    "failsafe",
                    f"{what} for {max(quiet if what == 'link silent' else no_pose, 0):.3f} s",
                    (quiet if what == "link silent" else no_pose),
                )
            assert self._t_imu is not None
            wait = due + self._clock_offset + o.sample_grace_s - start  # until the tick runs without it
            if self._t_imu + 1e-9 < due and wait > 0.0:  # this tick's IMU sample is not here yet: wait for it
                arrived = self._receive(min(period, wait), due, arrived)
                continue
            if self._t_imu + 1e-9 < due:  # its sample lost or late: on the newest one, the wait as its arrival
                arrived = start
            tau = max(self._t_imu, due) - self.lap_start_s
            if tau >= (lap_s if lap_s is not None else self.gates.flown_plan.lap_time_s + self.flight.tail_s):
                return "completed", "", None
            while self.gates.schedule and self.gates.schedule[0][0] <= tau:  # the scenario's gate moves, on time
                self._on_gate(self.gates.schedule.pop(0)[1])
            scheduled = due + self._clock_offset  # when the sample was due here (companion wall time)
            t0 = time.perf_counter()  # step times are wall time in either mode
            e = est.estimate(self._t_imu - self._t_base)
            t1 = time.perf_counter()
            ref = ctrl.ref  # the estimate is of the newest sample's time: judged against the plan there
            at = ref.index(self._t_imu - self.lap_start_s)  # (a silent link freezes both; its timeout decides)
            off = e.position_m - ref.position_m[min(at, ref.position_m.shape[0] - 1)]
            if not np.all(np.isfinite(off)) or float(off @ off) > self.flight.divergence_m**2:
                return (
                    "failsafe",
                    f"diverged: the estimate is more than {self.flight.divergence_m:g} m off the plan",
                    None,
                )
            setpoint = self._setpoint(tau, e)
            t2 = time.perf_counter()
            self._send(*setpoint)
            end = self._wall()
            self.estimates.append(e)
            timing.estimator_us.append(1e6 * (t1 - t0))
            timing.send_us.append(1e6 * (time.perf_counter() - t2))
            timing.tick_us.append(1e6 * (end - scheduled))
            timing.lateness_us.append(1e6 * max(start - scheduled, 0.0))
            timing.arrival_us.append(1e6 * (min(arrived, start) - scheduled))
            timing.ingest_us.append(1e6 * (start - min(arrived, start)))
            due += period
            if end > scheduled + period:
                timing.misses += 1
            behind = int((self._t_imu + 1e-9 - due) // period)  # ticks whose samples have all gone by
            if behind > 0:
                timing.skipped += behind
                due += behind * period
            if end >= next_hb:
                self.transport.send(self.codec.heartbeat())
                next_hb = end + 1.0
            if self.gates.pending:
                self.gates.poll(ctrl, self._lap_time(), period)

    def run(self, lap_s: float | None = None) -> CompanionResult:
        """Connect, engage and fly; never raises for a failed lap (the report says so).

        Raises
        ------
        LinkError
            No vehicle answered, or it refused OFFBOARD / ARM: there was no flight.
        """
        o = self.options
        if lap_s is None:  # None: the plan flown (replans lengthen it) plus the tail
            lap_s = o.lap_s
        self.timing = _Timing()
        if not self._warm:
            self.warm_up()
        from morphquad.flight.realtime import restore_scheduler, use_realtime_scheduler

        said, before = use_realtime_scheduler(o.rt_priority if self._link is None else None)
        if said:
            self._event(said)
        try:
            self.transport = self._link or UdpTransport(self.address, binds=self.address.companion_binds)
        except BaseException:
            restore_scheduler(before)
            raise
        try:
            self._wait(lambda: self._heartbeat, o.connect_timeout_s, "no HEARTBEAT from a vehicle")
            self._event("vehicle heartbeat")
            self._wait(
                lambda: bool(self._poses) and self._t_imu is not None,
                o.connect_timeout_s,
                "no pose and IMU from the vehicle",
            )
            self._start_estimator()
            with no_collector_pauses():  # collected before the warm-up, then off until the lap ends
                warm_end = self._wall() + o.warmup_s
                self._wait(lambda: self._wall() >= warm_end, o.warmup_s + 1.0, "warm-up", stream=True)
                self._engage()
                try:
                    status, reason, delay = self._lap(lap_s)
                except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:  # never a traceback
                    status, reason, delay = (
                        "failsafe",
                        f"estimator or controller failed ({type(exc).__name__}: {exc})",
                        None,
                    )
            if status == "failsafe":
                self._event(f"failsafe: {reason}; commanding the vehicle's hold")
                for _ in range(3):
                    self._send(PX4_HOLD_COMMAND)
        finally:
            self.transport.close()
            restore_scheduler(before)
        lap0 = 0.0 if self.lap_start_s is None else self.lap_start_s - self._t_base
        report = self._report(status, reason, delay)
        return CompanionResult(report, self.controller, self.estimates, self.estimator, lap0, self.gates.judged_plan())

    def warm_up(self) -> None:
        """Run a throw-away estimator and controller a few steps, so that loading (or compiling)
        their kernels and the QP solver's first calls happen before the lap, not in its first tick
        (:meth:`run` does it unless it was done)."""
        self._warm = True
        plan, f = self.plan, self.flight
        dt = self.options.imu_period_s
        est = StateEstimator(plan.vehicle, f.sensor_suite, dt, self._s0, np.random.default_rng(0), f.estimator)
        ctrl = type(self.controller)(plan.vehicle, plan.trajectory, f.controller, plan.flatness)
        imu = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 9.81])
        p = self._s0
        pose = PoseMeasurement(0.0, p.position_m, p.quaternion_wxyz)
        for k in range(1, 4 * self.controller.ratio * 4 + 1):
            est.push(k * dt, imu, [pose] if k == 2 else [], p.arm_length_m, p.servo_angle_rad, self._hover)
            if k % 4 == 0:
                e = est.estimate(k * dt)
                ctrl.attitude_step(k * dt, e) if isinstance(ctrl, AttitudeSetpointController) else ctrl.step(k * dt, e)

    def _reference_lap_s(self) -> float:
        """Lap time of the first tick whose reference reached the end of the flown plan (NaN: none)."""
        from morphquad.flight.metrics import lap_flown

        arr = self.controller.trace.arrays()
        return lap_flown(arr["inner_time_s"], arr["reference_time_s"], self.gates.flown_plan.trajectory.duration_s)

    def _report(self, status: str, reason: str, delay: float | None) -> RealtimeReport:
        packets = dict(self.counts)
        packets.update(
            datagrams=self.transport.received,
            bad=self.codec.bad_packets,
            imu_filled=self.filled,
            imu_discarded=self.discarded,
        )
        t = self.timing
        return RealtimeReport(
            mode="realtime" if self._link is None else "lockstep",
            status=status,
            reason=reason,
            lap_start_s=self.lap_start_s,
            flown_s=self._lap_time(),
            lap_flown_s=self._reference_lap_s(),
            failsafe_delay_s=delay,
            loops=t.loops(self.controller),
            deadline_misses=t.misses,
            skipped_ticks=t.skipped,
            jitter_us=t.jitter_us(),
            packets=packets,
            events=tuple(self.events),
            replans=tuple(self.gates.replans),
        )
