"""Online replanning when a gate moves: a one-shot plan around the moved gate, in the background,
spliced into the reference without a jump.

When a gate update arrives at lap time ``t_now``, :func:`replan_request` fixes the splice time
``t_s = t_now + budget_s`` and a local problem: from where the current reference is at ``t_s``
(position, velocity, acceleration and arm length: starting from the estimate itself would put
the tracking error into the reference as a step) through the waypoints up to and including the
moved gate (its new centre), to where the current reference is at the next waypoint's pass
``t_e`` (the same state), after which the current plan carries on, later by the difference in
duration.  The planner (the one-shot :class:`~morphquad.planning.planner.Planner` with the tracking
margins, :func:`~morphquad.flight.trackable.plan_for_tracking`) runs in a separate process
(:class:`Replanner`), so the flight's loops keep their deadlines.  :func:`splice` joins the
pieces (continuous in position, velocity and acceleration at both joints, as the boundary states
are the reference's).  A replan that fails, or whose result arrives after ``t_s``, is dropped
and the current plan kept; the report says which.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from dataclasses import dataclass

import numpy as np

from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.result import PlanResult
from morphquad.scenarios.schema import BoundaryState, GateMove, Scenario

REPLAN_PIECES_PER_SEGMENT = 4
"""Pieces per segment of the one-shot replan: from a mid-lap state at racing speed one piece per
segment cannot follow the start and end states within the rotor limits (the seven-stage lap's
local replans were infeasible with 1 and with 3 pieces at gate 3, feasible with 4)."""


@dataclass(frozen=True)
class ReplanRequest:
    """A replan to do: ``scenario`` (the lap from lap time ``splice_s`` to ``rejoin_s``) to be spliced
    into ``current`` (the scenario's waypoints are ``current``'s from ``first_waypoint`` on)."""

    seq: int
    gate_index: int
    requested_s: float
    splice_s: float
    rejoin_s: float
    scenario: Scenario
    first_waypoint: int
    current: PlanResult | None = None


@dataclass(frozen=True)
class ReplanOutcome:
    """What became of a replan: ``status`` is ``spliced``, ``late``, ``failed`` or ``too_late_to_try``."""

    seq: int
    gate_index: int
    status: str
    requested_s: float
    splice_s: float
    latency_s: float
    detail: str = ""


def moved(scenario: Scenario, index: int, center_m) -> Scenario:
    """``scenario`` with waypoint ``index``'s centre at ``center_m`` (a gate keeps its orientation)."""
    wps = list(scenario.waypoints)
    wps[index] = dataclasses.replace(wps[index], center_m=np.asarray(center_m, dtype=float))
    return dataclasses.replace(scenario, waypoints=tuple(wps))


def _state(plan: PlanResult, t: float) -> BoundaryState:
    ref = plan.trajectory.sample([t])
    return BoundaryState(
        position_m=np.asarray(ref.position_m[0], dtype=float),
        velocity_mps=np.asarray(ref.velocity_mps[0], dtype=float),
        acceleration_mps2=np.asarray(ref.acceleration_mps2[0], dtype=float),
        arm_length_m=float(ref.arm_length_m[0]),
    )


def _pass_times(plan: PlanResult) -> dict[int, float]:
    passes: dict[int, float] = {}
    for w in plan.waypoints:
        k = w.waypoint if w.waypoint >= 0 else w.index
        passes[k] = min(passes.get(k, np.inf), w.time_s)
    return passes


def replan_request(
    seq: int, plan: PlanResult, scenario: Scenario, gate_index: int, now_s: float, budget_s: float
) -> ReplanRequest | None:
    """The local replan around the moved gate ``gate_index`` (already moved in ``scenario``): from
    the reference at ``t_s = now_s + budget_s`` through every waypoint before and including the
    moved one, to the reference at the next waypoint's pass (or the lap's end), where the current
    plan takes over again.  None when the moved gate's pass is not after ``t_s``."""
    t_s = now_s + budget_s
    passes = _pass_times(plan)
    t_gate = passes.get(gate_index, -np.inf)
    if t_gate <= t_s + 0.05:
        return None
    ahead = [i for i in range(len(scenario.waypoints)) if passes.get(i, np.inf) > t_s + 0.05]
    first = ahead[0]
    nxt = [i for i in ahead if i > gate_index]
    t_e = passes[nxt[0]] if nxt else plan.trajectory.duration_s
    end = _state(plan, t_e) if nxt else scenario.end
    rest = dataclasses.replace(
        scenario,
        name=f"{scenario.name}:replan{seq}",
        start=_state(plan, t_s),
        end=end,
        waypoints=tuple(scenario.waypoints[first : gate_index + 1]),
    )
    return ReplanRequest(seq, gate_index, now_s, t_s, t_e, rest, first, plan)


