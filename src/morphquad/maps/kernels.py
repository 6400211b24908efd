"""Compiled kernels of the map pipeline: queries of the raw points' bucket index (box, frame
distance) and FIRI's corridor steps.  The grid and the route search are in
:mod:`morphquad.maps.grid_kernels` and :mod:`morphquad.maps.route_kernels`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)


@numba.njit(cache=True)
def points_in_box(sorted_points, starts, origin, bucket, nb, lo, hi):
    """The indexed points inside the box [lo, hi] (3,), (m, 3)."""
    b0 = np.empty(3, dtype=np.int64)
    b1 = np.empty(3, dtype=np.int64)
    for r in range(3):
        b0[r] = min(max(int(math.floor((lo[r] - origin[r]) / bucket)), 0), nb[r] - 1)
        b1[r] = min(max(int(math.floor((hi[r] - origin[r]) / bucket)), 0), nb[r] - 1)
    count = 0
    for i in range(b0[0], b1[0] + 1):
        for j in range(b0[1], b1[1] + 1):
            base = (i * nb[1] + j) * nb[2]
            count += starts[base + b1[2] + 1] - starts[base + b0[2]]
    out = np.empty((count, 3))
    m = 0
    for i in range(b0[0], b1[0] + 1):
        for j in range(b0[1], b1[1] + 1):
            base = (i * nb[1] + j) * nb[2]
            for q in range(starts[base + b0[2]], starts[base + b1[2] + 1]):
                x, y, z = sorted_points[q, 0], sorted_points[q, 1], sorted_points[q, 2]
                if lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and lo[2] <= z <= hi[2]:
                    out[m, 0], out[m, 1], out[m, 2] = x, y, z
                    m += 1
    return out[:m]


@numba.njit(cache=True)
def frame_distances(sorted_points, starts, origin, bucket, nb, centre, normal, radius, half_h, reach):
    """Distance from each frame (a solid cylinder: disc of ``radius[t]`` about ``centre[t]`` with
    unit axis ``normal[t]``, half-thickness ``half_h``) to the nearest indexed point, m; negative
    inside (minus the depth).  Points farther than ``reach`` beyond the frame are not visited:
    where none is nearer the result is ``reach`` (a lower bound).

    centre, normal (T, 3); radius (T,).  Returns distance (T,) and the nearest point (T, 3)
    (NaN where none was within reach)."""
    T = centre.shape[0]
    dist = np.empty(T)
    near = np.full((T, 3), np.nan)
    for t in range(T):
        ext = radius[t] + half_h + reach
        best = reach
        b0 = np.empty(3, dtype=np.int64)
        b1 = np.empty(3, dtype=np.int64)
        for r in range(3):
            b0[r] = min(max(int(math.floor((centre[t, r] - ext - origin[r]) / bucket)), 0), nb[r] - 1)
            b1[r] = min(max(int(math.floor((centre[t, r] + ext - origin[r]) / bucket)), 0), nb[r] - 1)
        for i in range(b0[0], b1[0] + 1):
            for j in range(b0[1], b1[1] + 1):
                base = (i * nb[1] + j) * nb[2]
                for q in range(starts[base + b0[2]], starts[base + b1[2] + 1]):
                    dx = sorted_points[q, 0] - centre[t, 0]
                    dy = sorted_points[q, 1] - centre[t, 1]
                    dz = sorted_points[q, 2] - centre[t, 2]
                    a = dx * normal[t, 0] + dy * normal[t, 1] + dz * normal[t, 2]
                    bx, by, bz = dx - a * normal[t, 0], dy - a * normal[t, 1], dz - a * normal[t, 2]
                    rb = math.sqrt(bx * bx + by * by + bz * bz)
                    da, db = abs(a) - half_h, rb - radius[t]
                    if da <= 0.0 and db <= 0.0:
                        d = max(da, db)
                    else:
                        d = math.sqrt(max(da, 0.0) ** 2 + max(db, 0.0) ** 2)
                    if d < best:
                        best = d
                        near[t, 0], near[t, 1], near[t, 2] = (
                            sorted_points[q, 0],
                            sorted_points[q, 1],
                            sorted_points[q, 2],
                        )
        dist[t] = best
    return dist, near
