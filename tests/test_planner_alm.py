"""The augmented-Lagrangian penalty, the rotation-based refinement and the issue's planner targets."""

import numpy as np
import pytest

from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.options import AlmOptions, SmoothedL1Options, StageOptions
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.gates import gate_set
from morphquad.planning.problem.guess import initial_guess as _initial_guess
from morphquad.planning.problem.guess import pieces_by_rotation as _pieces_by_rotation
from morphquad.planning.problem.trajectory_problem import TrajectoryProblem, boundary_rows
from morphquad.planning.solve.lbfgs import LbfgsOptions, minimize_lbfgs
from morphquad.scenarios import load_scenario
from morphquad.scenarios.schema import Limits


def _problem(name, vehicle, morphing, pieces, limits=Limits(), yaw=False, kappa=8):
    sc, v = load_scenario(name), get_preset(vehicle)
    opts = PlannerOptions()
    arm = v.arm_length_max_m
    g = gate_set(sc, v, clearance_margin_m=1e-3, r_floor_m=opts.margins.r_floor_m, morphing=morphing, fixed_arm=arm)
    cs = ConstraintSet(v, limits, morphing=morphing, margin=0.003)
    pr = TrajectoryProblem(
        v,
        cs,
        boundary_rows(sc.start, arm, 4),
        boundary_rows(sc.end, arm, 4),
        g,
        pieces_per_segment=pieces,
        morphing=morphing,
        fixed_arm_m=arm,
        s=4,
        samples_per_piece=kappa,
        smoothing=0.01,
        energy_weight=0.0,
        free_end_arm=morphing,
        plan_yaw=yaw,
    )
    return sc, v, g, opts, pr


@pytest.mark.parametrize(
    "name, vehicle, morphing, pieces, yaw",
    [
        ("paper-fig2-b", "morphing", True, [1, 3], False),
        ("paper-fig3-seven-stage", "morphing", True, [1, 2, 1, 3, 1, 1, 2, 1], False),
        ("paper-fig2-a", "cpc", False, [2, 1], True),
    ],
)
def test_alm_cost_gradient_matches_finite_differences(name, vehicle, morphing, pieces, yaw):
    """The PHR terms (rho > 0, multipliers > 0) and uneven pieces per segment keep an exact gradient."""
    sc, v, g, opts, pr = _problem(
        name, vehicle, morphing, pieces, Limits(max_body_rate_radps=1.5) if yaw else Limits(), yaw
    )
    rng = np.random.default_rng(5)
    pr.rho = 50.0
    pr.multipliers[...] = rng.uniform(0.0, 2.0, size=pr.multipliers.shape)
    x = _initial_guess(pr, sc, g, opts.guess, v) + 0.1 * rng.normal(size=pr.layout.size)
    f, grad = pr.cost_and_gradient(x)
    h = 1e-6
    fd = np.array(
        [(pr.cost_and_gradient(x + h * e)[0] - pr.cost_and_gradient(x - h * e)[0]) / (2 * h) for e in np.eye(x.size)]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-6 * (1 + np.abs(fd).max()))


def test_multiplier_update_and_resampling():
    _, _, _, _, pr = _problem("paper-fig2-a", "morphing", True, 1, kappa=4)
    pr.rho = 10.0
    pr.violations[...] = -1.0
    pr.violations[0, 0, 0, 2, 1] = 0.3  # piece 0, sub-interval 0, row 0, node 2, rotor 1
    worst = pr.update_multipliers()
    assert worst == pytest.approx(0.3) and pr.multipliers.max() == pytest.approx(3.0)
    assert np.count_nonzero(pr.multipliers) == 1
    pr.multipliers[0, 0, 0, 3, 1] = 1.0  # neighbours 3.0 at node 2 and 1.0 at node 3
    pr.set_samples(8)  # doubled: old nodes kept, the new ones in between take the mean
    lam = pr.multipliers[0, 0, 0, :, 1]
    assert lam.shape == (9,) and lam[4] == 3.0 and lam[6] == 1.0 and lam[5] == 2.0 and lam[3] == 1.5
    pr.set_samples(5)  # not a refinement: restart at zero
    assert not pr.multipliers.any()


