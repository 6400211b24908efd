"""The ``[map]`` table of a scenario file (pydantic: strict numbers, unknown keys and obstacle
kinds refused, the field named in every message) and its conversion to
:class:`~morphquad.maps.spec.MapSpec`.

File shape (sizes in m, poses as gates: ``rpy_deg`` with ``R = Rz(yaw) Ry(pitch) Rx(roll)``)::

    [map]
    file = "cloud.ply"            # optional: .ply, .pcd, .npy/.npz (N x 3, m) or OctoMap .bt
    voxel_m = 0.1                 # occupancy grid voxel (default 0.1)
    bounds_m = [[0, 0, 0], [20, 10, 4]]   # [low, high] (default: the points, start and goal + 1 m)
    start = [1.0, 5.0, 1.5]       # instead of [start] / [end]: at rest there
    goal = [19.0, 5.0, 1.5]
    spacing_m = 0.05              # obstacle sampling (default voxel_m / 2); for a file: its point
                                  #   spacing (default: the median nearest-neighbour distance)
    max_grid_mb = 1024            # cap on the grid and its route search
    [[map.obstacles]]
    kind = "box"                  # box: center, size, rpy_deg
    center = [5, 5, 1]
    size = [1, 2, 2]
    [[map.obstacles]]
    kind = "cylinder"             # a vertical trunk: base (bottom centre), radius, height
    [[map.obstacles]]
    kind = "wall"                 # center, size = [thickness, width, height], rpy_deg, windows
    windows = [{ shape = "circle", center = [0.0, 0.5], radius = 0.16 },
               { shape = "rectangle", center = [2.0, 0.0], width = 0.35, height = 1.0 }]
    [[map.obstacles]]
    kind = "tube"                 # a bent pipe (thin shell, open ends): points (polyline), radius

or a generated map: ``generator = "forest"`` (``window-wall``, ``rubble``, ``pipe``, ``perlin``)
and ``seed = N`` (the built-in ``map-<kind>-<seed>``), which sets the bounds, start, goal and
obstacles itself.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from morphquad.scenarios.file_types import Coordinate, Positive, Vec3, _Model

GENERATORS = ("forest", "window-wall", "rubble", "pipe", "perlin")
Size = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, le=1e4)]
MAX_OBSTACLES = 20_000


class WindowFile(_Model):
    """One window of a wall: a rectangle (``width``, ``height``) or a circle (``radius``) at
    ``center`` = (y, z) offset from the wall's centre."""

    shape: Literal["rectangle", "circle"]
    center: tuple[Coordinate, Coordinate] = (0.0, 0.0)
    width: Size | None = None
    height: Size | None = None
    radius: Size | None = None

    @model_validator(mode="after")
    def _sizes(self) -> WindowFile:
        need = ("radius",) if self.shape == "circle" else ("width", "height")
        other = [k for k in ("width", "height", "radius") if k not in need and getattr(self, k) is not None]
        missing = [k for k in need if getattr(self, k) is None]
        if missing or other:
            raise ValueError(
                f"a {self.shape} window takes {' and '.join(need)}" + (f", not {other[0]}" if other else "")
            )
        return self

    def half_extent(self) -> tuple[float, float]:
        if self.shape == "circle":
            return float(self.radius), float(self.radius)  # type: ignore[arg-type]
        return float(self.width) / 2, float(self.height) / 2  # type: ignore[arg-type]


class BoxFile(_Model):
    kind: Literal["box"]
    center: Vec3
    size: tuple[Size, Size, Size]
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)


class CylinderFile(_Model):
    kind: Literal["cylinder"]
    base: Vec3
    radius: Size
    height: Size


