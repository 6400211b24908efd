"""Planar and prism gates: geometry against TOGT's formulas, the polygon map and the frame-fit
gradient, the frame clearance against brute force, TOGT imports, file validation, plans."""

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.model import get_preset
from morphquad.planning import Planner, PlannerOptions
from morphquad.planning.kernels.assembly import crossing_points, crossing_points_vjp
from morphquad.planning.kernels.maps import polygon_map, polygon_map_vjp
from morphquad.planning.options import GuessOptions
from morphquad.planning.problem.constraints import ConstraintSet
from morphquad.planning.problem.gates import PLANAR, gate_set
from morphquad.planning.problem.guess import initial_guess
from morphquad.planning.problem.setup import PlanSetup
from morphquad.planning.problem.trajectory_problem import TrajectoryProblem, boundary_rows
from morphquad.scenarios import load_scenario
from morphquad.scenarios.crossings import crossings
from morphquad.scenarios.geometry import (
    frame_clearance_m,
    rotation_from_normal,
    rotation_from_rpy_deg,
    shape_vertices,
    world_edges,
)
from morphquad.scenarios.schema import Limits

TOGT = Path(__file__).resolve().parents[2] / "shared" / "peers" / "togt" / "src" / "resources" / "racetrack"
TRACKS = ("race_uzh_7g_multiprisma.yaml", "race_uzh_19g.yaml", "race_uzh_19wp.yaml")
needs_togt = pytest.mark.skipif(not TOGT.is_dir(), reason="TOGT's race files (../shared/peers/togt) are not here")


# ---------------------------------------------------------------- geometry vs TOGT's own formulas
def _togt_local(kind, g):
    """TOGT's vertex formulas (shape/*.cpp, calVertices), written out independently of ours."""
    if kind == "RectanglePrisma":
        hw, hh = 0.5 * (g["width"] - g.get("marginW", 0)), 0.5 * (g["height"] - g.get("marginH", 0))
        return [(-hh, hw), (-hh, -hw), (hh, -hw), (hh, hw)]
    if kind == "TrianglePrisma":
        hw, hh = 0.5 * (g["width"] - g.get("margin", 0)), 0.5 * (g["height"] - g.get("margin", 0))
        return [(-hh, hw), (hh, 0.0), (-hh, -hw)]
    if kind == "PentagonPrisma":
        ar = g["radius"] - g.get("margin", 0)
        c54, s54 = math.cos(0.3 * math.pi), math.sin(0.3 * math.pi)
        nd, on = ar * c54, ar * s54
        bc = 2 * nd
        fc, of = bc * s54, ar - bc * c54
        return [(-on, nd), (of, fc), (ar, 0.0), (of, -fc), (-on, -nd)]
    if kind == "HexagonPrisma":
        a = g["side"] - g.get("margin", 0)
        h = 0.5 * a * math.tan(math.pi / 3)
        return [(-h, 0.5 * a), (0.0, a), (h, 0.5 * a), (h, -0.5 * a), (0.0, -a), (-h, -0.5 * a)]
    raise AssertionError(kind)


def _togt_rotation(rpy_deg):
    """TOGT's eulerAnglesRPYToQuaternion as a matrix: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = np.radians(rpy_deg)
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _same_polygon(a, b):
    """Equal vertex sets (order and start may differ)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    for v in b:
        assert np.min(np.linalg.norm(a - v, axis=1)) < 1e-9, (a, b)


