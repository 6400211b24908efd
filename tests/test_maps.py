"""Maps: cloud readers, obstacle primitives, the [map] schema, the generated maps."""

from __future__ import annotations

import hashlib
import itertools
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morphquad.errors import InputFileError, MapInputError
from morphquad.maps import primitives as pr
from morphquad.maps.cloud import read_cloud, write_cloud
from morphquad.scenarios import load_scenario

RNG = np.random.default_rng(7)
POINTS = RNG.uniform(-3.0, 3.0, (200, 3))


def _ply_ascii(path, pts):
    from plyfile import PlyData, PlyElement

    v = np.empty(len(pts), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("intensity", "u1")])
    v["x"], v["y"], v["z"], v["intensity"] = pts[:, 0], pts[:, 1], pts[:, 2], 7
    PlyData([PlyElement.describe(v, "vertex")], text=True).write(str(path))


def _pcd(path, pts, encoding):
    from pypcd4 import Encoding, PointCloud

    PointCloud.from_xyz_points(pts.astype(np.float32)).save(path, encoding=getattr(Encoding, encoding))


def _bt(path, pts):
    import octomap

    tree = octomap.OcTree(0.1)
    tree.insertPointCloud(pts, np.array([0.0, 0.0, 10.0]))
    tree.writeBinary(str(path).encode())


@pytest.mark.parametrize(
    "name, write, tol",
    [
        ("c.ply", lambda p, x: write_cloud(x, p), 0.0),
        ("c.npy", lambda p, x: write_cloud(x, p), 0.0),
        ("a.ply", _ply_ascii, 1e-6),
        ("b.pcd", lambda p, x: _pcd(p, x, "BINARY"), 1e-6),
        ("a.pcd", lambda p, x: _pcd(p, x, "ASCII"), 1e-6),
        ("z.pcd", lambda p, x: _pcd(p, x, "BINARY_COMPRESSED"), 1e-6),
        ("c.npz", lambda p, x: np.savez(p, points=x), 0.0),
    ],
)
def test_readers_round_trip(tmp_path, name, write, tol):
    path = tmp_path / name
    write(path, POINTS)
    got = read_cloud(path)
    assert got.shape == POINTS.shape and got.dtype == np.float64
    np.testing.assert_allclose(got, POINTS, atol=tol * 10, rtol=tol)


def test_octomap_reader_gives_occupied_voxel_centres(tmp_path):
    path = tmp_path / "m.bt"
    _bt(path, POINTS)
    got = read_cloud(path)
    # every point lies in an occupied 0.1 m voxel: a centre within half a diagonal
    d = np.linalg.norm(POINTS[:, None, :] - got[None, :, :], axis=2).min(axis=1)
    assert d.max() <= 0.1 * np.sqrt(3) / 2 + 1e-6
    assert len(got) <= len(POINTS)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: np.save(p, np.zeros((0, 3))), "empty"),
        (lambda p: np.save(p, np.where(np.arange(600).reshape(200, 3) == 40, np.nan, POINTS)), "NaN"),
        (lambda p: np.save(p, POINTS * 1e4), "wrong units"),
        (lambda p: np.save(p, POINTS * 1e-4), "wrong units"),
        (lambda p: np.save(p, POINTS[:, :2]), "N x 3"),
        (lambda p: p.write_bytes(b"\x93NUMPY garbage"), "cannot read"),
    ],
)
def test_bad_clouds_are_named(tmp_path, make, message):
    path = tmp_path / "bad.npy"
    make(path)
    with pytest.raises(MapInputError, match=message) as err:
        read_cloud(path)
    assert str(path) in str(err.value) and "map.file" in str(err.value)