@pytest.mark.parametrize("kappa", [4, 5])
def test_refining_one_piece_splits_its_nodes_and_keeps_the_others(kappa):
    """``refine_samples``: a multiplier field linear in the piece's time stays the same field on the
    new sub-intervals (a node kept keeps its value, a new one the mean of its neighbours); the other
    pieces are untouched; a piece refined twice has four sub-intervals."""
    _, _, _, _, pr = _problem("paper-fig2-a", "morphing", True, 1, kappa=kappa)
    tau = np.linspace(0.0, 1.0, kappa + 1)
    pr.multipliers[0, 0] = 1.0 + 2.0 * tau[None, :, None]
    pr.multipliers[1, 0] = 7.0
    pr.refine_samples([0])
    assert pr.samples_per_piece.tolist() == [2 * kappa, kappa]
    assert pr.multipliers.shape[1] == 2 and not pr.multipliers[1, 1].any()
    for q in range(2):
        want = 1.0 + 2.0 * (q + tau) / 2  # the same line in the piece's time
        np.testing.assert_allclose(
            pr.multipliers[0, q], np.broadcast_to(want[None, :, None], pr.multipliers[0, q].shape)
        )
    assert np.all(pr.multipliers[1, 0] == 7.0)
    pr.refine_samples([0])
    assert pr.samples_per_piece.tolist() == [4 * kappa, kappa] and pr.multipliers.shape[1] == 4
    for q in range(4):
        want = 1.0 + 2.0 * (q + tau) / 4  # the same line in the piece's time
        np.testing.assert_allclose(
            pr.multipliers[0, q], np.broadcast_to(want[None, :, None], pr.multipliers[0, q].shape)
        )


def test_one_shot_split_s_refines_the_flips_before_the_constraints_converge():
    """Split-S (one-shot, ``cpc``): the flips' body-rate peaks fall between 16 samples, so those
    pieces get more samples early (``resolve_rounds``); the plan is feasible, and it needs fewer
    iterations than without (measured 211 vs 249, the same with numba 0.60 and 0.68, compiled
    fresh or loaded from the cache)."""
    sc, v = load_scenario("split-s"), get_preset("cpc")
    res = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(sc, v)
    late = Planner(PlannerOptions.from_mapping(dict(rigid=True, two_stage=False, resolve_rounds=0))).plan(sc, v)
    assert res.feasible and late.feasible, (res.violated, late.violated)
    assert res.lap_time_s <= 20.95
    assert res.iterations < late.iterations


def test_lbfgs_memory_warm_start_saves_iterations():
    a = np.diag(np.geomspace(1.0, 1e3, 30))

    def f(x):
        return 0.5 * x @ a @ x, a @ x

    opts = LbfgsOptions(gradient_tolerance=1e-9, relative_decrease=0.0)
    cold = minimize_lbfgs(f, np.ones(30), opts)
    warm = minimize_lbfgs(f, np.full(30, 0.5), opts, cold.memory)
    fresh = minimize_lbfgs(f, np.full(30, 0.5), opts)
    assert warm.iterations < fresh.iterations


def test_rotation_allocation_gives_flips_more_pieces():
    sc, v = load_scenario("split-s"), get_preset("cpc")
    coarse = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(sc, v)
    ks = _pieces_by_rotation(coarse.trajectory, v, 0.5, 1, 8)
    assert ks.shape == (20,) and ks.min() >= 1 and ks.max() <= 8 and ks.max() > ks.min()
    assert np.all(_pieces_by_rotation(coarse.trajectory, v, 1e3, 2, 8) == 2)
    assert np.all(_pieces_by_rotation(coarse.trajectory, v, 1e-3, 1, 5) == 5)


def test_smoothed_l1_penalty_still_plans():
    """The paper's literal eq. (15) penalty stays available and feasible."""
    sc = load_scenario("paper-fig2-a")
    res = Planner(PlannerOptions(solver=SmoothedL1Options(), two_stage=False)).plan(sc, get_preset("morphing"))
    assert res.feasible and res.lap_time_s == pytest.approx(1.218, rel=0.02)


@pytest.mark.parametrize(
    "bad",
    [
        dict(penalty="l2"),
        dict(refine_allocation="random"),
        dict(alm_rho=0.0),
        dict(refine_rotation_per_piece_rad=-1.0),
        dict(resolve_rounds=-1),
        dict(coarse_pieces=0),
        dict(coarse_pieces=True),
        dict(coarse_pieces=2.0),
        dict(resolve_gap_factor=0.5),
        dict(resolve_gap_factor=float("nan")),
    ],
)
def test_bad_planner_options(bad):
    with pytest.raises(ValueError):
        PlannerOptions.from_mapping(bad)


@pytest.mark.parametrize("name, rigid, limit", [("paper-fig3-seven-stage", False, 11.0), ("split-s", True, 17.9)])
def test_two_stage_targets(name, rigid, limit):
    """The issue's two-stage lap targets, feasible under the dense check."""
    sc = load_scenario(name)
    res = Planner(PlannerOptions(rigid=rigid, two_stage=True)).plan(sc, get_preset(sc.vehicle))
    assert res.feasible, res.violated
    assert res.lap_time_s <= limit
    assert min(w.clearance_m for w in res.waypoints) >= 0.0


