"""Compiled kernels of the occupancy grid: the raw points' bucket sort, the clearance marking
and the coarse grid of the route search.

Grids are bit-packed along z: cell ``(i, j, k)`` of an ``(nx, ny, nz)`` grid is bit ``k % 64``
of word ``(i * ny + j) * W + k // 64`` of a uint64 array, ``W = ceil(nz / 64)`` words per
column; a set bit is a blocked cell.  Cell ``(i, j, k)`` has its centre at
``origin + (i + 0.5, j + 0.5, k + 0.5) * voxel``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)

ONES = np.uint64(0xFFFFFFFFFFFFFFFF)


@numba.njit(cache=True, inline="always")
def words_per_column(nz):
    """Words of a bit-packed column of ``nz`` cells."""
    return (nz + 63) >> 6


@numba.njit(cache=True, inline="always")
def is_blocked(bits, ny, w, i, j, k):
    """True when cell ``(i, j, k)`` of a bit-packed grid (``w`` words a column) is blocked."""
    return (bits[(i * ny + j) * w + (k >> 6)] >> np.uint64(k & 63)) & np.uint64(1) != 0


@numba.njit(cache=True, inline="always")
def _run(k0, k1):
    """Bits ``k0..k1`` (0 <= k0 <= k1 <= 63) set."""
    return ((np.uint64(2) << np.uint64(k1)) - np.uint64(1)) ^ ((np.uint64(1) << np.uint64(k0)) - np.uint64(1))


@numba.njit(cache=True, inline="always")
def set_run(bits, base, k0, k1):
    """Block cells ``k0..k1`` of the column whose first word is ``bits[base]``."""
    w0, w1 = k0 >> 6, k1 >> 6
    if w0 == w1:
        bits[base + w0] |= _run(k0 & 63, k1 & 63)
        return
    bits[base + w0] |= _run(k0 & 63, 63)
    for w in range(w0 + 1, w1):
        bits[base + w] = ONES
    bits[base + w1] |= _run(0, k1 & 63)


@numba.njit(cache=True)
def extent(points):
    """The points' (N, 3) smallest and largest coordinates, (3,) each (one pass: numpy's axis-0
    reduction of an (N, 3) array strides through it)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for q in range(points.shape[0]):
        for r in range(3):
            v = points[q, r]
            lo[r] = min(lo[r], v)
            hi[r] = max(hi[r], v)
    return lo, hi


@numba.njit(cache=True)
def bucket_sort(points, origin, bucket, nb):
    """The points sorted by cubic bucket of edge ``bucket`` (a counting sort, stable): bucket
    ``b = (a * nb[1] + c) * nb[2] + d`` holds ``sorted[starts[b]:starts[b + 1]]``; points
    outside the ``nb`` (3,) buckets from ``origin`` go to the nearest one.

    Returns (sorted (N, 3) float64, starts (prod(nb) + 1,) int64)."""
    n = points.shape[0]
    keys = np.empty(n, dtype=np.int64)
    starts = np.zeros(nb[0] * nb[1] * nb[2] + 1, dtype=np.int64)
    for q in range(n):
        a = min(max(int(math.floor((points[q, 0] - origin[0]) / bucket)), 0), nb[0] - 1)
        c = min(max(int(math.floor((points[q, 1] - origin[1]) / bucket)), 0), nb[1] - 1)
        d = min(max(int(math.floor((points[q, 2] - origin[2]) / bucket)), 0), nb[2] - 1)
        keys[q] = (a * nb[1] + c) * nb[2] + d
        starts[keys[q] + 1] += 1
    for b in range(starts.shape[0] - 1):
        starts[b + 1] += starts[b]
    fill = starts[:-1].copy()
    out = np.empty((n, 3))
    for q in range(n):
        p = fill[keys[q]]
        fill[keys[q]] = p + 1
        out[p, 0], out[p, 1], out[p, 2] = points[q, 0], points[q, 1], points[q, 2]
    return out, starts


@numba.njit(cache=True)
def mark_points(points, origin, voxel, nx, ny, nz, radius, bits):
    """Block every cell whose centre lies within ``radius`` of a point (N, 3): per point, the
    columns of its disc, each set as one run of its column's bits."""
    w = words_per_column(nz)
    r2 = radius * radius
    rv = radius / voxel
    for n in range(points.shape[0]):
        fx = (points[n, 0] - origin[0]) / voxel - 0.5
        fy = (points[n, 1] - origin[1]) / voxel - 0.5
        fz = (points[n, 2] - origin[2]) / voxel - 0.5
        i0, i1 = max(0, int(math.ceil(fx - rv))), min(nx - 1, int(math.floor(fx + rv)))
        j0, j1 = max(0, int(math.ceil(fy - rv))), min(ny - 1, int(math.floor(fy + rv)))
        for i in range(i0, i1 + 1):
            dx = (i - fx) * voxel
            for j in range(j0, j1 + 1):
                dy = (j - fy) * voxel
                rest = r2 - dx * dx - dy * dy
                if rest < 0.0:
                    continue
                hz = math.sqrt(rest) / voxel
                k0, k1 = max(0, int(math.ceil(fz - hz))), min(nz - 1, int(math.floor(fz + hz)))
                if k0 <= k1:
                    set_run(bits, (i * ny + j) * w, k0, k1)


