"""The flight software in real time: estimator + dual-loop MPC against the wall clock, over the link.

:class:`Companion` is what runs on a companion computer beside an autopilot (or beside the
simulated vehicle of :mod:`morphquad.link.vehicle` in another process).  It follows PX4's
offboard protocol:

1. **connect**: wait for the vehicle's HEARTBEAT (``connect_timeout_s``, else :class:`LinkError`);
2. **initialise**: the estimator starts from the first pose (at rest) and the vehicle's
   rotor / arm telemetry;
3. **warm up**: stream hover setpoints at the inner-loop rate for ``warmup_s`` (PX4 needs > 2 Hz
   for 1 s before OFFBOARD) while the estimator runs, then send OFFBOARD and ARM until both are
   acknowledged (``command_timeout_s``, else :class:`LinkError`);
4. **lap**: from the vehicle time of the acknowledgement (``lap_start_s``), one tick per
   inner-loop period of the vehicle's clock, run when the IMU sample of that instant has arrived
   (as an autopilot's controllers run on sensor updates: no drift between the two clocks, and the
   controller sees the instants an in-process flight sees; a sample not here ``sample_grace_s``
   after it was due, lost or late, is not waited for: the tick runs on the newest one): the
   estimate at that sample, one controller step on the plan at lap time ``t_imu - lap_start_s``
   (the tick's own without its sample), one setpoint.  Between ticks
   every arriving packet is decoded and pushed into the estimator.

**Setpoints** (``RealtimeOptions.setpoint``): ``attitude`` (what PX4 >= 1.14 accepts in
offboard mode) sends SET_ATTITUDE_TARGET from the outer loop
(:class:`~morphquad.control.attitude_setpoint.AttitudeSetpointController`) and the arm servo as
MAV_CMD_DO_SET_ACTUATOR; the vehicle's own attitude and rate loops close the inner loop.  PX4
ignores body rates beside an attitude, so the plan's roll and pitch rates ride in the attitude: it
is turned on by ``rate / autopilot_attitude_p_per_s`` (the vehicle's ``MC_ROLL_P``), which gives
exactly that rate feed-forward through a proportional attitude loop, and read ``attitude_lead_s``
ahead on the plan for the rate loop's own lag.  ``actuator`` (default) sends the rotor speeds and the
servo (SET_ACTUATOR_CONTROL_TARGET: PX4 < 1.14, other autopilots), the full dual-loop MPC of paper
Fig. 1a on the companion: the flight an in-process run flies.  With ``attitude`` the vehicle's
P attitude / PID rate loops replace the inner MPC and track less tightly (the simulated vehicle's
lockstep flight of ``paper-fig2-a``: about 2x the in-process position RMSE).

IMU samples the link lost are filled by holding the previous one (the filter's clock counts IMU
samples), reordered ones older than the newest are discarded, poses are applied at their stamp
(latency compensation), so loss, reordering and delay degrade the estimate instead of breaking it.

**Failsafe** (documented behaviour, never a hang): in the lap, when nothing has arrived from the
vehicle for ``link_timeout_s`` or no pose for ``pose_timeout_s`` of wall time, the companion
stops the lap, commands the vehicle's own hold (MAV_CMD_DO_SET_MODE to PX4's AUTO.LOITER, sent
three times) and stops streaming setpoints; the same when the estimate is more than
``FlightOptions.divergence_m`` off the plan or the estimator or controller fails numerically.
The vehicle's offboard-loss timeout (PX4's ``COM_OF_LOSS_T``) is the backstop if that command is
lost too.  The report says what happened and when.

Timing is measured per tick: the estimator update, the outer and inner loop steps (the
controller's trace), the whole tick from when its IMU sample was due here (its stamp on the
vehicle's clock plus the smallest transit seen) to the setpoint's send (latency), its start's
lateness (jitter), and a deadline miss whenever a tick ends after the next one was due.  The
tick's parts are reported beside it: the due sample's arrival, its decoding and push into the
filter, the estimator, the two loops and the setpoint's encoding and send.  From the warm-up to the
lap's end the cyclic garbage collector is off (:mod:`morphquad.link.pauses`), in the simulated
vehicle too: no collection pauses a tick.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from morphquad.control.dual_loop import DualLoopController
from morphquad.errors import OptionsError, SolveError
from morphquad.estimation.estimator import StateEstimate, StateEstimator
from morphquad.flatness.map import flat_state
from morphquad.flight.run import FlightOptions, plant_start
from morphquad.link.messages import CommandRequest
from morphquad.model.params import VehicleParams
from morphquad.planning.result import PlanResult

SETPOINTS = ("attitude", "actuator")
"""What the companion sends in the lap (:class:`RealtimeOptions`)."""

PX4_HOLD_COMMAND = CommandRequest(176, (1.0, 4.0, 3.0))
"""MAV_CMD_DO_SET_MODE to PX4's AUTO.LOITER (custom main mode 4, sub mode 3): the vehicle's own hold."""


class LinkError(SolveError):
    """The link failed before or during the flight: no vehicle, a command refused (exit code 3)."""


@dataclass(frozen=True, kw_only=True)
class RealtimeOptions:
    """Options of :class:`Companion` (documented defaults; unknown keywords raise).

    Parameters
    ----------
    connect_timeout_s : float       wait this long for the vehicle's first HEARTBEAT (default 10 s)
    warmup_s : float                setpoint stream before OFFBOARD (default 1.2 s; PX4 needs 1 s)
    command_timeout_s : float       OFFBOARD and ARM must be acknowledged within this (default 5 s)
    command_retry_s : float         unacknowledged commands are sent again this often (default 0.2 s)
    link_timeout_s : float          nothing from the vehicle this long in the lap: failsafe (default 0.2 s)
    pose_timeout_s : float          no pose this long in the lap: failsafe (default 0.25 s)
    imu_period_s : float            the vehicle's IMU sample period, the filter's step (default 0.001 s)
    sample_grace_s : float          a tick whose IMU sample has not arrived this long after it was due
                                    (its stamp plus the fastest transit seen) runs on the newest
                                    sample: a lost sample delays the tick this much, not until the
                                    next sample fills it (default 0.00025 s)
    lap_s : float or None           fly this long (default None: the plan's lap plus ``FlightOptions.tail_s``)
    rt_priority : int or None       run the loop under the kernel's real-time scheduler (``SCHED_FIFO``)
                                    at this priority (1-99), as flight software does; the simulated
                                    vehicle too.  Needs the permission (root or ``CAP_SYS_NICE``);
                                    refused, the flight runs normally and the report says so
                                    (default None: the normal scheduler)
    replan_budget_s : float         a replan is spliced in this long after the gate update that asked
                                    for it, or dropped (default 0.5 s: the one-shot local replan takes
                                    0.3-0.5 s warm on one core of a loaded 2-core machine)
    setpoint : str                  ``actuator`` (default) or ``attitude`` (module docstring)
    autopilot_attitude_p_per_s : float   the vehicle's attitude gain (PX4 ``MC_ROLL_P``,
                                    ``MC_PITCH_P``; default 6.5, PX4's) the rate feed-forward is
                                    expressed with (attitude setpoints)
    attitude_lead_s : float         attitude setpoints are read this far ahead on the plan, for the
                                    lag of the vehicle's rate loop (default 0.03 s; >= 0)
    """

    connect_timeout_s: float = 10.0
    warmup_s: float = 1.2
    command_timeout_s: float = 5.0
    command_retry_s: float = 0.2
    link_timeout_s: float = 0.2
    pose_timeout_s: float = 0.25
    imu_period_s: float = 0.001
    sample_grace_s: float = 0.00025
    lap_s: float | None = None
    replan_budget_s: float = 0.5
    rt_priority: int | None = None
    setpoint: str = "actuator"
    autopilot_attitude_p_per_s: float = 6.5
    attitude_lead_s: float = 0.03

    def __post_init__(self) -> None:
        if self.setpoint not in SETPOINTS:
            raise OptionsError(f"realtime.setpoint must be one of {', '.join(SETPOINTS)}, got {self.setpoint!r}")
        lead = self.attitude_lead_s
        if isinstance(lead, bool) or not isinstance(lead, (int, float)) or not 0 <= lead <= 0.5:
            raise OptionsError(f"realtime.attitude_lead_s must be in [0, 0.5] s, got {lead!r}")
        p = self.rt_priority
        if p is not None and (isinstance(p, bool) or not isinstance(p, int) or not 1 <= p <= 99):
            raise OptionsError(f"realtime.rt_priority must be None or an integer in 1..99, got {p!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("rt_priority", "setpoint", "attitude_lead_s") or (v is None and f.name == "lap_s"):
                continue
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionsError(f"realtime.{f.name} must be finite and > 0, got {v!r}")


@dataclass
class _Timing:
    """Per-tick measurements (appended in the lap)."""

    tick_us: list = field(default_factory=list)  # scheduled start -> setpoint sent
    estimator_us: list = field(default_factory=list)
    send_us: list = field(default_factory=list)  # the setpoint's encoding and send
    arrival_us: list = field(default_factory=list)  # scheduled start -> the due sample's packets received
    ingest_us: list = field(default_factory=list)  # those received -> decoded and pushed (the tick's start)
    lateness_us: list = field(default_factory=list)  # actual start - scheduled start
    misses: int = 0
    skipped: int = 0

    def loops(self, controller: DualLoopController) -> tuple[LoopTiming, ...]:
        """The per-loop step times: the controller's two loops (its trace), then the tick's parts."""
        tr, dt = controller.trace, controller.dt_in
        return (
            LoopTiming.of("outer", controller.dt_out, tr.outer_us),
            LoopTiming.of("inner", dt, tr.inner_us),
            LoopTiming.of("estimator", dt, self.estimator_us),
            LoopTiming.of("send", dt, self.send_us),
            LoopTiming.of("arrival", dt, self.arrival_us),
            LoopTiming.of("ingest", dt, self.ingest_us),
            LoopTiming.of("tick", dt, self.tick_us),
        )

    def jitter_us(self) -> dict:
        """Lateness of the ticks' starts: ``p50``, ``p99``, ``max`` (NaN: no tick)."""
        late = np.asarray(self.lateness_us, dtype=float)
        if not late.size:
            return dict.fromkeys(("p50", "p99", "max"), float("nan"))
        p50, p99 = np.percentile(late, [50, 99])
        return {"p50": float(p50), "p99": float(p99), "max": float(late.max())}


@dataclass(frozen=True)
class LoopTiming:
    """Step time of one loop: ``period_us`` and the percentiles (``p50_us``, ``p90_us``, ``p99_us``, ``max_us``)."""

    name: str
    period_us: float
    steps: int
    p50_us: float
    p90_us: float
    p99_us: float
    max_us: float

    @classmethod
    def of(cls, name: str, period_s: float, values_us) -> LoopTiming:
        v = np.asarray(values_us, dtype=float)
        if v.size == 0:
            v = np.full(1, np.nan)
        p = np.percentile(v, [50, 90, 99])
        return cls(name, 1e6 * period_s, int(v.size), float(p[0]), float(p[1]), float(p[2]), float(np.max(v)))

    @property
    def p99_fraction(self) -> float:
        """p99 over the period."""
        return self.p99_us / self.period_us


@dataclass(frozen=True)
class RealtimeReport:
    """How the real-time flight went (all times s unless named ``_us``).

    Attributes
    ----------
    mode : str                   ``realtime`` (wall clock) or ``lockstep`` (simulated time: the
                                 step times are wall times, but ticks, jitter and deadlines are
                                 not real-time figures)
    status : str                 ``completed`` or ``failsafe``
    reason : str                 why a failsafe engaged ("" when completed)
    lap_start_s : float or None  vehicle clock
    flown_s : float              lap time flown before the end or the failsafe (the plan's lap
                                 plus ``FlightOptions.tail_s`` when completed)
    lap_flown_s : float          flight time at which the controller's reference reached the end
                                 of the lap (:attr:`FlightMetrics.lap_flown_s
                                 <morphquad.flight.metrics.FlightMetrics>`'s meaning, and with the
                                 simulated vehicle its value; NaN when it never did)
    failsafe_delay_s : float or None   wall time from the last packet (or pose) to the failsafe
    loops : tuple of LoopTiming  outer, inner, estimator, send (encoding and sending the
                                 setpoint), arrival (scheduled start -> the due IMU sample's
                                 packets received), ingest (-> decoded and pushed: the tick's
                                 start), tick (scheduled start -> setpoint sent)
    deadline_misses : int        ticks that ended after the next tick was due
    skipped_ticks : int          ticks not run at all because the previous one overran
    jitter_us : dict             lateness of the ticks' starts: ``p50``, ``p99``, ``max``
    packets : dict               received datagrams and events by kind, bad packets, IMU samples
                                 filled (lost) and discarded (out of order)
    events : tuple of (wall_s, text)   connection, mode changes, failsafe, replans
    replans : tuple of ReplanOutcome   each gate update's replan: spliced, late, failed, too late to try
    """

    mode: str
    status: str
    reason: str
    lap_start_s: float | None
    flown_s: float
    lap_flown_s: float
    failsafe_delay_s: float | None
    loops: tuple[LoopTiming, ...]
    deadline_misses: int
    skipped_ticks: int
    jitter_us: dict
    packets: dict
    events: tuple
    replans: tuple = ()

    @property
    def replan_latency_p95_s(self) -> float:
        """95th percentile of the replans' latency (gate update in -> spliced or dropped), s (NaN: none)."""
        lat = [r.latency_s for r in self.replans if r.status != "too_late_to_try"]
        return float(np.percentile(lat, 95)) if lat else float("nan")

    def loop(self, name: str) -> LoopTiming:
        return next(x for x in self.loops if x.name == name)


@dataclass(frozen=True)
class CompanionResult:
    """What the companion flew: the report, the controller (its trace), the estimates it flew on
    (their ``time_s`` on the filter's clock, whose lap start is ``filter_lap_start_s``) and the plan
    flown (the original, or it with the replans spliced in), its crossings where the gates were
    when flown (moved ones moved, replanned or not)."""

    report: RealtimeReport
    controller: DualLoopController
    estimates: list[StateEstimate]
    estimator: StateEstimator | None
    filter_lap_start_s: float
    plan: PlanResult


def use_realtime_scheduler(priority: int | None) -> tuple[str, object]:
    """Put this process under ``SCHED_FIFO`` at ``priority``: ``(what happened, how to undo it)``
    (pass the second to :func:`restore_scheduler`)."""
    import os

    if priority is None:
        return "", None
    try:
        before = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        return f"real-time scheduling refused ({exc}): normal scheduler", None
    return f"SCHED_FIFO priority {priority}", before


def restore_scheduler(before: object) -> None:
    """Undo :func:`use_realtime_scheduler`."""
    import os

    if isinstance(before, tuple):
        try:
            os.sched_setscheduler(0, int(before[0]), before[1])
        except OSError:  # pragma: no cover - we had the permission a moment ago
            pass


def initial_state_for(plan: PlanResult, options: FlightOptions, plant: VehicleParams | None = None):
    """The state a flight of ``plan`` starts from (``FlightOptions.initial_offset_m`` added): the
    plan's first state with the arm ``plant`` (the simulated vehicle; default the plan's) really
    has, by the rule of :func:`~morphquad.flight.run.plant_start` that in-process flights use."""
    s0 = flat_state(plan.vehicle, plan.trajectory.sample([0.0]), plan.flatness).plant_state(0)
    s0 = plant_start(plan, plant or plan.vehicle, s0)
    return dataclasses.replace(s0, position_m=s0.position_m + np.asarray(options.initial_offset_m, dtype=float))
