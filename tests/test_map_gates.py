"""Gates and waypoints inside a map: the route goes start -> gate -> ... -> goal, the corridor
holds every crossing, the plan passes the gates in order and keeps the frame off the points."""

from __future__ import annotations

import dataclasses
import textwrap

import numpy as np
import pytest

from morphquad.errors import MapInputError, NoPassageError
from morphquad.model import get_preset
from morphquad.planning import Planner
from morphquad.scenarios import load_scenario

GATES = """
[[waypoints]]
name = "high"
center = [1.6, 0.8, 2.2]
radius = 0.3
[[waypoints]]
name = "low gate"
shape = "rectangle"
position = [4.4, 2.1, 0.9]
normal = [1.0, 0.0, 0.0]
width_m = 0.5
height_m = 0.5
[limits]
max_tilt_deg = 36.0
"""


def _scenario(tmp_path, text: str):
    path = tmp_path / "sc.toml"
    path.write_text(textwrap.dedent(text))
    return load_scenario(str(path))


@pytest.fixture(scope="session")
def room_toml(hole_map_toml):
    """The hole map with two gates, one high before the wall and one low after it."""
    return hole_map_toml + GATES


@pytest.fixture(scope="module")
def room(tmp_path_factory, room_toml):
    return _scenario(tmp_path_factory.mktemp("map"), room_toml)


@pytest.fixture(scope="module")
def plan(room):
    return Planner().plan(room, dataclasses.replace(get_preset("morphing"), frame_thickness_m=0.02))


def test_the_corridor_has_a_leg_per_gate_and_holds_every_crossing(plan, room):
    c = plan.corridor
    assert len(c.legs) == 3 and sum(c.legs) == len(c.polytopes)
    ends = np.cumsum(c.legs)
    centres = [room.waypoints[0].center_m, room.waypoints[1].center_m]
    for k, centre in enumerate(centres):
        # the gate's centre is the junction between its legs, deep in the polytope on either side
        np.testing.assert_allclose(c.junctions_m[ends[k] - 1], centre)
        for poly in (c.polytopes[ends[k] - 1], c.polytopes[ends[k]]):
            assert poly.depth_m(centre)[0] >= c.ball_radius_m - room.map.voxel_m
    # the route visits start, the gates and the goal in order
    r = c.route_m
    hits = [
        int(np.argmin(np.linalg.norm(r - p, axis=1))) for p in (room.start.position_m, *centres, room.end.position_m)
    ]
    assert hits == sorted(hits) and hits[0] == 0 and hits[-1] == len(r) - 1


def test_the_plan_passes_the_gates_in_order_inside_the_corridor(plan, room):
    assert plan.feasible, [c.name for c in plan.violated]
    assert [w.waypoint for w in plan.waypoints] == [0, 1]
    times = [w.time_s for w in plan.waypoints]
    assert 0 < times[0] < times[1] < plan.lap_time_s
    for w in plan.waypoints:
        assert w.clearance_m >= 0  # the frame inside the ball / the gate's opening
    # the crossing lies in both polytopes its pieces belong to (the corridor row holds it there)
    ends = np.cumsum(plan.corridor.legs)
    for k, w in enumerate(plan.waypoints):
        for poly in (plan.corridor.polytopes[ends[k] - 1], plan.corridor.polytopes[ends[k]]):
            assert poly.depth_m(w.position_m)[0] > 0
    c = plan.map_clearance
    assert c.ok and c.distance_m >= c.margin_m
    # the gate made the plan climb to it: without it the path stays near z = 1.5 m
    z = plan.trajectory.sample(np.linspace(0, plan.lap_time_s, 2001)).position_m[:, 2]
    assert z.max() > 1.9 and z.min() < 1.15


def test_a_gate_inside_an_obstacle_is_refused_naming_it(tmp_path, room_toml):
    text = room_toml.replace("center = [1.6, 0.8, 2.2]", "center = [3.0, 0.8, 2.2]")
    sc = _scenario(tmp_path, text)
    with pytest.raises(MapInputError, match=r"waypoints\.0 \(high\).*inside obstacle 0") as err:
        Planner().plan(sc, get_preset("morphing"))
    assert err.value.exit_code == 2


def test_a_gate_no_frame_reaches_is_no_passage_naming_the_leg(tmp_path, room_toml):
    # the second gate in a closed hollow of six thin walls: the leg to it has no route
    walls = "".join(
        textwrap.dedent(
            f"""
            [[map.obstacles]]
            kind = "box"
            center = [{4.4 + dx}, {2.1 + dy}, {0.9 + dz}]
            size = [{sx}, {sy}, {sz}]
            """
        )
        for dx, dy, dz, sx, sy, sz in (
            (0.6, 0, 0, 0.05, 1.25, 1.25),
            (-0.6, 0, 0, 0.05, 1.25, 1.25),
            (0, 0.6, 0, 1.25, 0.05, 1.25),
            (0, -0.6, 0, 1.25, 0.05, 1.25),
            (0, 0, 0.6, 1.25, 1.25, 0.05),
            (0, 0, -0.6, 1.25, 1.25, 0.05),
        )
    )
    head, sep, tail = room_toml.partition("[[waypoints]]")  # TOML: the map's tables before the waypoints
    sc = _scenario(tmp_path, head + walls + sep + tail)
    with pytest.raises(NoPassageError, match=r"waypoints\.0 \(high\) -> waypoints\.1 \(low gate\)") as err:
        Planner().plan(sc, get_preset("morphing"))
    assert err.value.exit_code == 3