@numba.njit(cache=True)
def mark_bounds(nx, ny, nz, layers, bits):
    """Block the ``layers`` outermost cells (at least one) of the grid on every face."""
    w = words_per_column(nz)
    top = min(layers, nz)
    for i in range(nx):
        for j in range(ny):
            base = (i * ny + j) * w
            if i < layers or j < layers or i >= nx - layers or j >= ny - layers:
                set_run(bits, base, 0, nz - 1)
            else:
                set_run(bits, base, 0, top - 1)
                set_run(bits, base, max(nz - layers, 0), nz - 1)


@numba.njit(cache=True)
def coarsen(bits, nx, ny, nz, f):
    """The grid ``f`` times coarser: a coarse cell is blocked when every fine cell of its block
    is (cells beyond the fine grid count as blocked), so every fine path has a coarse one.

    Returns (coarse bits, cx, cy, cz)."""
    w = words_per_column(nz)
    cx, cy, cz = (nx + f - 1) // f, (ny + f - 1) // f, (nz + f - 1) // f
    cw = words_per_column(cz)
    out = np.empty(cx * cy * cw, dtype=np.uint64)
    free = np.empty(w, dtype=np.uint64)
    for a in range(cx):
        for b in range(cy):
            for q in range(w):
                free[q] = 0
            for i in range(a * f, min(a * f + f, nx)):
                for j in range(b * f, min(b * f + f, ny)):
                    base = (i * ny + j) * w
                    for q in range(w):
                        free[q] |= ~bits[base + q]
            cbase = (a * cy + b) * cw
            for q in range(cw):
                out[cbase + q] = ONES
            for c in range(cz):
                for k in range(c * f, min(c * f + f, nz)):
                    if (free[k >> 6] >> np.uint64(k & 63)) & np.uint64(1):
                        out[cbase + (c >> 6)] &= ~(np.uint64(1) << np.uint64(c & 63))
                        break
    return out, cx, cy, cz


@numba.njit(cache=True)
def unpack(bits, nx, ny, nz):
    """The bit-packed grid as (nx * ny * nz,) uint8, C order (1 = blocked)."""
    w = words_per_column(nz)
    out = np.empty(nx * ny * nz, dtype=np.uint8)
    for c in range(nx * ny):
        for k in range(nz):
            out[c * nz + k] = (bits[c * w + (k >> 6)] >> np.uint64(k & 63)) & np.uint64(1)
    return out


@numba.njit(cache=True)
def _spread_z(src, ncol, w, nz, out):
    """``out`` = ``src`` with every set bit spread one cell up and one down its column."""
    rem = nz & 63
    top = ONES if rem == 0 else (np.uint64(1) << np.uint64(rem)) - np.uint64(1)
    one, last = np.uint64(1), np.uint64(63)
    for c in range(ncol):
        base = c * w
        for q in range(w):
            x = src[base + q]
            v = x | (x << one) | (x >> one)
            if q > 0:
                v |= src[base + q - 1] >> last
            if q < w - 1:
                v |= src[base + q + 1] << last
            out[base + q] = v
        out[base + w - 1] &= top


@numba.njit(cache=True)
def near_band(bits, nx, ny, nz, reach):
    """The cells whose centre lies within ``reach`` cells of a blocked cell's centre (the blocked
    ones included): the grid dilated by a ball of radius ``reach``, bit-packed alike.

    Per column offset ``(di, dj)`` of the ball's disc, the source column spread along z by
    ``floor(sqrt(reach^2 - di^2 - dj^2))`` cells is OR-ed in; the spreads are made one cell at a
    time, so three grids' words are held at once."""
    w = words_per_column(nz)
    p = int(math.floor(reach + 1e-9))
    ncol = nx * ny
    level = bits.copy()
    spare = np.empty_like(bits)
    out = np.zeros_like(bits)
    r2 = reach * reach + 1e-9
    for h in range(p + 1):
        if h > 0:
            _spread_z(level, ncol, w, nz, spare)
            level, spare = spare, level
        for di in range(-p, p + 1):
            for dj in range(-p, p + 1):
                rest = r2 - di * di - dj * dj
                if rest < 0.0 or int(math.floor(math.sqrt(rest))) != h:
                    continue
                for i in range(max(0, -di), min(nx, nx - di)):
                    for j in range(max(0, -dj), min(ny, ny - dj)):
                        a = (i * ny + j) * w
                        b = ((i + di) * ny + j + dj) * w
                        for q in range(w):
                            out[a + q] |= level[b + q]
    return out