def test_rotation_convention_matches_togt():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-180, 180, size=(20, 3)):
        np.testing.assert_allclose(rotation_from_rpy_deg(rpy), _togt_rotation(rpy), atol=1e-12)
    r = rotation_from_rpy_deg((0, -90, 0))  # a standing gate facing -x: local x up, local y along +y
    np.testing.assert_allclose(r[:, 2], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(r[:, 0], [0, 0, 1], atol=1e-12)
    # normal + in-plane angle gives the same frame as the equivalent rpy
    np.testing.assert_allclose(rotation_from_normal([-1, 0, 0]), r, atol=1e-12)


@pytest.mark.parametrize(
    "kind, g",
    [
        ("RectanglePrisma", {"width": 2.4, "height": 1.6, "marginW": 0.8, "marginH": 0.2}),
        ("TrianglePrisma", {"width": 2.4, "height": 2.0, "margin": 0.1}),
        ("PentagonPrisma", {"radius": 2.0, "margin": 0.3}),
        ("HexagonPrisma", {"side": 1.5, "margin": 0.2}),
    ],
)
def test_shapes_match_togt_vertex_formulas(kind, g):
    from morphquad.scenarios.togt import _gate

    w = _gate("t", "G", {"type": kind, "position": [1.0, 2.0, 3.0], "rpy": [10.0, -80.0, 35.0], **g})
    local = shape_vertices(
        w["shape"],
        width_m=w.get("width_m"),
        height_m=w.get("height_m"),
        radius_m=w.get("radius_m"),
        side_m=w.get("side_m"),
    )
    _same_polygon(local, _togt_local(kind, g))


# ---------------------------------------------------------------- the polygon map and its gradient
@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=5, max_size=5))
def test_polygon_map_stays_inside(xi):
    v = np.column_stack([np.zeros(5), shape_vertices("pentagon", radius_m=0.4)])  # plane x = 0
    p = polygon_map(np.array(xi), v)
    ed = world_edges(shape_vertices("pentagon", radius_m=0.4), np.column_stack([[0, 1, 0], [0, 0, 1], [1, 0, 0]]))
    assert np.all(ed[:, :3] @ p - ed[:, 3] <= 1e-12)