class WallFile(_Model):
    kind: Literal["wall"]
    center: Vec3
    size: tuple[Size, Size, Size]
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    windows: list[WindowFile] = Field(default_factory=list, max_length=200)

    @model_validator(mode="after")
    def _windows_inside(self) -> WallFile:
        half = (self.size[1] / 2, self.size[2] / 2)
        boxes: list[tuple[tuple[float, float], tuple[float, float]]] = []
        for i, w in enumerate(self.windows):
            e = w.half_extent()
            lo = (w.center[0] - e[0], w.center[1] - e[1])
            hi = (w.center[0] + e[0], w.center[1] + e[1])
            if lo[0] < -half[0] or lo[1] < -half[1] or hi[0] > half[0] or hi[1] > half[1]:
                raise ValueError(
                    f"windows.{i} reaches beyond the wall (width {self.size[1]:g} m, height {self.size[2]:g} m)"
                )
            for j, (lo2, hi2) in enumerate(boxes):
                if lo[0] < hi2[0] and lo2[0] < hi[0] and lo[1] < hi2[1] and lo2[1] < hi[1]:
                    raise ValueError(f"windows.{i} overlaps windows.{j}")
            boxes.append((lo, hi))
        return self


class TubeFile(_Model):
    kind: Literal["tube"]
    points: list[Vec3] = Field(min_length=2, max_length=200)
    radius: Size

    @model_validator(mode="after")
    def _segments(self) -> TubeFile:
        for i, (a, b) in enumerate(zip(self.points[:-1], self.points[1:], strict=True)):
            if sum((x - y) ** 2 for x, y in zip(a, b, strict=True)) < 1e-12:
                raise ValueError(f"points.{i} and points.{i + 1} coincide")
        return self


ObstacleFile = Annotated[BoxFile | CylinderFile | WallFile | TubeFile, Field(discriminator="kind")]


class MapFile(_Model):
    """The ``[map]`` table (module docstring)."""

    file: str | None = Field(default=None, min_length=1, max_length=4096, strict=True)
    obstacles: list[ObstacleFile] = Field(default_factory=list, max_length=MAX_OBSTACLES)
    generator: Literal["forest", "window-wall", "rubble", "pipe", "perlin"] | None = None
    seed: Annotated[int, Field(strict=True, ge=0, le=2**63 - 1)] | None = None
    voxel_m: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.005, le=10)] | None = None
    bounds_m: tuple[Vec3, Vec3] | None = None
    start: Vec3 | None = None
    goal: Vec3 | None = None
    spacing_m: Positive | None = None
    max_grid_mb: Annotated[int, Field(strict=True, ge=1, le=1 << 20)] = 1024

    @model_validator(mode="after")
    def _consistent(self) -> MapFile:
        if self.generator is not None:
            given = [k for k in ("file", "bounds_m", "start", "goal") if getattr(self, k) is not None]
            if self.obstacles:
                given.append("obstacles")
            if given:
                raise ValueError(f"a generated map sets its own {', '.join(given)}")
            if self.seed is None:
                raise ValueError("a generated map needs 'seed'")
            return self
        if self.seed is not None:
            raise ValueError("'seed' goes with 'generator'")
        if self.file is None and not self.obstacles:
            raise ValueError("a map needs a cloud 'file', 'obstacles' or a 'generator'")
        if self.bounds_m is not None and any(lo >= hi for lo, hi in zip(*self.bounds_m, strict=True)):
            raise ValueError("bounds_m: every low corner coordinate must be below the high one")
        if (self.start is None) != (self.goal is None):
            raise ValueError("give both 'start' and 'goal' (or neither, and [start] / [end])")
        return self


def _obstacle(o: BoxFile | CylinderFile | WallFile | TubeFile):
    import numpy as np

    from morphquad.maps import primitives as pr
    from morphquad.scenarios.geometry import rotation_from_rpy_deg

    if isinstance(o, BoxFile):
        return pr.Box(np.array(o.center, float), np.array(o.size, float), rotation_from_rpy_deg(o.rpy_deg))
    if isinstance(o, CylinderFile):
        return pr.Cylinder(np.array(o.base, float), float(o.radius), float(o.height))
    if isinstance(o, WallFile):
        windows = tuple(
            pr.Window(
                w.shape,
                np.array(w.center, float),
                width_m=float(w.width or 0.0),
                height_m=float(w.height or 0.0),
                radius_m=float(w.radius or 0.0),
            )
            for w in o.windows
        )
        return pr.Wall(np.array(o.center, float), np.array(o.size, float), rotation_from_rpy_deg(o.rpy_deg), windows)
    return pr.Tube(np.array(o.points, float), float(o.radius))


