"""The companion's online replanning: gate updates in, replans requested, finished ones spliced
into the controller's reference when they are in time (:mod:`morphquad.flight.replan` plans them;
:class:`~morphquad.flight.companion.Companion` feeds this from its lap)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from morphquad.link.messages import GateUpdate
from morphquad.planning.result import PlanResult


class GateReplans:
    """What the gate updates of one flight did to its plan.

    Parameters
    ----------
    plan : PlanResult
        The plan flown at the start.
    scenario : Scenario or None
        Its scenario (without it gate updates are reported and ignored).
    replanner : Replanner or SyncReplanner or None
        Where replans run; None: gate updates are ignored.
    budget_s : float
        A replan is spliced in this long after its gate update, or dropped
        (``RealtimeOptions.replan_budget_s``).
    event : callable(str)
        Where the replans' events go (the companion's event log).
    wall : callable() -> float
        The companion's clock, s (replan latencies).

    Attributes
    ----------
    flown_plan : PlanResult    the plan with the spliced replans in
    replans : list of ReplanOutcome
    schedule : list of (lap time s, GateUpdate)   the scenario's own gate moves, not yet announced
    """

    def __init__(self, plan: PlanResult, scenario, replanner, budget_s: float, event: Callable, wall: Callable):
        self.flown_plan = plan
        self.scenario = scenario
        self._original = scenario
        self.replanner = replanner
        self.budget_s = budget_s
        self._event, self._wall = event, wall
        self.replans: list = []
        self.pending: dict[int, tuple] = {}
        self._centres: dict[int, np.ndarray] = {}
        self._spliced: set[int] = set()  # gates whose latest move a splice took in
        self.schedule: list = []
        if scenario is not None and scenario.gate_moves:
            from morphquad.flight.replan import gate_updates

            self.schedule = list(gate_updates(plan, scenario, scenario.gate_moves))

    def is_new(self, ev: GateUpdate) -> bool:
        """True unless ``ev`` repeats the gate's last update (within 0.1 mm); records it."""
        last = self._centres.get(ev.gate_index)
        if last is not None and np.allclose(last, ev.center_m, atol=1e-4):
            return False
        self._centres[ev.gate_index] = np.asarray(ev.center_m, dtype=float)
        self._spliced.discard(ev.gate_index)
        return True

    def request(self, ev: GateUpdate, now_s: float) -> None:
        """Ask for a replan of the rest of the lap from lap time ``now_s`` (or say why not)."""
        from morphquad.flight.replan import ReplanOutcome, moved, replan_request

        if self.scenario is None or self.replanner is None or not 0 <= ev.gate_index < len(self.scenario.waypoints):
            self._event(f"gate {ev.gate_index + 1} update ignored (no scenario or replanner, or no such gate)")
            return
        self.scenario = moved(self.scenario, ev.gate_index, ev.center_m)
        seq = len(self.replans) + len(self.pending)
        req = replan_request(seq, self.flown_plan, self.scenario, ev.gate_index, now_s, self.budget_s)
        if req is None:
            self.replans.append(
                ReplanOutcome(seq, ev.gate_index, "too_late_to_try", now_s, now_s, 0.0, "no gate left ahead")
            )
            self._event(f"gate {ev.gate_index + 1} moved too late to replan: current plan kept")
            return
        self.pending[seq] = (req, self._wall())
        self.replanner.submit(req)
        self._event(f"gate {ev.gate_index + 1} moved: replan {seq} requested, splice at lap time {req.splice_s:.3f} s")

    def poll(self, controller, now_s: float, period_s: float) -> None:
        """Splice finished replans into ``controller`` when in time (more than ``period_s`` before
        their splice at lap time ``now_s``); keep the current plan otherwise (reported)."""
        from morphquad.flight.replan import ReplanOutcome

        assert self.replanner is not None
        for seq, flown, ref, planner_s, detail in self.replanner.poll():
            if seq not in self.pending:
                continue
            req, asked = self.pending.pop(seq)
            latency = self._wall() - asked
            if flown is None:
                status = "failed"
            elif now_s >= req.splice_s - period_s:
                status, detail = "late", f"ready at lap time {now_s:.3f} s, splice was {req.splice_s:.3f} s"
            else:
                controller.splice(ref, [w.time_s for w in flown.waypoints])
                self.flown_plan = flown
                self._spliced.add(req.gate_index)
                status = "spliced"
            self.replans.append(
                ReplanOutcome(seq, req.gate_index, status, req.requested_s, req.splice_s, latency, detail)
            )
            kept = "" if status == "spliced" else ": current plan kept"
            self._event(f"replan {seq} {status} after {1e3 * latency:.0f} ms (planner {1e3 * planner_s:.0f} ms){kept}")

    def judged_plan(self) -> PlanResult:
        """The plan flown, its gates where they were when flown (moved ones moved, replanned or not)."""
        stale = {k: c for k, c in self._centres.items() if k not in self._spliced}
        if not stale or self._original is None:
            return self.flown_plan
        from morphquad.flight.replan import with_gates_at

        return with_gates_at(self.flown_plan, stale, self._original)
