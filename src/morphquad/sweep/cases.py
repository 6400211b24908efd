"""One sweep case, run anywhere (a Dask worker, or in process): parameters in, one flat row out.

A row holds ``case_id``, ``vehicle_json`` (the full vehicle), ``scenario_source``, ``status``
(``feasible`` / ``infeasible`` for a plan, ``no_passage`` for a ``plan-map`` case whose map has
no passage for the smallest frame, ``passed`` /
``missed_gate`` / ``diverged`` / ``collided`` for a flight, ``refused`` when the input is impossible -- a gate no
arm can pass --, ``error`` for anything else, with ``error`` the message), ``wall_time_s``, the
parameters as ``param.<field>`` and every number of ``plan --json`` (``plan.<key>``) and
``track --json`` (``flight.<key>``), nested keys joined with dots, lists as JSON text.
A failed case is a row, never an exception.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from typing import Any

PLAN_STATUSES = ("feasible", "infeasible", "no_passage")
FLIGHT_STATUSES = ("passed", "missed_gate", "diverged", "collided")


def flatten(obj: Any, prefix: str, out: dict[str, Any]) -> dict[str, Any]:
    """Nested dicts to dotted keys; lists (and lists of dicts) become JSON text."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            flatten(v, f"{prefix}.{k}" if prefix else str(k), out)
    elif isinstance(obj, (list, tuple)):
        out[prefix] = json.dumps(json.loads(_json(obj)))
    elif obj is None or isinstance(obj, (bool, int, str)):
        out[prefix] = obj
    elif isinstance(obj, float):
        out[prefix] = obj if math.isfinite(obj) else None
    else:
        try:
            f = float(obj)
            out[prefix] = f if math.isfinite(f) else None
        except (TypeError, ValueError):
            out[prefix] = str(obj)
    return out


def _json(obj: Any) -> str:
    from morphquad.io_utils import to_json

    return to_json(obj)


SCENARIO_KEYS = ("scenario", "vehicle", "map.kind", "map.seed")
"""The parameters the scenario (and the model vehicle's base) of a case depend on."""


def scenario_name(params: dict[str, Any]) -> str:
    """The scenario of a case: ``scenario``, or the generated map ``map-<map.kind>-<map.seed>``."""
    if "map.kind" in params:
        return f"map-{params['map.kind']}-{params.get('map.seed', 0)}"
    return str(params["scenario"])


def build_scenario(params: dict[str, Any]):
    """The scenario of a case and its model vehicle before ``vehicle.*`` overrides."""
    from morphquad.model.vehicle_file import load_vehicle
    from morphquad.scenarios.random import scenario_or_random_track

    sc = scenario_or_random_track(scenario_name(params), params.get("vehicle"))
    return sc, load_vehicle(sc.vehicle)


def build_model(base: Any, params: dict[str, Any]):
    """``base`` with the case's ``vehicle.<field>`` overrides (validated)."""
    from morphquad.errors import OptionsError

    over = {k[8:]: v for k, v in params.items() if k.startswith("vehicle.")}
    if not over:
        return base
    try:
        changes: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in over.items()}
        return dataclasses.replace(base, **changes)
    except (TypeError, ValueError) as exc:
        raise OptionsError(f"vehicle override {over}: {exc}") from None


def build_planner(params: dict[str, Any]):
    """The case's :class:`~morphquad.planning.options.PlannerOptions` (``planner.<field>``)."""
    from morphquad.planning.options import PlannerOptions

    return PlannerOptions.from_mapping({k[8:]: v for k, v in params.items() if k.startswith("planner.")})


def build_flight(params: dict[str, Any]):
    """``(condition, controller options, seed)`` of a case (validated, names refused by name)."""
    from morphquad.control import ControllerOptions
    from morphquad.errors import OptionsError
    from morphquad.flight.conditions import Condition, condition
    from morphquad.sim.sensors import sensor_preset

    cond = condition(str(params["condition"])) if "condition" in params else Condition(name="custom", description="")
    cov: dict[str, Any] = {k[6:]: float(v) for k, v in params.items() if k.startswith("plant.")}
    for k in ("sensors", "plant"):
        if k in params:
            cov[k] = str(params[k])
    if "disturbance_mps2" in params:
        cov["disturbance_mps2"] = float(params["disturbance_mps2"])
    if cov:
        cond = dataclasses.replace(cond, **cov)
    ck: dict[str, Any] = {"kind": str(params.get("controller", cond.controller))}
    if "controller.tilt_max_deg" in params:
        ck["tilt_max_rad"] = math.radians(float(params["controller.tilt_max_deg"]))
    copts = ControllerOptions(**ck)
    seed = int(params.get("seed", 0))
    if seed < 0:
        raise OptionsError(f"seed must be >= 0, got {seed}")
    sensor_preset(cond.sensors)  # refuses an unknown preset by name
    if cond.plant not in ("morphquad", "rotorpy", "rotorpy-aero"):
        raise OptionsError(f"plant must be morphquad, rotorpy or rotorpy-aero, got {cond.plant!r}")
    return cond, copts, seed


