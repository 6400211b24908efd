"""Planning through a map: the corridor row's gradient, a plan through a round hole only the
contracted frame fits, the verdict against the raw points held by FCL."""

from __future__ import annotations

import dataclasses

import fcl  # the test extra: FCL's distance, a separate code path
import numpy as np
import pytest

from morphquad.errors import NoPassageError
from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.problem.corridor import map_guess
from morphquad.planning.problem.setup import PlanSetup
from morphquad.scenarios import load_scenario


@pytest.fixture(scope="module")
def hole(hole_file):
    return load_scenario(str(hole_file))


def test_corridor_gradient_matches_finite_differences(hole):
    vehicle = dataclasses.replace(get_preset("morphing"), frame_thickness_m=0.04, frame_margin_m=0.01)
    opts = PlannerOptions()
    setup = PlanSetup.build(hole, vehicle, hole.limits, opts)
    problem = setup.problem(2)
    rng = np.random.default_rng(3)
    x = map_guess(problem, setup.corridor, vehicle, opts.guess, hole.limits) + 0.01 * rng.normal(
        size=problem.layout.size
    )
    problem.set_weights({n: (1.0 if n == "corridor" else 0.0) for n in problem.constraints.names})
    problem.rho = 10.0
    problem.tighten("corridor", 0.05)  # every face active somewhere: the gradient is exercised
    f, g = problem.cost_and_gradient(x)
    for k in rng.choice(x.size, min(20, x.size), replace=False):
        e = np.zeros_like(x)
        e[k] = 1e-6
        num = (problem.cost_and_gradient(x + e)[0] - problem.cost_and_gradient(x - e)[0]) / 2e-6
        assert g[k] == pytest.approx(num, rel=1e-4, abs=1e-5)


def _fcl_min_distance(points, positions, body_z, radius, thickness):
    """Smallest FCL distance between the frame cylinders and the points near them."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    best = np.inf
    for p, z, r in zip(positions, body_z, radius, strict=True):
        near = tree.query_ball_point(p, r + thickness + 0.3)
        if not near:
            continue
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        xa = np.cross(helper, z)
        xa /= np.linalg.norm(xa)
        rot = np.column_stack([xa, np.cross(z, xa), z])
        frame = fcl.CollisionObject(fcl.Cylinder(r, thickness), fcl.Transform(rot, p))
        for q in points[near]:
            d = fcl.distance(
                frame,
                fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform(q)),
                fcl.DistanceRequest(),
                fcl.DistanceResult(),
            )
            best = min(best, d)
    return best


def test_morphing_plan_contracts_through_the_hole_and_fcl_agrees(hole):
    from morphquad.model.rotation import quat_to_rotmat
    from morphquad.planning.problem.check import dense_samples

    vehicle = dataclasses.replace(get_preset("morphing"), frame_thickness_m=0.02)
    plan = Planner().plan(hole, vehicle)
    assert plan.feasible, [c.name for c in plan.violated]
    c = plan.map_clearance
    assert c.ok and c.distance_m >= c.margin_m >= hole.map.spacing_m
    # at the wall the arm is short enough for the hole (radius 0.17 m, clearance 0.02 m)
    t = np.linspace(0.0, plan.lap_time_s, 4001)
    flat = plan.trajectory.sample(t)
    at_wall = np.argmin(np.abs(flat.position_m[:, 0] - 3.0))
    assert flat.arm_length_m[at_wall] <= 0.17 - 0.02 - 0.01 + 1e-3
    stages = plan.map_stages
    assert stages.total_s > 0 and min(stages.optimise_s, stages.corridor_s, stages.route_s) > 0
    # the independent check: FCL on the same dense samples
    fl, st = dense_samples(plan.trajectory, vehicle, plan.flatness, 64)
    z = quat_to_rotmat(st.quaternion_wxyz)[:, :, 2]
    ref = _fcl_min_distance(hole.map.points_m, fl.position_m, z, fl.arm_length_m + vehicle.frame_margin_m, 0.02)
    assert ref >= c.margin_m - 1e-6
    assert ref == pytest.approx(c.distance_m, abs=2e-3)


def test_rigid_frame_has_no_passage_through_the_hole(hole):
    with pytest.raises(NoPassageError, match="stopped at"):
        Planner(PlannerOptions(rigid=True)).plan(hole, get_preset("morphing"))
