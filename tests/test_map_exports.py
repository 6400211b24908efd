"""Exports of a plan through a map: the point cloud (foxglove.PointCloud) and the corridor in the
MCAP recording, and the points, corridor and closest approach on the interactive 3-D page."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from morphquad.cli.main import app
from morphquad.maps.corridor import box_halfspaces
from morphquad.model import get_preset
from morphquad.planning import Planner
from morphquad.report.interactive import MAP_POINTS_SHOWN, interactive_figure, interactive_html
from morphquad.report.mcap_export import write_plan_mcap
from morphquad.report.shapes import decimated, polytope_edges
from morphquad.scenarios import load_scenario


@pytest.fixture(scope="module")
def plan(hole_file):
    return Planner().plan(load_scenario(str(hole_file)), get_preset("morphing"))


def test_polytope_edges_of_a_box_and_of_a_cut_box():
    box = box_halfspaces(np.zeros(3), np.array([1.0, 2.0, 3.0]))
    lengths = sorted(float(np.linalg.norm(e[1] - e[0])) for e in polytope_edges(box))
    np.testing.assert_allclose(lengths, [1.0] * 4 + [2.0] * 4 + [3.0] * 4)
    cut = np.vstack([box, [*(np.ones(3) / np.sqrt(3)), 1.5 / np.sqrt(3)]])  # x + y + z <= 1.5
    edges = polytope_edges(cut)
    assert len(edges) == 9  # 6 vertices, 5 faces
    ends = np.vstack(edges)
    assert np.all(ends @ cut[:, :3].T <= cut[:, 3] + 1e-9) and np.all(ends.sum(axis=1) <= 1.5 + 1e-9)


def test_decimation_keeps_a_seeded_subset_in_order():
    pts = np.random.default_rng(1).normal(size=(1000, 3))
    a, b = decimated(pts, 100), decimated(pts, 100)
    assert len(a) == 100 and np.array_equal(a, b)
    idx = [int(np.flatnonzero((pts == p).all(axis=1))[0]) for p in a]
    assert idx == sorted(idx)
    assert decimated(pts, 5000) is pts


def _mcap(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages: dict[str, list[bytes]] = {}
        for _schema, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, []).append(message.data)
    return schemas, messages


def test_plan_mcap_carries_the_cloud_and_the_corridor(plan, tmp_path):
    schemas, messages = _mcap(write_plan_mcap(plan, tmp_path / "plan.mcap"))
    assert schemas["/map"] == "foxglove.PointCloud" and len(messages["/map"]) == 1
    points = plan.corridor.index.points_m
    # every raw point, x y z float32 little-endian, 12 bytes apart, in the cloud's data field
    assert np.ascontiguousarray(points, dtype="<f4").tobytes() in messages["/map"][0]
    scene = messages["/scene"][0]
    assert b"corridor" in scene and b"world" in scene


def test_the_page_shows_the_points_the_corridor_and_the_closest_approach(plan):
    fig = interactive_figure(plan)
    by_name = {t.name.split(" (")[0].split(":")[0]: t for t in fig.data}
    pts = plan.corridor.index.points_m
    shown = np.column_stack([by_name["map points"].x, by_name["map points"].y, by_name["map points"].z])
    assert len(shown) == min(len(pts), MAP_POINTS_SHOWN) < len(pts)  # decimated to the cap
    assert f"{len(shown)} of {len(pts)}" in by_name["map points"].name
    # every end of a corridor edge is a vertex of one of the polytopes (on its boundary)
    corridor = by_name["corridor"]
    ends = np.column_stack([corridor.x, corridor.y, corridor.z]).astype(float)
    ends = ends[~np.isnan(ends).any(axis=1)]
    depth = np.array([p.depth_m(ends) for p in plan.corridor.polytopes])
    assert len(ends) >= 24 * len(plan.corridor.polytopes) and np.abs(depth).min(axis=0).max() < 1e-6
    c = plan.map_clearance
    assert f"{c.distance_m * 1e3:.1f} mm" in by_name["closest approach"].name
    html = interactive_html(plan)
    assert "map points" in html and "corridor" in html


def test_plan_out_on_a_map_writes_the_exports(hole_file, tmp_path):
    out = tmp_path / "p"
    res = CliRunner().invoke(app, ["plan", str(hole_file), "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "plan.json").read_text())
    assert summary["map"]["clearance"]["ok"] and summary["map"]["polytopes"] >= 2
    schemas, _ = _mcap(out / "plan.mcap")
    assert schemas["/map"] == "foxglove.PointCloud"
    assert "map points" in (out / "interactive_3d.html").read_text()


@pytest.mark.slow
def test_the_map_page_draws_offline_in_chromium(plan, offline_page):
    """Debian's chromium, driven by playwright: the map page loads from a file with no network
    and plotly draws every trace, the points included."""
    (names, drawn), errors, requests, shot = offline_page(
        interactive_html(plan),
        "document.getElementById('morphquad-3d').data.map(d => d.name)",
        "document.getElementById('morphquad-3d').data.find(d => d.name.startsWith('map points')).x.length",
    )
    assert not errors and all(u.startswith("file:") for u in requests), (errors, requests)
    assert any(n.startswith("map points") for n in names) and any(n.startswith("corridor") for n in names)
    assert drawn == MAP_POINTS_SHOWN  # the points reached the browser
    assert len(shot) > 20_000
