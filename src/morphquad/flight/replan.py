"""Online replanning when a gate moves: a one-shot plan of the rest of the lap, in the background,
spliced into the reference without a jump.

When a gate update arrives in lap time ``t_now``, :func:`replan_request` fixes the splice time
``t_s = t_now + budget_s`` and the state the new plan starts from: where the current reference is
at ``t_s`` (position, velocity and arm length; starting from the estimate itself would put the
tracking error into the reference as a step), and the crossings still ahead of ``t_s`` with the
moved gate's centre.  The planner (the one-shot :class:`~morphquad.planning.planner.Planner`
with the tracking margins, :func:`~morphquad.flight.trackable.plan_for_tracking`) runs in a
separate process (:class:`Replanner`), so the flight's loops keep their deadlines.
:func:`splice` joins the current trajectory up to ``t_s`` and the new one from there (the same
polynomial pieces: position and velocity continuous at the joint).  A replan that fails, or
whose result arrives after ``t_s``, is dropped and the current plan kept; the report says which.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import time
from dataclasses import dataclass

import numpy as np

from morphquad.planning.polynomial import PolyTrajectory
from morphquad.planning.result import PlanResult
from morphquad.scenarios.schema import BoundaryState, Scenario


@dataclass(frozen=True)
class ReplanRequest:
    """A replan to do: ``scenario`` (the rest of the lap from the splice), due at lap time ``splice_s``,
    to be spliced into ``current`` (whose waypoint ``first_waypoint`` is the scenario's first)."""

    seq: int
    gate_index: int
    requested_s: float
    splice_s: float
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


def replan_request(
    seq: int, plan: PlanResult, scenario: Scenario, gate_index: int, now_s: float, budget_s: float
) -> ReplanRequest | None:
    """The replan of the rest of ``scenario`` (its gate ``gate_index`` already moved) from the
    reference at ``now_s + budget_s``; None when no waypoint is left after that time."""
    t_s = now_s + budget_s
    passes: dict[int, float] = {}
    for w in plan.waypoints:
        k = w.waypoint if w.waypoint >= 0 else w.index
        passes[k] = min(passes.get(k, np.inf), w.time_s)
    ahead = [i for i in range(len(scenario.waypoints)) if passes.get(i, np.inf) > t_s + 0.05]
    if not ahead or t_s >= plan.trajectory.duration_s - 0.1:
        return None
    ref = plan.trajectory.sample([t_s])
    start = BoundaryState(
        position_m=np.asarray(ref.position_m[0], dtype=float),
        velocity_mps=np.asarray(ref.velocity_mps[0], dtype=float),
        acceleration_mps2=np.asarray(ref.acceleration_mps2[0], dtype=float),
        arm_length_m=float(ref.arm_length_m[0]),
    )
    rest = dataclasses.replace(
        scenario,
        name=f"{scenario.name}:replan{seq}",
        start=start,
        waypoints=tuple(scenario.waypoints[i] for i in range(ahead[0], len(scenario.waypoints))),
    )
    return ReplanRequest(seq, gate_index, now_s, t_s, rest, ahead[0], plan)


def splice(old: PolyTrajectory, new: PolyTrajectory, t_s: float) -> PolyTrajectory:
    """``old`` on ``[0, t_s]`` then ``new`` (its time shifted by ``t_s``): the pieces of both."""
    starts = old.start_times_s
    i = int(np.clip(np.searchsorted(starts, t_s, side="right") - 1, 0, old.num_pieces - 1))
    c = np.concatenate([old.coefficients[: i + 1], new.coefficients], axis=0)
    d = np.concatenate([old.durations_s[:i], [t_s - starts[i]], new.durations_s])
    return PolyTrajectory(c, d)


def spliced_plan(current: PlanResult, new: PlanResult, t_s: float, first_waypoint: int) -> PlanResult:
    """The plan flown: ``current`` until ``t_s``, ``new`` after (its crossings renumbered and retimed)."""
    traj = splice(current.trajectory, new.trajectory, t_s)
    kept = [w for w in current.waypoints if w.time_s <= t_s]
    n = len(kept)
    later = []
    for j, w in enumerate(new.waypoints):
        wp = (w.waypoint if w.waypoint >= 0 else w.index) + first_waypoint
        c = None if w.crossing is None else dataclasses.replace(w.crossing, waypoint=wp)
        later.append(dataclasses.replace(w, index=n + j, waypoint=wp, time_s=w.time_s + t_s, crossing=c))
    return dataclasses.replace(current, trajectory=traj, waypoints=tuple(kept + later), lap_time_s=traj.duration_s)


def _replan(req: ReplanRequest, vehicle, controller, dt_s: float) -> tuple:
    """One replan: ``(seq, spliced plan or None, its TrackingReference or None, wall time s, why not)``.
    The one-shot trackable plan of the request, spliced, with the reference the controller samples
    (built here, off the flight's loops)."""
    from morphquad.control.reference import TrackingReference
    from morphquad.flight.trackable import plan_for_tracking
    from morphquad.planning.options import PlannerOptions

    t0 = time.perf_counter()
    try:
        plan = plan_for_tracking(req.scenario, vehicle, controller, PlannerOptions(two_stage=False))
        if not plan.feasible or req.current is None:
            return (req.seq, None, None, time.perf_counter() - t0, plan.status.value)
        flown = spliced_plan(req.current, plan, req.splice_s, req.first_waypoint)
        ref = TrackingReference.from_trajectory(vehicle, flown.trajectory, dt_s, flatness=flown.flatness)
        return (req.seq, flown, ref, time.perf_counter() - t0, "")
    except Exception as exc:  # a failed replan keeps the current plan; the reason goes to the report
        return (req.seq, None, None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")


def _plan_main(vehicle, controller, dt_s, requests, results) -> None:
    """The planner process: :func:`_replan` each request until a None arrives."""
    import numba

    numba.set_num_threads(1)  # the flight's processes keep the other core
    while True:
        req = requests.get()
        if req is None:
            return
        results.put(_replan(req, vehicle, controller, dt_s))


class Replanner:
    """A planner in its own process (started and warmed up by :meth:`start`)."""

    def __init__(self, vehicle, controller, dt_s: float):
        ctx = mp.get_context("spawn")
        self._requests, self._results = ctx.Queue(), ctx.Queue()
        args = (vehicle, controller, dt_s, self._requests, self._results)
        self._proc = ctx.Process(target=_plan_main, args=args, daemon=True)

    def start(self, warm_up: Scenario | None = None, timeout_s: float = 300.0) -> float | None:
        """Start the process; with ``warm_up``, plan it once and wait (compiles or loads the kernels).
        Returns the warm-up plan's wall time (None without one)."""
        self._proc.start()
        if warm_up is None:
            return None
        self._requests.put(ReplanRequest(-1, -1, 0.0, 0.0, warm_up, 0))
        seq, _, _, wall, _ = self._results.get(timeout=timeout_s)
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

    def start(self, warm_up: Scenario | None = None, timeout_s: float = 300.0) -> float | None:
        return None

    def submit(self, req: ReplanRequest) -> None:
        self._done.append(_replan(req, *self._args))

    def poll(self) -> list[tuple]:
        out, self._done = self._done, []
        return out

    def close(self) -> None:
        """Nothing to stop."""