def cloud_spacing_m(points) -> float:
    """The median distance from up to 2000 of ``points`` (N, 3) to their nearest other point, m."""
    import numpy as np
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    sample = points if len(points) <= 2000 else points[rng.choice(len(points), 2000, replace=False)]
    d, _ = cKDTree(points).query(sample, k=2)
    return float(np.median(d[:, 1]))


def to_map_spec(mf: MapFile, *, base_dir, source: str):
    """The frozen :class:`~morphquad.maps.spec.MapSpec` and the (start, goal) positions (or None)
    of a validated ``[map]`` table; a relative ``file`` is read from ``base_dir``.

    Raises
    ------
    MapInputError
        The cloud cannot be read or is unusable (named: file and field), or the points leave the
        default bounds empty.
    """
    from pathlib import Path

    import numpy as np

    from morphquad.maps.cloud import check_cloud, read_cloud
    from morphquad.maps.primitives import obstacle_points
    from morphquad.maps.spec import MapSpec

    mb = int(mf.max_grid_mb) << 20
    if mf.generator is not None:
        from morphquad.maps.builtin import generate

        g = generate(mf.generator, int(mf.seed))  # type: ignore[arg-type]
        voxel = float(mf.voxel_m or g.voxel_m)
        spacing = float(mf.spacing_m or g.spacing_m)
        pts = np.concatenate([g.points_m, obstacle_points(g.obstacles, spacing)])
        spec = MapSpec(
            points_m=check_cloud(pts, f"{source}: map.generator"),
            bounds_m=g.bounds_m,
            voxel_m=voxel,
            spacing_m=max(spacing, g.spacing_m) if len(g.points_m) else spacing,
            obstacles=g.obstacles,
            max_grid_bytes=mb,
            source=f"generator:{mf.generator}-{mf.seed}",
        )
        return spec, (g.start_m, g.goal_m)
    voxel = float(mf.voxel_m or 0.1)
    obstacles = tuple(_obstacle(o) for o in mf.obstacles)
    parts, spacing, origin = [], 0.0, []
    if mf.file is not None:
        path = Path(mf.file)
        if not path.is_absolute():
            path = Path(base_dir) / path
        cloud = read_cloud(path)
        parts.append(cloud)
        spacing = float(mf.spacing_m) if mf.spacing_m is not None else cloud_spacing_m(cloud)
        origin.append(str(path))
    if obstacles:
        sampling = float(mf.spacing_m or voxel / 2)
        parts.append(obstacle_points(obstacles, sampling))
        spacing = max(spacing, sampling)
        origin.append(f"{len(obstacles)} obstacles")
    pts = check_cloud(np.concatenate(parts), f"{source}: map")
    if mf.bounds_m is not None:
        bounds = np.array(mf.bounds_m, dtype=float)
    else:
        ends = [np.array(p) for p in (mf.start, mf.goal) if p is not None]
        everything = np.concatenate([pts, np.array(ends).reshape(-1, 3)])
        bounds = np.stack([everything.min(axis=0) - 1.0, everything.max(axis=0) + 1.0])
    spec = MapSpec(
        points_m=pts,
        bounds_m=bounds,
        voxel_m=voxel,
        spacing_m=spacing,
        obstacles=obstacles,
        max_grid_bytes=mb,
        source=" + ".join(origin),
    )
    given = None if mf.start is None else (np.array(mf.start, float), np.array(mf.goal, float))
    return spec, given