@pytest.mark.parametrize(
    "name, text",
    [("x.ply", "ply\nformat ascii 1.0\nelement vertex 3\n"), ("x.pcd", "nonsense\n"), ("x.bt", "nonsense")],
)
def test_unreadable_files_are_named(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(MapInputError, match=r"x\.(ply|pcd|bt): map.file"):
        read_cloud(path)
    with pytest.raises(MapInputError, match="unknown cloud format"):
        read_cloud(tmp_path / "cloud.las")


def _nearest(samples, queries):
    from scipy.spatial import cKDTree

    return cKDTree(samples).query(queries)[0]


def test_box_surface_is_covered_and_on_the_faces():
    from morphquad.scenarios.geometry import rotation_from_rpy_deg

    rot = rotation_from_rpy_deg((10.0, -20.0, 30.0))
    box = pr.Box(np.array([1.0, 2.0, 3.0]), np.array([0.7, 0.4, 1.1]), rot)
    s = 0.05
    samples = box.surface_points(s)
    local = (samples - box.center_m) @ box.rotation
    on_face = np.isclose(np.abs(local), box.size_m / 2, atol=1e-12).any(axis=1)
    assert on_face.all() and (np.abs(local) <= box.size_m / 2 + 1e-12).all()
    # random surface points have a sample within the spacing
    q = RNG.uniform(-0.5, 0.5, (2000, 3)) * box.size_m
    axis = RNG.integers(0, 3, 2000)
    q[np.arange(2000), axis] = np.sign(RNG.uniform(-1, 1, 2000)) * box.size_m[axis] / 2
    assert _nearest(samples, box.center_m + q @ box.rotation.T).max() <= s
    assert box.contains(box.center_m[None, :])[0] and not box.contains(box.center_m[None, :] + 1.0)[0]


def test_wall_windows_are_open_and_their_rims_sampled():
    circle = pr.Window("circle", np.array([-0.5, 0.2]), radius_m=0.18)
    slot = pr.Window("rectangle", np.array([0.8, 0.0]), width_m=0.3, height_m=0.9)
    wall = pr.Wall(np.array([4.0, 0.0, 1.5]), np.array([0.15, 3.0, 2.0]), np.eye(3), (circle, slot))
    samples = wall.surface_points(0.03)
    yz = samples[:, 1:] - wall.center_m[1:]
    inner_circle = pr.Window("circle", circle.center_m, radius_m=0.18 - 1e-9)
    inner_slot = pr.Window("rectangle", slot.center_m, width_m=0.3 - 1e-9, height_m=0.9 - 1e-9)
    assert not inner_circle.inside(yz).any() and not inner_slot.inside(yz).any()
    # the circular window's rim: samples at its radius through the whole thickness
    rim = np.abs(np.hypot(yz[:, 0] + 0.5, yz[:, 1] - 0.2) - 0.18) < 1e-9
    assert rim.sum() > 100 and np.ptp(samples[rim, 0]) == pytest.approx(0.15)
    centre = wall.center_m + [0.0, -0.5, 0.2]
    assert not wall.contains(centre[None, :])[0]
    assert wall.contains((wall.center_m + [0.0, 0.0, 0.8])[None, :])[0]


@settings(max_examples=15, deadline=None)
@given(st.floats(0.1, 0.5), st.integers(2, 5), st.integers(0, 10_000))
def test_tube_samples_lie_on_its_shell_and_cover_it(radius, n, seed):
    rng = np.random.default_rng(seed)
    pts = np.cumsum(
        np.vstack([np.zeros(3), rng.uniform(0.8, 1.5, (n - 1, 3)) * rng.choice([-1, 1], (n - 1, 3))]), axis=0
    )
    tube = pr.Tube(pts, radius)
    s = 0.04
    samples = tube.surface_points(s)
    np.testing.assert_allclose(pr.polyline_distance(samples, pts), radius, rtol=1e-9)
    # random points of the shell's middle third along each segment are covered
    k = rng.integers(0, n - 1, 500)
    t = rng.uniform(1 / 3, 2 / 3, 500)
    axis = pts[k + 1] - pts[k]
    e = np.array([pr._frame(a / np.linalg.norm(a)) for a in axis])
    ang = rng.uniform(0, 2 * np.pi, 500)
    q = pts[k] + t[:, None] * axis + radius * (np.cos(ang)[:, None] * e[:, :, 0] + np.sin(ang)[:, None] * e[:, :, 1])
    q = q[np.abs(pr.polyline_distance(q, pts) - radius) < 1e-9]  # not inside another segment
    assert _nearest(samples, q).max() <= s


def _scenario(tmp_path, map_table: str, extra: str = "") -> str:
    path = tmp_path / "s.toml"
    path.write_text(f'name = "m"\n{extra}\n[map]\n' + textwrap.dedent(map_table))
    return str(path)


BOX = """
start = [0.5, 0.5, 1.0]
goal = [5.5, 0.5, 1.0]
bounds_m = [[0, -2, 0], [6, 3, 3]]
[[obstacles]]
kind = "box"
center = [3, 0.5, 1]
size = [1, 1, 1]
"""


def test_map_scenario_loads_primitives_and_file(tmp_path):
    np.save(tmp_path / "pts.npy", POINTS + [3, 0, 1])
    sc = load_scenario(_scenario(tmp_path, 'file = "pts.npy"\n' + BOX.replace("[[obstacles]]", "[[map.obstacles]]")))
    m = sc.map
    assert m is not None and len(m.obstacles) == 1 and m.voxel_m == 0.1 and m.spacing_m >= 0.05
    assert len(m.points_m) > len(POINTS)
    np.testing.assert_allclose(sc.start.position_m, [0.5, 0.5, 1.0])
    assert sc.waypoints == ()


@pytest.mark.parametrize(
    "table, message",
    [
        (BOX.replace('kind = "box"', 'kind = "sphere"'), "does not match any of the expected tags"),
        (BOX + "colour = 1\n", "unknown field"),
        (BOX.replace("size = [1, 1, 1]", "size = [1, 1]"), "map.obstacles.0.box.size"),
        (BOX.replace("goal = [5.5, 0.5, 1.0]\n", ""), "give both 'start' and 'goal'"),
        (BOX.replace("bounds_m = [[0, -2, 0], [6, 3, 3]]", "bounds_m = [[0, 4, 0], [6, 3, 3]]"), "bounds_m"),
        ('generator = "forest"\nseed = 1\nstart = [0, 0, 0]\n', "sets its own start"),
        ('generator = "lava"\nseed = 1\n', "map.generator"),
        ("voxel_m = 0.1\n", "needs a cloud 'file'"),
    ],
)
def test_bad_map_tables_are_refused_naming_the_field(tmp_path, table, message):
    table = table.replace("[[obstacles]]", "[[map.obstacles]]")
    with pytest.raises(InputFileError, match=message):
        load_scenario(_scenario(tmp_path, table))


def test_map_start_table_and_map_start_conflict(tmp_path):
    extra = "[start]\nposition = [0, 0, 1]\n[end]\nposition = [1, 0, 1]\n"
    with pytest.raises(InputFileError, match="drop \\[start\\]"):
        load_scenario(_scenario(tmp_path, BOX.replace("[[obstacles]]", "[[map.obstacles]]"), extra))


def test_missing_cloud_file_is_named(tmp_path):
    with pytest.raises(MapInputError, match=r"nope\.ply: map\.file: no such file"):
        load_scenario(_scenario(tmp_path, 'file = "nope.ply"\nstart = [0, 0, 1]\ngoal = [1, 0, 1]\n'))


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()[:16]


@pytest.mark.parametrize("kind", ["forest", "window-wall", "rubble", "pipe", "perlin"])
def test_generated_maps_repeat_and_differ_by_seed(kind):
    a, b, c = (load_scenario(f"map-{kind}-{s}") for s in (4, 4, 5))
    assert _digest(a.map.points_m) == _digest(b.map.points_m) != _digest(c.map.points_m)
    for sc in (a, c):
        assert sc.map.in_bounds(sc.start.position_m) and sc.map.in_bounds(sc.end.position_m)
        assert 'generator = "' + kind + '"' in sc.text and sc.limits.max_tilt_deg == 36.0


def test_generated_passages_are_sized_as_documented():
    forest = load_scenario("map-forest-2").map
    trunks = [o for o in forest.obstacles if isinstance(o, pr.Cylinder)]
    by_row: dict[float, list] = {}
    for t in trunks:
        by_row.setdefault(round(t.base_m[0] / 3.5), []).append(t)
    for row in by_row.values():
        row.sort(key=lambda t: t.base_m[1])
        gaps = [
            np.linalg.norm(b.base_m[:2] - a.base_m[:2]) - a.radius_m - b.radius_m for a, b in itertools.pairwise(row)
        ]
        narrow = [g for g in gaps if g < 0.6]
        assert min(gaps) >= 0.34 - 1e-9 and max(narrow) <= 0.40 + 1e-9
        assert sum(g >= 0.9 for g in gaps) == 1  # the one wide gap
    pipe = load_scenario("map-pipe-2").map
    tube = next(o for o in pipe.obstacles if isinstance(o, pr.Tube))
    assert 0.185 <= tube.radius_m <= 0.20
    walls = [o for o in pipe.obstacles if isinstance(o, pr.Wall)]
    assert all(len(w.windows) == 1 and w.windows[0].radius_m == tube.radius_m for w in walls)