def test_polygon_map_vjp_matches_finite_differences():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(6, 3))
    for _ in range(5):
        xi, g = rng.normal(size=6), rng.normal(size=3)
        h = 1e-6
        fd = np.array([(g @ polygon_map(xi + h * e, v) - g @ polygon_map(xi - h * e, v)) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(polygon_map_vjp(xi, v, g), fd, rtol=1e-6, atol=1e-9)


def test_crossing_points_vjp_mixed_balls_and_gates():
    sc, v = load_scenario("togt-7g-multiprisma"), get_preset("morphing")
    setup = PlanSetup.build(sc, v, sc.limits, PlannerOptions())
    gs, geo = setup.gates, setup.problem(1).geometry
    rng = np.random.default_rng(1)
    q, sv = rng.normal(size=int(gs.qsize.sum())), rng.normal(size=gs.size)
    gp, gl = rng.normal(size=(gs.size, 3)), rng.normal(size=gs.size)

    def f(q, sv):
        p, ell = crossing_points(q, sv, geo)
        return float(np.sum(gp * p) + gl @ ell)

    g_q, g_s = np.zeros(q.size), np.zeros(gs.size)
    crossing_points_vjp(q, sv, geo, gp, gl, g_q, g_s)
    h = 1e-6
    np.testing.assert_allclose(
        g_q, [(f(q + h * e, sv) - f(q - h * e, sv)) / (2 * h) for e in np.eye(q.size)], rtol=1e-5, atol=1e-8
    )
    np.testing.assert_allclose(
        g_s, [(f(q, sv + h * e) - f(q, sv - h * e)) / (2 * h) for e in np.eye(gs.size)], rtol=1e-5, atol=1e-8
    )


@pytest.mark.parametrize(
    "name, rigid, refined",
    [
        ("slot", False, False),
        ("narrow-multigate", True, False),
        ("togt-7g-multiprisma", False, False),
        ("slot", False, True),
    ],
)
def test_frame_fit_cost_gradient_matches_finite_differences(name, rigid, refined):
    """The frame-fit rows (through the body z axis of the flatness map) keep an exact gradient, also
    with pieces sampled on 2 and 4 sub-intervals (``refine_samples``; the gate row on the last)."""
    sc = load_scenario(name)
    v = get_preset("morphing")
    morphing, arm = not rigid, v.arm_length_max_m
    gs = gate_set(sc, v, clearance_margin_m=1e-3, r_floor_m=0.01, morphing=morphing, fixed_arm=arm)
    cs = ConstraintSet(v, Limits(), morphing=morphing, margin=0.003, gate_frame=True)
    pr = TrajectoryProblem(
        v,
        cs,
        boundary_rows(sc.start, arm, 4),
        boundary_rows(sc.end, arm, 4),
        gs,
        pieces_per_segment=2,
        morphing=morphing,
        fixed_arm_m=arm,
        s=4,
        samples_per_piece=6,
        smoothing=0.01,
        energy_weight=0.0,
        free_end_arm=morphing,
    )
    rng = np.random.default_rng(7)
    if refined:
        pr.refine_samples([0, 1, 3])
        pr.refine_samples([1])
        assert pr.samples_per_piece.tolist()[:4] == [12, 24, 6, 12]
    pr.rho = 40.0
    pr.multipliers[...] = rng.uniform(0.0, 2.0, size=pr.multipliers.shape)
    x = initial_guess(pr, sc, gs, GuessOptions(), v) + 0.05 * rng.normal(size=pr.layout.size)
    _, grad = pr.cost_and_gradient(x)
    h = 1e-6
    fd = np.array(
        [(pr.cost_and_gradient(x + h * e)[0] - pr.cost_and_gradient(x - h * e)[0]) / (2 * h) for e in np.eye(x.size)]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-6 * (1 + np.abs(fd).max()))
    assert np.any(pr.violations[:, :, cs.names.index("gate_frame")] != 0)  # the rows were evaluated


# ---------------------------------------------------------------- the frame clearance, independently
def _brute_clearance(verts2d, rot, center, p, z, reach, n=2000):
    """Smallest distance from the disc's projected points to the outside of the opening (sampled)."""
    z = z / np.linalg.norm(z)
    a = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(z, a)
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = p + reach * (np.outer(np.cos(th), a) + np.outer(np.sin(th), b))
    ed = world_edges(verts2d, rot)
    return float(np.min(ed[:, 3][None, :] - (pts - center) @ ed[:, :3].T))


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-0.1, 0.1),
    st.floats(-0.1, 0.1),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(0.05, 0.3),
    st.sampled_from(["rectangle", "hexagon", "triangle"]),
)
def test_frame_clearance_equals_brute_force(dx, dy, zx, zy, zz, reach, shape):
    z = np.array([zx, zy, zz])
    if np.linalg.norm(z) < 0.1:
        z = np.array([0.0, 0.0, 1.0])
    v = shape_vertices(shape, width_m=0.9, height_m=0.7, side_m=0.4)
    rot = rotation_from_rpy_deg((5.0, -80.0, 30.0))
    c = np.array([1.0, -2.0, 1.5])
    p = c + dx * rot[:, 0] + dy * rot[:, 1]
    got = frame_clearance_m(world_edges(v, rot), c, p[None], (z / np.linalg.norm(z))[None], np.array([reach]))[0][0]
    assert got == pytest.approx(_brute_clearance(v, rot, c, p, z, reach), abs=2e-5)


