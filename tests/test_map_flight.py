"""Flights through a map: the flown frame (attitude and arm as flown) against the raw points, by
the plan's own distance and by FCL; a collision is a verdict (exit 3 naming time and place)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.flight import FlightOptions
from morphquad.flight.procedure import fly_scenario
from morphquad.flight.run import FlightStatus
from morphquad.model import get_preset
from morphquad.model.rotation import quat_to_rotmat
from morphquad.scenarios import load_scenario


@pytest.fixture(scope="module")
def flown(hole_file):
    sc = load_scenario(str(hole_file))
    return fly_scenario(sc, get_preset("morphing"), FlightOptions(sensors="mocap", seed=1)).flight


def _fcl_distance(points, position, body_z, radius, thickness):
    """FCL's distance between the frame cylinder and each of ``points``: the smallest."""
    import fcl

    helper = np.array([1.0, 0.0, 0.0]) if abs(body_z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    xa = np.cross(helper, body_z)
    xa /= np.linalg.norm(xa)
    frame = fcl.CollisionObject(
        fcl.Cylinder(radius, thickness), fcl.Transform(np.column_stack([xa, np.cross(body_z, xa), body_z]), position)
    )
    return min(
        fcl.distance(
            frame, fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform(q)), fcl.DistanceRequest(), fcl.DistanceResult()
        )
        for q in points
    )


def test_a_mocap_flight_through_the_hole_keeps_off_the_points_by_fcl_too(flown, hole_file):
    assert flown.status is FlightStatus.PASSED
    c = flown.map_clearance
    assert c is not None and not c.collides and flown.metrics.map_clearance_m == c.distance_m > 0
    assert 0 < c.sweep_m < 0.02 and c.swept.distance_m <= c.distance_m
    log = flown.log
    assert c.at_steps.distances_m.shape == log.time_s.shape  # every logged step is checked
    # FCL at the flown pose around the closest approach agrees with the flight's own distance
    from scipy.spatial import cKDTree

    pts = load_scenario(str(hole_file)).map.points_m
    tree = cKDTree(pts)
    z = quat_to_rotmat(log.quaternion_wxyz)[:, :, 2]
    v = flown.plant_vehicle
    k = int(np.argmin(c.at_steps.distances_m))
    for j in range(max(k - 40, 0), min(k + 41, log.time_s.size), 8):
        r = float(log.arm_length_m[j]) + v.frame_margin_m
        near = pts[tree.query_ball_point(log.position_m[j], r + 0.2)]
        ref = _fcl_distance(near, log.position_m[j], z[j], r, max(v.frame_thickness_m, 1e-6))
        assert ref == pytest.approx(c.at_steps.distances_m[j], abs=1e-3)
    # at the wall the flown arm is short enough for the hole (the plan's margin kept in flight)
    at_wall = np.argmin(np.abs(log.position_m[:, 0] - 3.0))
    assert log.arm_length_m[at_wall] + v.frame_margin_m < 0.17


def test_a_frame_larger_than_planned_collides_and_track_exits_3_naming_time_and_place(hole_file, tmp_path):
    import tomli_w

    from morphquad.model.vehicle_file import vehicle_to_mapping

    big = dataclasses.replace(
        get_preset("morphing"), name="morphing-guards", frame_margin_m=0.08
    )  # disc >= 0.19 m: the hole is 0.17 m
    vf = tmp_path / "big.toml"
    vf.write_text(tomli_w.dumps(vehicle_to_mapping(big)))
    out = tmp_path / "f"
    args = ["track", str(hole_file), "--plant-vehicle", str(vf), "--no-calibrate", "--sensors", "ideal"]
    res = CliRunner().invoke(app, [*args, "--json", "--out", str(out)])
    assert res.exit_code == 3, res.output
    d = json.loads(res.stdout)
    assert d["status"] == "collided" and d["map_clearance"]["collides"]
    m = d["map_clearance"]
    assert m["swept_distance_m"] < 0 and d["map_clearance_m"] < m["sweep_m"]  # the thin disc through the rim
    assert abs(m["position_m"][0] - 3.0) < 0.3  # at the wall
    assert json.loads((out / "flight.json").read_text())["status"] == "collided"
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 3
    assert "collided" in res.output and "hit the map" in res.output and "at t = " in res.output


