"""Golden results that hold on any machine.

The planner is chaotic: its iterates follow the CPU's and the BLAS's rounding, so the exact plans
(``benchmarks/golden.py``, 29 plans bit for bit) belong to one machine.  What holds everywhere:

* the cost and gradient of the planning problem at its initial guess, a fixed sequence of
  arithmetic without BLAS, to 1e-9 relative (a changed formula, bundle or slot moves them by far
  more), in both penalty modes (smoothed L1 and the augmented Lagrangian with multipliers);
* the laps of cheap plans within 1.5 % and their verdicts (measured spread across machines:
  up to 0.7 %: the seven-stage one-shot lap 14.616 s here, 14.71 s on another).
"""

import numpy as np
import pytest

from morphquad.model import get_preset
from morphquad.model.vehicle_file import load_vehicle
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.options import GuessOptions, MarginOptions, SmoothedL1Options
from morphquad.planning.problem.guess import initial_guess
from morphquad.planning.problem.setup import PlanSetup
from morphquad.scenarios import load_scenario
from morphquad.scenarios.random import scenario_or_random_track

# (scenario, preset or None for the scenario's, morphing, pieces per segment, plan yaw):
# (sum of x0, smoothed-L1 cost, |gradient|_1, ALM cost, gradient . r, worst sampled violation)
COST_AT_GUESS = {
    ("split-s", "cpc", False, 1, True): (
        57.104674873831655,
        31.08150627240079,
        28.48566211269212,
        29.17865199668664,
        -2.4457562708870375,
        0.0,
    ),
    ("paper-fig3-seven-stage", "morphing", True, 2, False): (
        22.284055890881064,
        17.188750593440332,
        17.446437913191442,
        16.36523096544845,
        -1.707454069734596,
        0.1870352893213112,
    ),
    ("slot", None, True, 2, False): (
        5.887167038748563,
        3.934396118982014,
        3.512950702821293,
        15.174211372951227,
        -13.401310471633897,
        0.6208129977187896,
    ),
}


def _problem(name, preset, morphing, pieces, yaw):
    """The problem of one stage as the planner sets it up (smoothed-L1 width 0.1, constraint
    margin 0.003, 16 samples per piece)."""
    sc = load_scenario(name)
    v = get_preset(preset) if preset else load_vehicle(sc.vehicle)
    opts = PlannerOptions(
        rigid=not morphing,
        plan_yaw=yaw,
        solver=SmoothedL1Options(smoothing=0.1),
        margins=MarginOptions(constraint_margin=0.003),
    )
    setup = PlanSetup.build(sc, v, sc.limits, opts)
    return sc, v, setup.gates, setup.problem(pieces)


@pytest.mark.parametrize("case", list(COST_AT_GUESS))
def test_cost_and_gradient_at_the_initial_guess(case):
    sc, v, g, pr = _problem(*case)
    x = initial_guess(pr, sc, g, GuessOptions(), v)
    f0, g0 = pr.cost_and_gradient(x)
    rng = np.random.default_rng(7)
    pr.rho = 30.0
    pr.multipliers[...] = rng.uniform(0.0, 1.0, size=pr.multipliers.shape)
    f1, g1 = pr.cost_and_gradient(x)
    got = (float(np.sum(x)), f0, float(np.abs(g0).sum()), f1, float(g1 @ rng.normal(size=x.size)))
    np.testing.assert_allclose(got, COST_AT_GUESS[case][:5], rtol=1e-9)
    assert pr.update_multipliers() == pytest.approx(COST_AT_GUESS[case][5], rel=1e-9, abs=1e-12)


# (scenario, rigid): lap of the one-shot plan on the machine the 29-plan record was made on
ONE_SHOT_LAPS = {
    ("paper-fig2-b", False): 1.7684967829750144,
    ("paper-fig2-c", True): 2.155638902040765,
    ("paper-fig3-seven-stage", False): 14.616397151804872,
}


@pytest.mark.parametrize("key", list(ONE_SHOT_LAPS))
def test_one_shot_laps_within_tolerance(key):
    name, rigid = key
    sc = scenario_or_random_track(name)
    res = Planner(PlannerOptions(rigid=rigid, two_stage=False)).plan(sc, load_vehicle(sc.vehicle))
    assert res.feasible
    assert res.lap_time_s == pytest.approx(ONE_SHOT_LAPS[key], rel=0.015)