# ---------------------------------------------------------------- TOGT files in
@needs_togt
@pytest.mark.parametrize("track", TRACKS)
def test_togt_import_round_trip(track, tmp_path):
    """YAML -> our TOML (import-togt) -> load: every gate's world opening equals TOGT's formula."""
    import yaml
    from typer.testing import CliRunner

    from morphquad.cli.main import app

    out = tmp_path / "t.toml"
    r = CliRunner().invoke(app, ["import-togt", str(TOGT / track), "-o", str(out)])
    assert r.exit_code == 0, r.output
    direct, via_toml = load_scenario(TOGT / track), load_scenario(out)
    data = yaml.safe_load((TOGT / track).read_text())
    assert len(via_toml.waypoints) == len(data["orders"])
    np.testing.assert_allclose(via_toml.start.position_m, data["initState"]["pos"])
    np.testing.assert_allclose(via_toml.end.position_m, data["endState"]["pos"])
    for w, wd, name in zip(via_toml.waypoints, direct.waypoints, data["orders"]):
        g = data[name]
        np.testing.assert_allclose(w.center_m, g["position"])
        if g["type"] == "SingleBall":
            assert w.gate is None and w.radius_m == pytest.approx(g["radius"] - 0.5 * g.get("margin", 0))
            continue
        rot = _togt_rotation(g["rpy"])
        togt_world = [rot @ np.array([x, y, 0.0]) + g["position"] for x, y in _togt_local(g["type"], g)]
        _same_polygon(w.gate.world_vertices(w.center_m), togt_world)
        _same_polygon(wd.gate.world_vertices(wd.center_m), togt_world)
        assert w.gate.length_m == pytest.approx(g.get("length", 0.0) if g.get("length", 0) > 1e-3 else 0.0)
    # TOGT's tunnel: entry at +length/2, exit at -length/2 along the normal, midpoints between
    if track == "race_uzh_7g_multiprisma.yaml":
        tun = [c for c in crossings(via_toml) if c.waypoint == 2]
        n = tun[0].normal
        assert [round(float((c.center_m - via_toml.waypoints[2].center_m) @ n), 6) for c in tun] == [8.0, 0.0, -8.0]


@pytest.mark.parametrize(
    "body, needle",
    [
        (
            'shape = "polygon"\nposition = [0, 0, 1]\nrpy_deg = [0, -90, 0]\nvertices_m = [[0, 0], [1, 0], [0.2, 0.2], [0, 1]]',
            "not strictly convex",
        ),
        ('shape = "rectangle"\nposition = [0, 0, 1]\nrpy_deg = [0, -90, 0]\nwidth_m = 0\nheight_m = 1', "width_m"),
        ('shape = "rectangle"\nposition = [0, 0, 1]\nrpy_deg = [0, -90, 0]\nwidth_m = nan\nheight_m = 1', "width_m"),
        ('shape = "hexagon"\nposition = [0, 0, 1]\nrpy_deg = [0, -90, 0]\nside_m = 0.5\ncolour = "red"', "colour"),
        ('shape = "pentagon"\nposition = [0, 0, 1]\nradius_m = 0.5', "pose"),
        ('shape = "square"\nposition = [0, 0, 1]\nrpy_deg = [0, 0, 0]', "shape"),
        (
            'shape = "rectangle"\nposition = [0, 0, 1]\nrpy_deg = [0, -90, 0]\nwidth_m = 0.4\nheight_m = 0.4\nmargin_m = 0.3',
            "margin_m",
        ),
    ],
)
def test_bad_gates_exit_2_naming_gate_and_field(tmp_path, body, needle):
    from typer.testing import CliRunner

    from morphquad.cli.main import app

    f = tmp_path / "bad.toml"
    f.write_text(
        'name = "bad"\n[start]\nposition = [-2, 0, 1]\n[end]\nposition = [2, 0, 1]\n'
        "[[waypoints]]\ncenter = [-1, 0, 1]\nradius = 0.5\n[[waypoints]]\n" + body + "\n"
    )
    r = CliRunner().invoke(app, ["plan", str(f)])
    assert r.exit_code == 2, r.output
    assert "waypoints.1" in r.output and needle in r.output, r.output
    assert "Traceback" not in r.output