def test_a_thin_disc_passing_a_point_between_two_steps_collides():
    """A disc (thickness 0) flying along its axis at 10 m/s, logged every 1 ms, passes a point
    within its radius between two steps: no step has the point in it, the swept check has."""
    from types import SimpleNamespace

    from morphquad.flight.map_check import flown_map_clearance
    from morphquad.maps.grid import PointIndex
    from morphquad.planning.problem.corridor import MapCheck

    t = np.arange(0.0, 0.1, 0.001)
    pos = np.column_stack([1.0 + 10.0 * t, np.full_like(t, 1.0), np.full_like(t, 1.0)])
    q = np.tile([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0], (t.size, 1))  # body z along world x
    log = SimpleNamespace(time_s=t, position_m=pos, quaternion_wxyz=q, arm_length_m=np.full_like(t, 0.15))
    bounds = np.array([[0.0, 0.0, 0.0], [3.0, 2.0, 2.0]])

    def flown(point):
        pts = np.array([point])
        plan = SimpleNamespace(map_check=MapCheck(PointIndex.build(pts, bounds), bounds, 0.0, 0.0, 0.02))
        return flown_map_clearance(log, plan, get_preset("morphing"))

    hit = flown([1.3053, 1.05, 1.0])  # 5.3 mm past the step at x = 1.300 m, 50 mm off the axis
    assert hit.at_steps.distance_m > 0.004 and hit.sweep_m == pytest.approx(0.01)
    assert hit.collides and hit.swept.distance_m < 0 and abs(hit.swept.time_s - 0.030) < 0.0015
    assert "inside the frame at t = 0.03" in hit.describe()
    miss = flown([1.3053, 1.2, 1.0])  # 200 mm off the axis: beyond the 150 mm disc
    assert not miss.collides and miss.distance_m == pytest.approx(0.05, abs=1e-3)


@pytest.fixture(scope="module")
def stored_hole_plan(hole_file, tmp_path_factory):
    """``plan hole.toml --out DIR``: the folder of a stored plan through the hole map."""
    out = tmp_path_factory.mktemp("hole-plan") / "plan"
    res = CliRunner().invoke(app, ["plan", str(hole_file), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out


def test_a_stored_map_plan_keeps_its_map_and_track_plan_dir_checks_the_flight_against_it(
    stored_hole_plan, hole_file, tmp_path
):
    import tomli_w

    from morphquad.model.vehicle_file import vehicle_to_mapping
    from morphquad.report.plan_report import load_plan

    plan = load_plan(stored_hole_plan)
    spec = load_scenario(str(hole_file)).map
    check = plan.map_check
    assert check is not None and np.array_equal(check.bounds_m, spec.bounds_m)
    # the same raw points (the index sorts them into buckets)
    assert np.array_equal(np.unique(check.index.points_m, axis=0), np.unique(spec.points_m, axis=0))
    assert check.margin_m >= spec.spacing_m
    big = dataclasses.replace(get_preset("morphing"), name="morphing-guards", frame_margin_m=0.08)
    vf = tmp_path / "big.toml"
    vf.write_text(tomli_w.dumps(vehicle_to_mapping(big)))
    args = ["track", str(stored_hole_plan), "--plant-vehicle", str(vf), "--sensors", "ideal", "--json"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 3, res.output  # the flown frame (0.08 m margin) is too large for the hole
    d = json.loads(res.stdout)
    assert d["status"] == "collided" and d["map_clearance"]["collides"]
    assert abs(d["map_clearance"]["position_m"][0] - 3.0) < 0.3  # at the wall


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda a: a.pop("map_bounds_m"), "without map_bounds_m"),
        (lambda a: a["map_points_m"].__setitem__((0, 1), np.nan), "map_points_m"),
        (lambda a: a.__setitem__("map_points_m", np.zeros((0, 3))), "holds no point"),
        (lambda a: a.__setitem__("map_bounds_m", a["map_bounds_m"][::-1].copy()), "low < high"),
        (lambda a: a.__setitem__("map_clearance_m", np.array(-0.1)), "map_clearance_m"),
    ],
)
def test_a_stored_map_that_is_not_what_plan_wrote_is_refused_by_name(stored_hole_plan, tmp_path, change, named):
    from morphquad.planning.plan_file import read_npz

    arrays = read_npz(stored_hole_plan / "plan.npz")
    change(arrays)
    bad = tmp_path / "plan.npz"
    np.savez(bad, **arrays)
    res = CliRunner().invoke(app, ["track", str(bad), "--sensors", "ideal"])
    assert res.exit_code == 2, res.output
    assert named in res.output and "plan.npz" in res.output