def test_cost_does_not_depend_on_thread_count():
    """The fused kernel shares pieces over threads; each piece writes only its own rows."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here (NUMBA_NUM_THREADS=1): nothing to compare")
    sc, v, g, opts, pr = _problem("paper-fig3-seven-stage", "morphing", True, 2)
    x = _initial_guess(pr, sc, g, opts.guess, v)
    pr.rho = 30.0
    from morphquad.planning.kernels.threads import ThreadTuner

    pr.tuner = ThreadTuner(1)
    f1, g1 = pr.cost_and_gradient(x)
    pr.tuner = ThreadTuner(2)
    assert pr.tuner.threads() == 2
    f2, g2 = pr.cost_and_gradient(x)
    assert f1 == f2 and np.array_equal(g1, g2)


@pytest.mark.parametrize("seed", [404, 951])
def test_diverging_coarse_stage_still_gives_a_feasible_plan(seed):
    """Found by the 1000-track sweep: the coarse stage (one piece per segment) cannot meet the rotor
    limits on these tracks, its multipliers grow until a round leaves the trajectory space (lap
    6e8 s on random-404, an undefined cost on random-951).  The stage keeps its last sane round and
    the refinement makes the plan feasible."""
    from morphquad.scenarios.random import random_track

    res = Planner().plan(random_track(seed), get_preset("morphing"))
    assert res.feasible, res.violated
    assert res.lap_time_s < 20.0


def test_initial_guess_stretches_the_times_until_the_cost_is_defined(monkeypatch):
    """When the first allocation is undefined (a flatness singularity), the guess allocates more
    time; the returned point is one where the cost is defined."""
    from morphquad.errors import FlatnessSingularityError
    from morphquad.planning.problem.guess import INITIAL_SLOWDOWNS

    sc, v, g, opts, pr = _problem("paper-fig2-b", "morphing", True, [1, 1])
    base = _initial_guess(pr, sc, g, opts.guess, v)
    t_base = pr.evaluate(base, need_grad=False)[2].durations_s.sum()
    real, calls = pr.evaluate, []

    def evaluate(x, need_grad=True):
        calls.append(x)
        if len(calls) <= 2:  # the first two allocations are "singular"
            raise FlatnessSingularityError(0, "inverted at sample 0")
        return real(x, need_grad=need_grad)

    monkeypatch.setattr(pr, "evaluate", evaluate)
    x = _initial_guess(pr, sc, g, opts.guess, v)
    monkeypatch.setattr(pr, "evaluate", real)
    t = pr.evaluate(x, need_grad=False)[2].durations_s.sum()
    assert len(calls) == 3
    assert t == pytest.approx(INITIAL_SLOWDOWNS[2] * t_base, rel=1e-6)


def test_a_refinement_that_does_not_improve_is_announced(caplog):
    """Many pieces per segment can stall the refinement at its start: the plan is the coarse one,
    and the user is told so instead of silently getting a slower plan than the default."""
    import logging

    sc, v = load_scenario("paper-fig2-b"), get_preset("morphing")
    with caplog.at_level(logging.WARNING, logger="morphquad.planning.solve.planner"):
        stalled = Planner(
            PlannerOptions(
                rigid=True, stages=StageOptions(refine_pieces=16, refine_max_pieces=16, refine_allocation="uniform")
            )
        ).plan(sc, v)
    assert "did not shorten the coarse plan" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="morphquad.planning.solve.planner"):
        default = Planner(PlannerOptions(rigid=True)).plan(sc, v)
    assert "did not shorten" not in caplog.text
    assert default.lap_time_s < stalled.lap_time_s


def test_a_stage_that_ignores_a_constraint_does_not_wait_for_it():
    """A row with weight 0 (the frame fit in a coarse stage) gets no multipliers and does not count
    toward the worst violation: the coarse stage of a frame-gate track converges instead of running
    every round at growing rho."""
    _, _, _, _, pr = _problem("paper-fig2-a", "morphing", True, 1, kappa=4)
    names = pr.constraints.names
    pr.rho = 10.0
    pr.violations[...] = -1.0
    pr.violations[0, 0, 0, 1, 0] = 0.2
    pr.violations[1, 0, 1, 2, 0] = 5.0
    pr.set_weights({names[1]: 0.0})
    assert pr.update_multipliers() == pytest.approx(0.2)
    assert pr.multipliers[0, 0, 0, 1, 0] == pytest.approx(2.0) and not pr.multipliers[:, :, 1].any()
    pr.set_weights({names[1]: 1.0})
    assert pr.update_multipliers() == pytest.approx(5.0)


def test_a_hairpin_track_is_not_flown_as_a_wide_loop():
    """random-5 turns back at its first gates.  A coarse stage of one polynomial per segment looped
    wide there (13.12 s, 130 m); two pieces per segment (the default) let it turn back: measured
    9.75 s, 76 m (the full-dynamics optimum is 9.49 s, the point-mass bound 9.13 s)."""
    from morphquad.scenarios.random import scenario_or_random_track

    sc, v = scenario_or_random_track("random-5"), get_preset("morphing")
    res = Planner().plan(sc, v)
    assert res.feasible, res.violated
    assert res.lap_time_s < 10.2 and res.path_length_m < 90.0
    assert {s.pieces_per_segment for s in res.stages} >= {2}
    one = Planner(PlannerOptions(stages=StageOptions(coarse_pieces=1))).plan(sc, v)
    assert one.lap_time_s > 12.0  # the behaviour this guards against, still there with one piece


def test_a_small_track_keeps_the_faster_of_both_coarse_structures():
    """Fig. 2 (a) (one waypoint): refined from one and from two coarse pieces per segment, the
    faster plan is returned and the work of both is counted."""
    sc, v = load_scenario("paper-fig2-a"), get_preset("morphing")
    both = Planner().plan(sc, v)
    ones = [Planner(PlannerOptions(stages=StageOptions(coarse_pieces=k))).plan(sc, v) for k in (1, 2)]
    assert both.lap_time_s == pytest.approx(min(r.lap_time_s for r in ones), abs=1e-9)
    assert both.iterations == sum(r.iterations for r in ones)
    assert sum(s.iterations for s in both.stages) < both.iterations


def test_a_singular_earlier_round_does_not_break_the_infeasible_fallback(monkeypatch):
    """When the last round violates a limit, the planner looks for the fastest earlier round that
    holds; a round whose dense grid meets a flatness singularity is skipped, not raised (it
    escaped as a traceback from a two-piece coarse stage on multiprisma)."""
    from dataclasses import replace as dc_replace

    from morphquad.errors import FlatnessSingularityError
    from morphquad.planning.solve import stages

    sc, v = load_scenario("paper-fig2-a"), get_preset("morphing")
    planner = Planner(PlannerOptions(two_stage=False, solver=AlmOptions(rounds=3)))
    real_check = stages.dense_check

    def failing_check(traj, check_set, problem, samples_per_piece):
        checks = real_check(traj, check_set, problem, samples_per_piece)
        return (dc_replace(checks[0], excess=checks[0].tolerance + 1.0),) + checks[1:]

    def singular(problem, x, check_set, samples_per_piece):
        raise FlatnessSingularityError(0, "flatness map singular at sample 0")

    monkeypatch.setattr(stages, "dense_check", failing_check)
    monkeypatch.setattr(stages, "verdict", singular)
    res = planner.plan(sc, v)
    assert not res.feasible and res.lap_time_s > 0


def test_trajectory_after_a_cost_call_reuses_its_coefficients_and_only_there():
    """``TrajectoryProblem.trajectory`` at the point of the last cost call takes its coefficients
    (no kernel run) and gives what a fresh evaluation gives; at another point it evaluates."""
    sc, v, g, opts, pr = _problem("paper-fig3-seven-stage", "morphing", True, [1] * 8)
    x = _initial_guess(pr, sc, g, opts.guess, v)
    y = x + 1e-3
    pr.cost_and_gradient(x)
    runs = pr.num_evaluations
    got = pr.trajectory(x)
    assert pr.num_evaluations == runs
    ev = pr.evaluate(x, need_grad=False)[2]
    np.testing.assert_array_equal(got.coefficients, ev.coefficients)
    np.testing.assert_array_equal(got.durations_s, ev.durations_s)
    pr.cost_and_gradient(y)
    runs = pr.num_evaluations
    again = pr.trajectory(x)
    assert pr.num_evaluations == runs + 1
    np.testing.assert_array_equal(again.coefficients, ev.coefficients)


def test_the_gate_check_alone_equals_the_one_beside_the_passes():
    """The planner's checks between rounds ask :func:`crossing_passes` for the check only."""
    from morphquad.planning.problem.check import crossing_passes

    sc, v = load_scenario("togt-7g-multiprisma"), get_preset("cpc")
    res = Planner(PlannerOptions(rigid=True, two_stage=False)).plan(sc, v)
    t = np.array([w.time_s for w in res.waypoints])
    items = tuple(w.crossing for w in res.waypoints)
    passes, full = crossing_passes(res.trajectory, v, None, items, t)
    none, alone = crossing_passes(res.trajectory, v, None, items, t, passes=False)
    assert len(passes) == len(items) and none == ()
    assert alone == full