# ---------------------------------------------------------------- plans through gates
def test_slot_rigid_rolls_and_morphing_contracts():
    sc, v = load_scenario("slot"), get_preset("morphing")
    morph = Planner(PlannerOptions()).plan(sc, v)
    rigid = Planner(PlannerOptions(rigid=True)).plan(sc, v)
    assert morph.feasible and rigid.feasible
    (wm,), (wr,) = morph.waypoints, rigid.waypoints
    # the level frame does not fit: contraction below half the slot, or a bank of >= 51 deg
    assert wm.arm_length_m < 0.125 and abs(wm.bank_in_plane_deg) < 20
    assert wr.arm_length_m == pytest.approx(0.2) and abs(wr.bank_in_plane_deg) > 51
    assert 0 <= wm.clearance_m and 0 <= wr.clearance_m
    assert morph.lap_time_s < rigid.lap_time_s
    # the reported clearance is the frame's, re-derived independently from the trajectory
    for res, w in ((morph, wm), (rigid, wr)):
        from morphquad.flatness.map import flat_state
        from morphquad.model.rotation import quat_to_rotmat

        st_ = flat_state(v, res.trajectory.sample([w.time_s]), res.flatness)
        z = quat_to_rotmat(st_.quaternion_wxyz)[0, :, 2]
        c = w.crossing
        brute = _brute_clearance(c.opening_m, c.rotation, c.center_m, w.position_m, z, w.arm_length_m)
        assert brute == pytest.approx(w.clearance_m, abs=2e-5)


def test_a_frame_wider_than_the_opening_is_refused_naming_the_gate():
    """A frame wider than an opening's widest span cannot pass even at knife edge: refused before
    planning, the gate and the numbers named."""
    import dataclasses

    from morphquad.errors import InfeasibleProblemError

    sc = load_scenario("slot")
    v = dataclasses.replace(get_preset("cpc"), frame_margin_m=0.5)  # guards: reach 0.65 m
    with pytest.raises(InfeasibleProblemError, match=r"waypoint 0 \(rectangle.*impassable.*spans 1.300 m.*1.2"):
        Planner(PlannerOptions()).plan(sc, v)


def test_point_gates_are_togt_model_and_frame_costs_time():
    sc, v = load_scenario("togt-7g-multiprisma"), get_preset("cpc")
    point = Planner(PlannerOptions(point_gates=True, two_stage=False)).plan(sc, v)
    frame = Planner(PlannerOptions(two_stage=False)).plan(sc, v)
    assert point.feasible and frame.feasible and point.point_gates
    assert point.lap_time_s <= frame.lap_time_s + 1e-3
    gs = gate_set(sc, v, clearance_margin_m=1e-3, r_floor_m=0.01, morphing=False, fixed_arm=0.15, point_gates=True)
    assert len(point.waypoints) == gs.size == 9  # the tunnel is three crossings
    # point model: the centre is inside every opening; the frame model: the whole disc is
    assert min(w.clearance_m for w in point.waypoints) >= 0.0
    assert min(w.clearance_m for w in frame.waypoints) >= 0.0
    assert int(np.sum(gs.kinds == PLANAR)) == 8


def test_plan_file_round_trip_keeps_gates(tmp_path):
    from morphquad.report.plan_report import load_plan, save_plan_npz

    sc, v = load_scenario("slot"), get_preset("morphing")
    res = Planner(PlannerOptions(two_stage=False)).plan(sc, v)
    save_plan_npz(res, tmp_path / "plan.npz")
    back = load_plan(tmp_path)
    (a,), (b,) = res.waypoints, back.waypoints
    assert b.shape == "rectangle" and b.clearance_m == pytest.approx(a.clearance_m, abs=1e-9)
    assert b.bank_in_plane_deg == pytest.approx(a.bank_in_plane_deg, abs=1e-6)


def test_flown_slot_clearance_is_the_frames():
    """``track`` judges the flown frame in the gate (attitude and arm at the plane crossing)."""
    from morphquad.flight.run import FlightOptions, fly_plan
    from morphquad.flight.trackable import plan_for_tracking

    sc, v = load_scenario("slot"), get_preset("morphing")
    plan = plan_for_tracking(sc, v)
    res = fly_plan(plan, FlightOptions(sensors="mocap", seed=0))
    (g,) = res.metrics.gates
    assert g.crossed and g.shape == "rectangle"
    assert res.metrics.all_gates_passed and 0 < g.clearance_m < 0.05
    assert g.arm_length_m < 0.125  # contracted when it crossed
