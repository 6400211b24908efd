"""The frozen map a scenario carries: the raw points, the bounds, the voxel and the primitives."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphquad.maps.primitives import Obstacle

DEFAULT_MAX_GRID_MB = 1024
"""Default cap on the occupancy grid and its route search, MiB (``[map] max_grid_mb``)."""


@dataclass(frozen=True, kw_only=True)
class MapSpec:
    """A map: everything the front end, the corridor and the verdict read.

    Attributes
    ----------
    points_m : ndarray (N, 3)
        The raw points, m, world z up: the cloud file's points and the obstacles' surface samples.
        The verdict measures the frame's distance to these.
    bounds_m : ndarray (2, 3)
        The box the frame must stay in, [low; high] (x, y, z), m.
    voxel_m : float
        Edge of the occupancy grid's cubic voxels, m.
    spacing_m : float
        The points' spacing, m: every surface point lies within it of a sample (for primitives:
        their sampling; for a cloud: the median nearest-neighbour distance unless the file gives
        it).  A plan keeps at least this clearance from the points.
    obstacles : tuple
        The primitives (:mod:`morphquad.maps.primitives`), for the solid-inside checks.
    max_grid_bytes : int
        Cap on the grid and its route search (refused beyond, naming the size it would need).
    source : str
        Where the points came from (a file path, ``obstacles``, or ``generator:<kind>-<seed>``).
    """

    points_m: np.ndarray = field(repr=False)
    bounds_m: np.ndarray
    voxel_m: float
    spacing_m: float
    obstacles: tuple[Obstacle, ...] = field(default=(), repr=False)
    max_grid_bytes: int = DEFAULT_MAX_GRID_MB << 20
    source: str = ""

    @property
    def extent_m(self) -> np.ndarray:
        """Size of the bounds along x, y, z, m, (3,)."""
        return self.bounds_m[1] - self.bounds_m[0]

    def in_bounds(self, point_m: np.ndarray) -> bool:
        """True when ``point_m`` (3,) lies inside the bounds (edges included)."""
        p = np.asarray(point_m, dtype=float)
        return bool(np.all(p >= self.bounds_m[0]) and np.all(p <= self.bounds_m[1]))