def _cut(traj: PolyTrajectory, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray]:
    """The pieces of ``traj`` on ``[t0, t1]`` (coefficients re-expanded where ``t0`` falls inside a piece)."""
    starts = traj.start_times_s
    ends = starts + traj.durations_s
    keep = np.flatnonzero((ends > t0 + 1e-12) & (starts < t1 - 1e-12))
    c = traj.coefficients[keep].copy()
    d = np.minimum(ends[keep], t1) - np.maximum(starts[keep], t0)
    lead = t0 - starts[keep[0]]
    if lead > 1e-12:  # shift the first piece's local time: p(s + lead) as a polynomial in s
        n = c.shape[1]
        from math import comb

        shifted = np.zeros_like(c[0])
        for j in range(n):
            for i in range(j, n):
                shifted[j] += c[0, i] * comb(i, j) * lead ** (i - j)
        c[0] = shifted
    return c, d


def splice(old: PolyTrajectory, new: PolyTrajectory, t_s: float, t_e: float | None = None) -> PolyTrajectory:
    """``old`` on ``[0, t_s]``, then ``new``, then (``t_e`` given) ``old`` from ``t_e`` on."""
    c0, d0 = _cut(old, 0.0, t_s)
    parts_c, parts_d = [c0, new.coefficients], [d0, new.durations_s]
    if t_e is not None and t_e < old.duration_s - 1e-9:
        c1, d1 = _cut(old, t_e, old.duration_s)
        parts_c.append(c1)
        parts_d.append(d1)
    return PolyTrajectory(np.concatenate(parts_c, axis=0), np.concatenate(parts_d))


def spliced_plan(current: PlanResult, new: PlanResult, req: ReplanRequest) -> PlanResult:
    """The plan flown: ``current`` until the splice, ``new``, ``current`` again from the rejoin
    (later by the new part's change of duration); crossings renumbered and retimed."""
    t_s, t_e = req.splice_s, req.rejoin_s
    rejoins = t_e < current.trajectory.duration_s - 1e-9
    traj = splice(current.trajectory, new.trajectory, t_s, t_e if rejoins else None)
    shift = t_s + new.trajectory.duration_s - t_e
    out = [w for w in current.waypoints if w.time_s <= t_s]
    for w in new.waypoints:
        wp = (w.waypoint if w.waypoint >= 0 else w.index) + req.first_waypoint
        c = None if w.crossing is None else dataclasses.replace(w.crossing, waypoint=wp)
        out.append(dataclasses.replace(w, waypoint=wp, time_s=w.time_s + t_s, crossing=c))
    if rejoins:
        out += [dataclasses.replace(w, time_s=w.time_s + shift) for w in current.waypoints if w.time_s >= t_e - 1e-9]
    out = [dataclasses.replace(w, index=i) for i, w in enumerate(out)]
    return dataclasses.replace(current, trajectory=traj, waypoints=tuple(out), lap_time_s=traj.duration_s)