def build(params: dict[str, Any]):
    """The objects of a case: ``(scenario, model vehicle, planner options, condition, controller
    options, seed, task)``.  Raises the library's typed errors on a bad value (named)."""
    sc, base = build_scenario(params)
    model = build_model(base, params)
    popts = build_planner(params)
    cond, copts, seed = build_flight(params)
    return sc, model, popts, cond, copts, seed, str(params.get("task", "plan+track"))


def run_case(params: dict[str, Any]) -> dict[str, Any]:
    """Run one case (module docstring); never raises for a failed case."""
    from morphquad.errors import InfeasibleProblemError, InputError, MorphquadError
    from morphquad.sweep.spec import Case

    case = Case(tuple(sorted(params.items())))
    row: dict[str, Any] = {"case_id": case.case_id, "status": "error", "error": ""}
    for k, v in params.items():
        row[f"param.{k}"] = v
    t0 = time.perf_counter()
    try:
        sc, model, popts, cond, copts, seed, task = build(params)
        from morphquad.model.vehicle_file import vehicle_to_mapping

        # enough to rerun the case: the full vehicle and where the scenario came from
        row["vehicle_json"] = json.dumps(json.loads(_json(vehicle_to_mapping(model))), sort_keys=True)
        row["scenario_source"] = sc.source or sc.name
        if task in ("plan", "plan-map"):
            _plan_case(sc, model, popts, task, row)
        else:
            from morphquad.flight.conditions import fly_condition
            from morphquad.report.flight_report import flight_summary
            from morphquad.report.plan_report import plan_summary

            done = fly_condition(sc, model, cond, seed=seed, controller=copts, planner_options=popts)
            if task == "plan+track":
                s = plan_summary(done.plan)
                s.pop("provenance", None)
                flatten(s, "plan", row)
            else:
                row["plan.lap_time_s"] = done.plan.lap_time_s
            f = flight_summary(done.flight)
            f.pop("provenance", None)
            f.pop("plan", None)
            flatten(f, "flight", row)
            row["status"] = done.flight.status.value
    except InfeasibleProblemError as exc:
        row["status"], row["error"] = "refused", str(exc)
    except (InputError, MorphquadError) as exc:
        row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a failed case is a row, never a lost sweep
        row["status"], row["error"] = "error", f"{type(exc).__name__}: {exc}"
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def _plan_case(sc, model, popts, task: str, row: dict[str, Any]) -> None:
    """Plan the case into ``row`` (``plan-map``: a map scenario only; no passage is a status)."""
    from morphquad.errors import NoPassageError, OptionsError
    from morphquad.planning import Planner
    from morphquad.report.plan_report import plan_summary

    if task == "plan-map" and sc.map is None:
        raise OptionsError(f"task plan-map needs a map scenario; {sc.name!r} has no [map]")
    try:
        res = Planner(popts).plan(sc, model)
    except NoPassageError as exc:
        if task != "plan-map":
            raise
        row["status"], row["error"] = "no_passage", str(exc)
        row["map.stopped_at_m"] = json.dumps(list(exc.stopped_at_m))
        return
    s = plan_summary(res)
    s.pop("provenance", None)
    flatten(s, "plan", row)
    row["status"] = res.status.value


def cost_estimate(params: dict[str, Any]) -> float:
    """A rough relative cost of a case, to start the longest first (a shorter sweep on several
    workers: longest-processing-time-first scheduling).  The straight-line length in m from the
    start through the waypoint centres to the end, times 4 for a flight, times 2 more for a
    RotorPy plant (the aerodynamic condition also flies an identification lap).  0 when the
    scenario does not load (the case will report why)."""
    try:
        import numpy as np

        from morphquad.scenarios.random import scenario_or_random_track

        sc = scenario_or_random_track(scenario_name(params), params.get("vehicle"))
        pts = np.array([sc.start.position_m, *(w.center_m for w in sc.waypoints), sc.end.position_m], dtype=float)
        cost = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    except Exception:  # an estimate only
        return 0.0
    if str(params.get("task", "plan+track")) != "plan":
        cost *= 4.0
        plant = str(params.get("plant", ""))
        if (
            plant.startswith("rotorpy")
            or "aero" in str(params.get("condition", ""))
            or "all at once" in str(params.get("condition", ""))
        ):
            cost *= 2.0
    return cost


def warm_worker() -> str:
    """Load the planner's and controller's compiled kernels in this process (a worker's first task
    would otherwise pay it); returns the process id."""
    import os

    from morphquad.model import get_preset
    from morphquad.planning import Planner, PlannerOptions
    from morphquad.scenarios import load_scenario

    Planner(PlannerOptions(two_stage=False)).plan(load_scenario("paper-fig2-a"), get_preset("morphing"))
    return str(os.getpid())
