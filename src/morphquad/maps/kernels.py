"""Compiled kernels of the map pipeline: the grid's clearance marking, the A* route search, line
of sight, the bucket index of the raw points and the frame's distance to them.

Grids are C-ordered ``(nx, ny, nz)`` uint8 arrays flattened to 1-D; cell ``(i, j, k)`` has its
centre at ``origin + (i + 0.5, j + 0.5, k + 0.5) * voxel``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)

NO_PARENT = 255


@numba.njit(cache=True)
def mark_clearance(points, origin, voxel, nx, ny, nz, radius, out):
    """Set ``out[cell] = 1`` for every cell whose centre lies within ``radius`` of a point, and
    for every cell whose centre is nearer than ``radius`` to a face of the grid's box (the frame
    stays inside the bounds); the outermost layer is always blocked.

    points (N, 3); origin (3,); out (nx*ny*nz,) uint8, C order.  Cost N x (2 radius / voxel)^2
    columns, each filled as one run along z."""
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
                    base = (i * ny + j) * nz
                    out[base + k0 : base + k1 + 1] = 1
    layers = max(1, int(math.ceil(rv - 0.5 - 1e-12)))  # centres at (q + 0.5) voxel from a face
    for i in range(nx):
        for j in range(ny):
            base = (i * ny + j) * nz
            if i < layers or j < layers or i >= nx - layers or j >= ny - layers:
                out[base : base + nz] = 1
            else:
                out[base : base + min(layers, nz)] = 1
                out[base + max(nz - layers, 0) : base + nz] = 1


@numba.njit(cache=True)
def _offsets():
    off = np.empty((26, 3), dtype=np.int64)
    cost = np.empty(26)
    n = 0
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            for dk in (-1, 0, 1):
                if di == 0 and dj == 0 and dk == 0:
                    continue
                off[n, 0], off[n, 1], off[n, 2] = di, dj, dk
                cost[n] = math.sqrt(di * di + dj * dj + dk * dk)
                n += 1
    return off, cost


@numba.njit(cache=True)
def _heap_push(keys, vals, size, key, val):
    i = size
    keys[i], vals[i] = key, val
    while i > 0:
        p = (i - 1) // 2
        if keys[p] <= keys[i]:
            break
        keys[p], keys[i] = keys[i], keys[p]
        vals[p], vals[i] = vals[i], vals[p]
        i = p


@numba.njit(cache=True)
def _heap_pop(keys, vals, size):
    key, val = keys[0], vals[0]
    size -= 1
    keys[0], vals[0] = keys[size], vals[size]
    i = 0
    while True:
        lo, r = 2 * i + 1, 2 * i + 2
        m = i
        if lo < size and keys[lo] < keys[m]:
            m = lo
        if r < size and keys[r] < keys[m]:
            m = r
        if m == i:
            break
        keys[m], keys[i] = keys[i], keys[m]
        vals[m], vals[i] = vals[i], vals[m]
        i = m
    return key, val


@numba.njit(cache=True, inline="always")
def _octile(di, dj, dk):
    """The 26-connected grid distance without obstacles (an exact, consistent heuristic)."""
    a, b, c = abs(di), abs(dj), abs(dk)
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    return 1.7320508075688772 * c + 1.4142135623730951 * (b - c) + (a - b)


UNREACHED = 65535


@numba.njit(cache=True)
def bfs_steps(blocked, nx, ny, nz, start, goal, steps):
    """Breadth-first steps (26-connected) from ``start`` over the free cells, until ``goal`` is
    reached: ``steps`` (nx*ny*nz,) uint16 gets each visited cell's count (saturating at 65534),
    :data:`UNREACHED` elsewhere.  A lower bound on the grid distance that knows the obstacles,
    so it guides :func:`astar` straight to the goal.  The outermost layer must be blocked.

    Returns (reached, closest (3,) the visited cell nearest ``goal``, visited count)."""
    off, _ = _offsets()
    nyz = ny * nz
    stride = np.empty(26, dtype=np.int64)
    for d in range(26):
        stride[d] = (off[d, 0] * ny + off[d, 1]) * nz + off[d, 2]
    steps[:] = UNREACHED
    cap = 1 << 16
    ring = np.empty(cap, dtype=np.int64)
    head, count = 0, 1
    s = (start[0] * ny + start[1]) * nz + start[2]
    t = (goal[0] * ny + goal[1]) * nz + goal[2]
    ring[0] = s
    steps[s] = 0
    best, best_h = s, np.inf
    visited = 0
    reached = False
    while count > 0:
        c = ring[head]
        head = (head + 1) % cap
        count -= 1
        visited += 1
        ci, rem = c // nyz, c % nyz
        h = _octile(ci - goal[0], rem // nz - goal[1], rem % nz - goal[2])
        if h < best_h:
            best, best_h = c, h
        if c == t:
            reached = True
            break
        nxt = min(int(steps[c]) + 1, UNREACHED - 1)
        for d in range(26):
            m = c + stride[d]
            if blocked[m] or steps[m] != UNREACHED:
                continue
            steps[m] = nxt
            if count == cap:  # grow the ring, unrolled from head
                bigger = np.empty(2 * cap, dtype=np.int64)
                for q in range(count):
                    bigger[q] = ring[(head + q) % cap]
                ring, head, cap = bigger, 0, 2 * cap
            ring[(head + count) % cap] = m
            count += 1
    closest = np.empty(3, dtype=np.int64)
    closest[0], rem = best // nyz, best % nyz
    closest[1], closest[2] = rem // nz, rem % nz
    return reached, closest, visited


@numba.njit(cache=True)
def astar(blocked, nx, ny, nz, start, goal, budget, state, parent, g):
    """A* over the free cells (``blocked == 0``), 26-connected, step costs in voxels, with the
    octile heuristic (exact without obstacles, consistent: the shortest grid path); ties go to
    the deeper cell.  Gives up after closing ``budget`` cells.  The outermost layer must be
    blocked (:func:`mark_clearance` does it), so no bounds checks are needed.

    state, parent (nx*ny*nz,) uint8 and g (nx*ny*nz,) float32 are work arrays.

    Returns (status, path, closed): status 1 found, 0 no path, -1 over budget; path (k, 3)
    int64 cells from start to goal (empty unless found).
    """
    off, cost = _offsets()
    nyz = ny * nz
    stride = np.empty(26, dtype=np.int64)
    for d in range(26):
        stride[d] = (off[d, 0] * ny + off[d, 1]) * nz + off[d, 2]
    state[:] = 0
    g[:] = np.inf
    cap = 1 << 12
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    s = (start[0] * ny + start[1]) * nz + start[2]
    t = (goal[0] * ny + goal[1]) * nz + goal[2]
    g[s] = 0.0
    size = 0
    _heap_push(keys, vals, size, 0.0, s)
    size += 1
    closed = 0
    status = 0
    while size > 0:
        _, c = _heap_pop(keys, vals, size)
        size -= 1
        if state[c] == 2:
            continue
        state[c] = 2
        closed += 1
        if c == t:
            status = 1
            break
        if closed >= budget:
            status = -1
            break
        ci, rem = c // nyz, c % nyz
        cj, ck = rem // nz, rem % nz
        gc = g[c]
        for d in range(26):
            m = c + stride[d]
            if blocked[m] or state[m] == 2:
                continue
            gm = gc + cost[d]
            if gm < g[m]:
                g[m] = gm
                parent[m] = d
                state[m] = 1
                if size == cap:
                    cap *= 2
                    k2, v2 = np.empty(cap), np.empty(cap, dtype=np.int64)
                    k2[:size], v2[:size] = keys[:size], vals[:size]
                    keys, vals = k2, v2
                hm = _octile(ci + off[d, 0] - goal[0], cj + off[d, 1] - goal[1], ck + off[d, 2] - goal[2])
                _heap_push(keys, vals, size, (gm + hm) * (1.0 + 1e-9) - 1e-9 * gm, m)
                size += 1
    if status != 1:
        return status, np.empty((0, 3), dtype=np.int64), closed
    count = 1
    c = t
    while c != s:
        c -= stride[parent[c]]
        count += 1
    path = np.empty((count, 3), dtype=np.int64)
    c = t
    for q in range(count - 1, -1, -1):
        path[q, 0], rem = c // nyz, c % nyz
        path[q, 1], path[q, 2] = rem // nz, rem % nz
        if q > 0:
            c -= stride[parent[c]]
    return status, path, closed


@numba.njit(cache=True)
def descend(blocked, nx, ny, nz, start, goal, steps):
    """The path from ``start`` down the breadth-first ``steps`` (run from ``goal``) to ``goal``:
    at each cell the neighbour one step nearer, the one nearest the goal (Euclidean) among them.
    (k, 3) int64 cells; a shortest path in steps."""
    off, _ = _offsets()
    s = (start[0] * ny + start[1]) * nz + start[2]
    k = int(steps[s]) + 1
    path = np.empty((k, 3), dtype=np.int64)
    ci, cj, ck = start[0], start[1], start[2]
    for q in range(k):
        path[q, 0], path[q, 1], path[q, 2] = ci, cj, ck
        c = (ci * ny + cj) * nz + ck
        here = int(steps[c])
        if here == 0:
            return path[: q + 1]
        best, bi, bj, bk = np.inf, ci, cj, ck
        for d in range(26):
            i, j, kk = ci + off[d, 0], cj + off[d, 1], ck + off[d, 2]
            m = (i * ny + j) * nz + kk
            if blocked[m] or int(steps[m]) != here - 1:
                continue
            e = (i - goal[0]) ** 2 + (j - goal[1]) ** 2 + (kk - goal[2]) ** 2
            if e < best:
                best, bi, bj, bk = e, i, j, kk
        ci, cj, ck = bi, bj, bk
    return path


@numba.njit(cache=True)
def visible(blocked, nx, ny, nz, a, b):
    """True when every cell the segment between cell coordinates ``a`` and ``b`` (3,) float
    crosses (sampled every quarter voxel, nearest cell) is free."""
    d = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
    steps = max(1, int(math.ceil(d * 4.0)))
    for s in range(steps + 1):
        t = s / steps
        i = int(math.floor(a[0] + t * (b[0] - a[0]) + 0.5))
        j = int(math.floor(a[1] + t * (b[1] - a[1]) + 0.5))
        k = int(math.floor(a[2] + t * (b[2] - a[2]) + 0.5))
        if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
            return False
        if blocked[(i * ny + j) * nz + k]:
            return False
    return True


@numba.njit(cache=True)
def shortcut(blocked, nx, ny, nz, path):
    """Indices into ``path`` (k, 3) of a greedy line-of-sight shortcut: from each kept cell, the
    farthest later cell still in sight."""
    k = path.shape[0]
    keep = np.empty(k, dtype=np.int64)
    keep[0] = 0
    n = 1
    i = 0
    a = np.empty(3)
    b = np.empty(3)
    while i < k - 1:
        j = i + 1
        for q in range(k - 1, i, -1):
            for r in range(3):
                a[r], b[r] = path[i, r], path[q, r]
            if visible(blocked, nx, ny, nz, a, b):
                j = q
                break
        keep[n] = j
        n += 1
        i = j
    return keep[:n]


@numba.njit(cache=True)
def bucket_keys(points, origin, bucket, nb):
    """The linear bucket index of each point (clipped into the bucket grid ``nb`` (3,))."""
    out = np.empty(points.shape[0], dtype=np.int64)
    for n in range(points.shape[0]):
        idx = np.empty(3, dtype=np.int64)
        for r in range(3):
            v = int(math.floor((points[n, r] - origin[r]) / bucket))
            idx[r] = min(max(v, 0), nb[r] - 1)
        out[n] = (idx[0] * nb[1] + idx[1]) * nb[2] + idx[2]
    return out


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
