"""The ``plan-map`` sweep task and the built-in ``maps`` sweep (kinds x seeds)."""

from __future__ import annotations

import json

import pytest

from morphquad.errors import InputFileError
from morphquad.maps.kinds import builtin_kinds
from morphquad.sweep.cases import run_case, scenario_name
from morphquad.sweep.loading import load_sweep
from morphquad.sweep.spec import parse_sweep


def test_the_builtin_maps_sweep_crosses_every_kind_with_seeds_and_both_modes():
    spec = load_sweep("maps")
    cases = spec.cases()
    assert spec.file.task == "plan-map" and len(cases) == len(builtin_kinds()) * 5 * 2
    names = {scenario_name(c.mapping) for c in cases}
    assert names == {f"map-{k}-{s}" for k in builtin_kinds() for s in range(5)}
    assert {c.mapping["planner.rigid"] for c in cases} == {False, True}


def test_a_sweep_names_a_scenario_or_a_map_kind_not_both():
    text = 'name = "x"\ntask = "plan-map"\n[base]\nscenario = "slot"\n"map.kind" = "forest"\n'
    with pytest.raises(InputFileError, match="not both"):
        parse_sweep(text, "x.toml")
    assert len(parse_sweep('name = "x"\n[base]\n"map.kind" = "pipe"\n', "x.toml").cases()) == 1


@pytest.fixture(scope="module")
def hole(hole_file):
    return str(hole_file)


def test_a_plan_map_row_holds_the_stage_times_and_the_map_clearance(hole):
    row = run_case({"scenario": hole, "task": "plan-map", "seed": 0})
    assert row["status"] == "feasible", row["error"]
    stages = [row[f"plan.map.stages_s.{k}_s"] for k in ("index", "grid", "route", "corridor", "optimise", "verdict")]
    assert all(s > 0 for s in stages) and row["plan.map.stages_s.total_s"] == pytest.approx(sum(stages))
    assert row["plan.map.clearance.distance_m"] >= row["plan.map.clearance.margin_m"] >= 0.02
    assert row["plan.map.polytopes"] >= 2 and row["plan.map.points"] > 1000


def test_no_passage_is_a_status_naming_where_the_search_stopped(hole):
    row = run_case({"scenario": hole, "task": "plan-map", "planner.rigid": True, "seed": 0})
    assert row["status"] == "no_passage" and "stopped at" in row["error"]
    at = json.loads(row["map.stopped_at_m"])
    assert abs(at[0] - 3.0) < 0.5  # at the wall


def test_plan_map_refuses_a_scenario_without_a_map():
    row = run_case({"scenario": "paper-fig2-a", "task": "plan-map", "seed": 0})
    assert row["status"] == "error" and "needs a map scenario" in row["error"]
