"""Point-mass minimum-time reference (optional extra; skipped with a reason when absent)."""

import json

import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.model import get_preset
from morphquad.planning import Planner
from morphquad.planning.reference import BoundOptions, point_mass_bound, reference_available
from morphquad.scenarios import load_scenario

pytestmark = pytest.mark.skipif(not reference_available(), reason="optional extra 'reference' (casadi) not installed")


def test_seven_stage_bound_matches_spec_notes():
    r = point_mass_bound(
        load_scenario("paper-fig3-seven-stage"), get_preset("morphing"), options=BoundOptions(use_thrust_floor=False)
    )
    assert r.success
    assert r.lap_time_s == pytest.approx(10.04, abs=0.05)  # SPEC-NOTES: 10.04 s, 87.0 m at thrust-to-weight 2
    assert r.path_length_m == pytest.approx(87.0, abs=0.5)


@pytest.mark.parametrize(
    "name, rigid", [("paper-fig2-a", False), ("paper-fig2-a", True), ("paper-fig3-seven-stage", False)]
)
def test_bound_is_below_the_planner(name, rigid):
    from morphquad.planning import PlannerOptions

    sc, v = load_scenario(name), get_preset("morphing")
    plan = Planner(PlannerOptions(rigid=rigid, two_stage=False)).plan(sc, v)
    b = point_mass_bound(sc, v, options=BoundOptions(rigid=rigid))
    assert b.success and b.lap_time_s < plan.lap_time_s


def test_bound_cli_and_plan_gap():
    res = CliRunner().invoke(app, ["bound", "paper-fig2-b", "--json"])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["success"] and d["lower_bound_s"] > 0
    res = CliRunner().invoke(app, ["plan", "paper-fig2-b", "--json", "--fast"])
    assert "lower_bound_s" not in json.loads(res.stdout)  # the bound never runs unasked
    res = CliRunner().invoke(app, ["plan", "paper-fig2-b", "--json", "--fast", "--bound"])
    p = json.loads(res.stdout)
    assert p["lower_bound_s"] == pytest.approx(d["lower_bound_s"], rel=1e-6)
    assert p["optimality_gap_pct"] > 0


def test_full_dynamics_optimum_between_bound_and_plan():
    """The point-mass problem relaxes the full-dynamics one, and our plan is one of its feasible
    points: bound <= full optimum <= plan, on a hop where rotation matters."""
    from morphquad.planning import PlannerOptions
    from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum

    sc, v = load_scenario("paper-fig2-b"), get_preset("morphing")
    plan = Planner(PlannerOptions(rigid=True)).plan(sc, v)
    full = full_dynamics_optimum(sc, v, plan, options=FullBoundOptions(rigid=True, intervals_per_segment=10))
    b = point_mass_bound(sc, v, options=BoundOptions(rigid=True))
    assert full.success, full.status
    assert b.lap_time_s < full.lap_time_s < plan.lap_time_s
    assert full.segment_times_s.shape == (2,)
    # the solution is a real flight: thrusts in range, ends at the goal
    assert v.rotor_thrust_min_n - 1e-6 <= full.rotor_thrust_n.min()
    assert full.rotor_thrust_n.max() <= v.rotor_thrust_max_n + 1e-6
    assert full.positions_m[-1] == pytest.approx(sc.end.position_m, abs=1e-6)
    wp = sc.waypoints[0]
    k = full.rotor_thrust_n.shape[0] // 2
    assert (
        abs(float(((full.positions_m[k] - wp.center_m) ** 2).sum() ** 0.5)) <= wp.radius_m - v.arm_length_max_m + 1e-6
    )


def test_full_optimum_of_the_morphing_vehicle_uses_the_arm():
    """The morphing NLP (arm length, rate and servo angle as states, eq. 4): faster than the
    one-shot plan it starts from, the arm within its range and contracted for the 0.3 m hole."""
    from morphquad.planning import PlannerOptions
    from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum

    sc, v = load_scenario("paper-fig2-a"), get_preset("morphing")
    plan = Planner(PlannerOptions(two_stage=False)).plan(sc, v)
    full = full_dynamics_optimum(sc, v, plan, options=FullBoundOptions(intervals_per_segment=6))
    assert full.success, full.status
    assert full.lap_time_s < plan.lap_time_s
    assert v.arm_length_min_m - 1e-6 <= full.arm_length_m.min() < v.arm_length_max_m - 0.02
    assert full.arm_length_m.max() <= v.arm_length_max_m + 1e-6


def test_full_optimum_slower_than_its_warm_start_is_no_reference():
    """A local solution worse than the feasible plan it started from must not pass as the optimum."""
    import dataclasses

    from morphquad.planning import PlannerOptions
    from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum

    sc, v = load_scenario("paper-fig2-c"), get_preset("morphing")
    plan = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(sc, v)
    claimed = dataclasses.replace(plan, lap_time_s=0.5 * plan.lap_time_s)  # as if the plan were twice as fast
    full = full_dynamics_optimum(sc, v, claimed, options=FullBoundOptions(rigid=True, intervals_per_segment=8))
    assert not full.success and "slower than the warm start" in full.status


def test_full_bound_refuses_planar_gates():
    from morphquad.errors import OptionsError
    from morphquad.planning.reference import full_dynamics_optimum

    with pytest.raises(OptionsError, match="ball waypoints"):
        full_dynamics_optimum(load_scenario("slot"), get_preset("morphing"))
    res = CliRunner().invoke(app, ["plan", "slot", "--full-bound", "--json"])
    assert res.exit_code == 2 and "planar gates" in res.output


def test_full_optimum_tries_the_next_barrier_update_when_ipopt_fails():
    """A failed IPOPT solve is tried again from the same warm start with the next barrier update
    (both named in the status when both fail); a single entry tries once; an unknown one raises."""
    pytest.importorskip("casadi")
    from morphquad.errors import OptionsError
    from morphquad.planning import PlannerOptions
    from morphquad.planning.reference import FullBoundOptions, full_dynamics_optimum

    sc, v = load_scenario("paper-fig2-c"), get_preset("morphing")
    plan = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(sc, v)
    tight = dict(rigid=True, intervals_per_segment=6, max_iterations=3)
    both = full_dynamics_optimum(sc, v, plan, options=FullBoundOptions(**tight))
    once = full_dynamics_optimum(sc, v, plan, options=FullBoundOptions(**tight, barrier_updates=("monotone",)))
    assert not both.success and not once.success
    assert both.status.startswith("adaptive: ") and "; monotone: " in both.status, both.status
    assert "adaptive" not in once.status, once.status
    with pytest.raises(OptionsError, match="barrier_updates"):
        FullBoundOptions(barrier_updates=("quality-function",))