def _replan(req: ReplanRequest, vehicle, controller, dt_s: float) -> tuple:
    """One replan: ``(seq, spliced plan or None, its TrackingReference or None, wall time s, why not)``.
    The one-shot trackable plan of the request, spliced, with the reference the controller samples
    (built here, off the flight's loops)."""
    from morphquad.control.reference import TrackingReference
    from morphquad.flight.trackable import plan_for_tracking
    from morphquad.planning.options import PlannerOptions, StageOptions

    t0 = time.perf_counter()
    try:
        opts = PlannerOptions(two_stage=False, stages=StageOptions(pieces_per_segment=REPLAN_PIECES_PER_SEGMENT))
        plan = plan_for_tracking(req.scenario, vehicle, controller, opts)
        if not plan.feasible or req.current is None:
            return (req.seq, None, None, time.perf_counter() - t0, plan.status.value)
        flown = spliced_plan(req.current, plan, req)
        ref = TrackingReference.from_trajectory(vehicle, flown.trajectory, dt_s, flatness=flown.flatness)
        return (req.seq, flown, ref, time.perf_counter() - t0, "")
    except Exception as exc:  # a failed replan keeps the current plan; the reason goes to the report
        return (req.seq, None, None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")


def _plan_main(vehicle, controller, dt_s, requests, results, priority=None) -> None:
    """The planner process: :func:`_replan` each request until a None arrives (under ``SCHED_FIFO``
    at ``priority`` when given: below the flight's loops, above everything else on the machine)."""
    import numba

    from morphquad.flight.realtime import use_realtime_scheduler

    numba.set_num_threads(1)  # the flight's processes keep the other core
    use_realtime_scheduler(priority)
    while True:
        req = requests.get()
        if req is None:
            return
        results.put(_replan(req, vehicle, controller, dt_s))


class Replanner:
    """A planner in its own process (started and warmed up by :meth:`start`); ``priority``: its
    ``SCHED_FIFO`` priority (None: the normal scheduler)."""

    def __init__(self, vehicle, controller, dt_s: float, priority: int | None = None):
        ctx = mp.get_context("spawn")
        self._requests, self._results = ctx.Queue(), ctx.Queue()
        args = (vehicle, controller, dt_s, self._requests, self._results, priority)
        self._proc = ctx.Process(target=_plan_main, args=args, daemon=True)

    def start(self, warm_up: ReplanRequest | None = None, timeout_s: float = 600.0) -> float | None:
        """Start the process; with ``warm_up``, run that replan once and wait (the planner's kernels
        for the replans' layout load or compile now, not at the first gate update).  Returns its
        wall time (None without one)."""
        self._proc.start()
        if warm_up is None:
            return None
        self._requests.put(dataclasses.replace(warm_up, seq=-1))
        _, _, _, wall, _ = self._results.get(timeout=timeout_s)
        return wall

    def submit(self, req: ReplanRequest) -> None:
        self._requests.put(req)

    def poll(self) -> list[tuple]:
        """Finished replans (non-blocking): ``(seq, spliced plan or None, its TrackingReference or
        None, planner wall time s, failure detail)``."""
        out = []
        while True:
            try:
                out.append(self._results.get_nowait())
            except Exception:  # queue.Empty
                return out

    def close(self) -> None:
        try:
            self._requests.put(None)
        except Exception:  # the process may be gone already
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.terminate()


class SyncReplanner:
    """The same interface as :class:`Replanner`, planning at once in this process: for lock-step
    flights, where simulated time stands still while the companion computes (so a replan is never
    late there; its wall time is still reported)."""

    def __init__(self, vehicle, controller, dt_s: float):
        self._args = (vehicle, controller, dt_s)
        self._done: list[tuple] = []

    def start(self, warm_up: ReplanRequest | None = None, timeout_s: float = 600.0) -> float | None:
        if warm_up is not None:
            self.submit(dataclasses.replace(warm_up, seq=-1))
            return self._done.pop()[3]
        return None

    def submit(self, req: ReplanRequest) -> None:
        self._done.append(_replan(req, *self._args))

    def poll(self) -> list[tuple]:
        out, self._done = self._done, []
        return out

    def close(self) -> None:
        """Nothing to stop."""


ANNOUNCE_LEAD_S = 1.0
"""A scheduled gate move without a time is announced this long before the plan reaches the gate (s)."""


def gate_updates(plan: PlanResult, scenario: Scenario, moves: tuple[GateMove, ...] | list[GateMove]) -> tuple:
    """The gate updates of ``moves`` on ``plan``'s lap: ``(announce lap time s, GateUpdate)`` each,
    the new centre being the scenario's plus the displacement (world frame); a move without a time
    is announced :data:`ANNOUNCE_LEAD_S` before the plan's first pass of that gate (at 0 if sooner).
    Raises ``IndexError`` naming a gate the scenario does not have."""
    from morphquad.link.messages import GateUpdate

    passes = _pass_times(plan)
    out = []
    for m in moves:
        k = int(m.gate_index)
        if not 0 <= k < len(scenario.waypoints) or k not in passes:
            raise IndexError(f"gate {k + 1} does not exist (the scenario has {len(scenario.waypoints)})")
        when = max(passes[k] - ANNOUNCE_LEAD_S, 0.0) if m.announce_s is None else float(m.announce_s)
        centre = np.asarray(scenario.waypoints[k].center_m, dtype=float) + np.asarray(m.displacement_m, dtype=float)
        out.append((when, GateUpdate(when, k, centre)))
    return tuple(sorted(out, key=lambda item: item[0]))


def warm_up_request(plan: PlanResult, scenario: Scenario) -> ReplanRequest | None:
    """A replan like the flight's (the first gate, unmoved, from the lap's first quarter of it):
    what :meth:`Replanner.start` runs to warm the planner up."""
    passes = _pass_times(plan)
    if not passes:
        return None
    return replan_request(-1, plan, scenario, 0, 0.25 * passes.get(0, 0.0), 0.0)


def with_gates_at(plan: PlanResult, centres: dict[int, np.ndarray], scenario: Scenario) -> PlanResult:
    """``plan`` judged against the gates where they are: each crossing of a waypoint in
    ``centres`` (0-based index -> new centre, world) moved by that gate's displacement from
    ``scenario``'s original (a no-op for a gate a replan already moved)."""
    out = []
    for w in plan.waypoints:
        k = w.waypoint if w.waypoint >= 0 else w.index
        if k not in centres or w.crossing is None:
            out.append(w)
            continue
        # the crossing's centre relative to its waypoint's centre (a tunnel section) is kept
        base = np.asarray(scenario.waypoints[k].center_m, dtype=float)
        section = np.asarray(w.crossing.center_m, dtype=float) - base
        target = np.asarray(centres[k], dtype=float) + section
        if np.allclose(target, w.crossing.center_m, atol=1e-9):
            out.append(w)
            continue
        c = dataclasses.replace(w.crossing, center_m=target)
        out.append(dataclasses.replace(w, center_m=target, crossing=c))
    return dataclasses.replace(plan, waypoints=tuple(out))
