"""Compiled kernels of the front-end route: A* over a bit-packed grid (the whole grid, or only
the cells of a set of blocks), breadth-first steps, the descent along them, line of sight and
the shortcut.

Grids are bit-packed as in :mod:`morphquad.maps.grid_kernels`.  Moves are 26-connected with
costs 1, sqrt 2 and sqrt 3 voxels, held as integers in 1/1024 voxel (:data:`STEP_COSTS`, rounded
to within 2e-4): with the octile heuristic on the same integers (the grid distance without
obstacles: consistent) the search pops cells in order of an integer key, so its open list is a
ring of buckets with one linked list each (push and pop in constant time; an improved cell gets
a new entry) instead of a binary heap.  A move into a cell of the *near* band (bit-packed alike)
may cost more (``near_cost`` (26,), at least the plain costs, so the heuristic stays
consistent): the search then keeps off obstacles where the detour is worth it.  Work arrays are
indexed by *slot*: the cell's index in the whole grid, or for a block search
``id * b^3 + (i % b, j % b, k % b)`` of the cell's block ``id``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.maps.grid_kernels import is_blocked, words_per_column

C1, C2, C3 = 1024, 1448, 1774
STEP_COSTS = (C1, C2, C3)
"""Integer costs of a face, edge and corner move: 1, sqrt 2, sqrt 3 voxels in 1/1024 voxel."""
UNIT = 1024
CLOSED = np.uint8(128)
START_DIR = 26
UNREACHED = 65535


@numba.njit(cache=True)
def neighbours():
    """The 26 moves: offsets (26, 3) int64 and their integer costs (26,) int64."""
    off = np.empty((26, 3), dtype=np.int64)
    cost = np.empty(26, dtype=np.int64)
    n = 0
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            for dk in (-1, 0, 1):
                s = abs(di) + abs(dj) + abs(dk)
                if s == 0:
                    continue
                off[n, 0], off[n, 1], off[n, 2] = di, dj, dk
                cost[n] = C1 if s == 1 else (C2 if s == 2 else C3)
                n += 1
    return off, cost


@numba.njit(cache=True, inline="always")
def octile(di, dj, dk):
    """The 26-connected grid distance without obstacles, in the integer costs."""
    a, b, c = abs(di), abs(dj), abs(dk)
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    return C3 * c + C2 * (b - c) + C1 * (a - b)


@numba.njit(cache=True, inline="always")
def _slot(i, j, k, ny, nz, b, dv, md, blockid, by, bz):
    """The work-array slot of cell (i, j, k): its grid index (b == 0) or its place in its block
    (-1 when the block is not searched)."""
    if b == 0:
        return (i * ny + j) * nz + k
    bid = blockid[(dv[i] * by + dv[j]) * bz + dv[k]]
    if bid < 0:
        return -1
    return (bid * b + md[i]) * b * b + md[j] * b + md[k]


@numba.njit(cache=True)
def ring_size(near_cost):
    """Buckets of the open list's ring: a power of two above the largest key rise of one move
    (its cost plus C3, the heuristic's largest rise)."""
    n = 1
    while n <= near_cost.max() + C3 + C3:
        n <<= 1
    return n


@numba.njit(cache=True)
def astar(bits, near, near_cost, nx, ny, nz, start, goal, b, blockid, blockcell, budget, g, parent, pool):
    """A* from cell ``start`` to cell ``goal`` (3,) over the free cells (26-connected, integer
    costs, octile heuristic: the shortest grid path; ties go to the cell pushed last); the goal
    counts as free.  A move into a cell set in ``near`` (bit-packed, or of size 0: none) costs
    ``near_cost[d]`` instead of the plain cost.  With ``b > 0`` only the cells of the blocks
    ``blockid[block] >= 0`` (the grid cut in b x b x b blocks, C order; ``blockcell[id]`` the
    block of each id) are searched.
    Gives up after closing ``budget`` cells.

    g (slots,) int32 and parent (slots,) uint8 are work arrays; pool (2, m) int32 holds the open
    list's entries (a cell, the next entry in its bucket): a cell improved while open gets a new
    entry, the old one is skipped when it comes up.

    Returns (status: 1 found, 0 no path, -1 over budget or a key beyond int32, -2 the pool is
    full; path (k, 3) int64 cells from start to goal, empty unless found; closed count; the
    closed cell nearest the goal (3,))."""
    off, cost = neighbours()
    mx = max(nx, ny, nz) + 1
    dv = np.zeros(mx, dtype=np.int64)
    md = np.zeros(mx, dtype=np.int64)
    if b > 0:
        for q in range(mx):
            dv[q], md[q] = q // b, q % b
    by = (ny + b - 1) // b if b > 0 else 1
    bz = (nz + b - 1) // b if b > 0 else 1
    g[:] = -1
    parent[:] = 0
    soft = near.shape[0] > 0
    nb = ring_size(near_cost)
    mask = nb - 1
    head = np.full(nb, -1, dtype=np.int32)
    gi, gj, gk = goal[0], goal[1], goal[2]
    s = _slot(start[0], start[1], start[2], ny, nz, b, dv, md, blockid, by, bz)
    t = _slot(gi, gj, gk, ny, nz, b, dv, md, blockid, by, bz)
    best = start.copy()
    if s < 0 or t < 0:
        return 0, np.empty((0, 3), dtype=np.int64), 0, best
    cap = pool.shape[1]
    cur = octile(start[0] - gi, start[1] - gj, start[2] - gk)
    best_h = cur
    g[s], parent[s] = 0, START_DIR
    pool[0, 0], pool[1, 0] = s, -1
    head[cur & mask] = 0
    used, free, count = 1, -1, 1
    closed, status = 0, 0
    w = words_per_column(nz)
    while count > 0:
        bk = cur & mask
        e = head[bk]
        if e < 0:
            cur += 1
            continue
        head[bk] = pool[1, e]
        c = pool[0, e]
        pool[1, e] = free
        free = e
        count -= 1
        if parent[c] & CLOSED:
            continue  # an entry from before the cell was improved
        parent[c] |= CLOSED
        closed += 1
        if b == 0:
            ci, rem = c // (ny * nz), c % (ny * nz)
            cj, ck = rem // nz, rem % nz
        else:
            ci, cj, ck = _cell_of_slot(c, b, blockcell, by, bz)
        gc = g[c]
        if cur - gc < best_h:
            best_h = cur - gc
            best[0], best[1], best[2] = ci, cj, ck
        if c == t:
            status = 1
            break
        if closed >= budget or cur > 2**31 - 2 * nb:
            status = -1
            break
        for d in range(26):
            i, j, k = ci + off[d, 0], cj + off[d, 1], ck + off[d, 2]
            if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
                continue
            if is_blocked(bits, ny, w, i, j, k) and not (i == gi and j == gj and k == gk):
                continue
            if b == 0:  # the slot, written out (an inlined helper with early returns runs 3x slower)
                m = (i * ny + j) * nz + k
            else:
                bid = blockid[(dv[i] * by + dv[j]) * bz + dv[k]]
                if bid < 0:
                    continue
                m = (bid * b + md[i]) * b * b + md[j] * b + md[k]
            if parent[m] & CLOSED:
                continue
            gm = gc + (near_cost[d] if soft and is_blocked(near, ny, w, i, j, k) else cost[d])
            if g[m] >= 0 and gm >= g[m]:
                continue
            if free < 0:
                if used == cap:
                    return -2, np.empty((0, 3), dtype=np.int64), closed, best
                free = used
                pool[1, used] = -1
                used += 1
            g[m] = gm
            parent[m] = d
            fb = (gm + octile(i - gi, j - gj, k - gk)) & mask
            e = free
            free = pool[1, e]
            pool[0, e], pool[1, e] = m, head[fb]
            head[fb] = e
            count += 1
    if status != 1:
        return status, np.empty((0, 3), dtype=np.int64), closed, best
    return 1, _trace(start, goal, t, b, blockid, ny, nz, dv, md, by, bz, off, parent), closed, best


@numba.njit(cache=True, inline="always")
def _cell_of_slot(c, b, blockcell, by, bz):
    """Cell (i, j, k) of slot ``c`` of a block search."""
    b3 = b * b * b
    lb, rem = blockcell[c // b3], c % b3
    bi, r2 = lb // (by * bz), lb % (by * bz)
    return bi * b + rem // (b * b), (r2 // bz) * b + (rem // b) % b, (r2 % bz) * b + rem % b


@numba.njit(cache=True)
def _trace(start, goal, t, b, blockid, ny, nz, dv, md, by, bz, off, parent):
    """The path from the start to the goal along the parents, (k, 3) cells."""
    n = 1
    i, j, k = goal[0], goal[1], goal[2]
    c = t
    while parent[c] & ~CLOSED != START_DIR:
        d = parent[c] & ~CLOSED
        i, j, k = i - off[d, 0], j - off[d, 1], k - off[d, 2]
        c = _slot(i, j, k, ny, nz, b, dv, md, blockid, by, bz)
        n += 1
    path = np.empty((n, 3), dtype=np.int64)
    i, j, k = goal[0], goal[1], goal[2]
    c = t
    for q in range(n - 1, -1, -1):
        path[q, 0], path[q, 1], path[q, 2] = i, j, k
        if q > 0:
            d = parent[c] & ~CLOSED
            i, j, k = i - off[d, 0], j - off[d, 1], k - off[d, 2]
            c = _slot(i, j, k, ny, nz, b, dv, md, blockid, by, bz)
    return path


@numba.njit(cache=True)
def tube_blocks(path, cx, cy, cz, width, blockid):
    """Number the blocks within ``width`` blocks (Chebyshev) of the block path (k, 3):
    ``blockid`` (cx*cy*cz,) int32, all -1 on entry, gets each one's id.

    Returns blockcell (m,) int64: the block index of each id."""
    span = 2 * width + 1
    cell = np.empty(path.shape[0] * span**3, dtype=np.int64)
    m = 0
    for q in range(path.shape[0]):
        for a in range(max(path[q, 0] - width, 0), min(path[q, 0] + width + 1, cx)):
            for b in range(max(path[q, 1] - width, 0), min(path[q, 1] + width + 1, cy)):
                for c in range(max(path[q, 2] - width, 0), min(path[q, 2] + width + 1, cz)):
                    lb = (a * cy + b) * cz + c
                    if blockid[lb] < 0:
                        blockid[lb] = m
                        cell[m] = lb
                        m += 1
    return cell[:m]


@numba.njit(cache=True)
def bfs_steps(bits, nx, ny, nz, start, goal, steps):
    """Breadth-first steps (26-connected) from ``start`` over the free cells until ``goal`` (which
    counts as free) is reached: ``steps`` (nx*ny*nz,) uint16 gets each visited cell's count
    (saturating at 65534), :data:`UNREACHED` elsewhere.

    Returns (reached, the visited cell nearest ``goal`` (3,), visited count)."""
    off, _ = neighbours()
    w = words_per_column(nz)
    nyz = ny * nz
    steps[:] = UNREACHED
    cap = 1 << 16
    ring = np.empty(cap, dtype=np.int64)
    head, count = 0, 1
    s = (start[0] * ny + start[1]) * nz + start[2]
    t = (goal[0] * ny + goal[1]) * nz + goal[2]
    ring[0] = s
    steps[s] = 0
    best, best_h = s, octile(start[0] - goal[0], start[1] - goal[1], start[2] - goal[2])
    visited = 0
    reached = False
    while count > 0:
        c = ring[head]
        head = head + 1 if head + 1 < cap else 0
        count -= 1
        visited += 1
        ci, rem = c // nyz, c % nyz
        cj, ck = rem // nz, rem % nz
        h = octile(ci - goal[0], cj - goal[1], ck - goal[2])
        if h < best_h:
            best, best_h = c, h
        if c == t:
            reached = True
            break
        nxt = min(int(steps[c]) + 1, UNREACHED - 1)
        for d in range(26):
            i, j, k = ci + off[d, 0], cj + off[d, 1], ck + off[d, 2]
            if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
                continue
            m = (i * ny + j) * nz + k
            if steps[m] != UNREACHED or (m != t and is_blocked(bits, ny, w, i, j, k)):
                continue
            steps[m] = nxt
            if count == cap:  # grow the ring, unrolled from head
                bigger = np.empty(2 * cap, dtype=np.int64)
                for q in range(count):
                    bigger[q] = ring[(head + q) % cap]
                ring, head, cap = bigger, 0, 2 * cap
            tail = head + count
            ring[tail - cap if tail >= cap else tail] = m
            count += 1
    closest = np.empty(3, dtype=np.int64)
    closest[0], rem = best // nyz, best % nyz
    closest[1], closest[2] = rem // nz, rem % nz
    return reached, closest, visited


@numba.njit(cache=True)
def descend(bits, nx, ny, nz, start, goal, steps):
    """The path from ``start`` down the breadth-first ``steps`` (run from ``goal``) to ``goal``:
    at each cell the neighbour one step nearer, the one nearest the goal (Euclidean) among them.
    (k, 3) int64 cells; a shortest path in steps."""
    off, _ = neighbours()
    s = (start[0] * ny + start[1]) * nz + start[2]
    n = int(steps[s]) + 1
    path = np.empty((n, 3), dtype=np.int64)
    ci, cj, ck = start[0], start[1], start[2]
    for q in range(n):
        path[q, 0], path[q, 1], path[q, 2] = ci, cj, ck
        here = int(steps[(ci * ny + cj) * nz + ck])
        if here == 0:
            return path[: q + 1]
        best, bi, bj, bk = np.inf, ci, cj, ck
        for d in range(26):
            i, j, k = ci + off[d, 0], cj + off[d, 1], ck + off[d, 2]
            if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
                continue
            if int(steps[(i * ny + j) * nz + k]) != here - 1:
                continue
            e = (i - goal[0]) ** 2 + (j - goal[1]) ** 2 + (k - goal[2]) ** 2
            if e < best:
                best, bi, bj, bk = e, i, j, k
        ci, cj, ck = bi, bj, bk
    return path


@numba.njit(cache=True)
def visible(bits, near, nx, ny, nz, a, b, e0, e1):
    """The length, in voxels, of the segment between cells ``a`` and ``b`` (3,) int that runs
    through cells set in ``near`` (size 0: none), or -1 when a cell it crosses is blocked.
    Sampled every quarter voxel (nearest cell); the cells of index ``e0`` and ``e1`` (C order)
    count as free."""
    w = words_per_column(nz)
    soft = near.shape[0] > 0
    d = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
    steps = max(1, int(math.ceil(d * 4.0)))
    inside = 0
    for s in range(steps + 1):
        t = s / steps
        i = int(math.floor(a[0] + t * (b[0] - a[0]) + 0.5))
        j = int(math.floor(a[1] + t * (b[1] - a[1]) + 0.5))
        k = int(math.floor(a[2] + t * (b[2] - a[2]) + 0.5))
        if i < 0 or j < 0 or k < 0 or i >= nx or j >= ny or k >= nz:
            return -1.0
        c = (i * ny + j) * nz + k
        if c == e0 or c == e1:
            continue
        if is_blocked(bits, ny, w, i, j, k):
            return -1.0
        if soft and is_blocked(near, ny, w, i, j, k):
            inside += 1
    return inside * d / (steps + 1)


@numba.njit(cache=True)
def shortcut(bits, near, nx, ny, nz, path, slack):
    """Indices into ``path`` (k, 3) of a greedy line-of-sight shortcut: from each kept cell, the
    farthest later cell in sight whose segment runs no longer through the ``near`` band
    (:func:`visible`) than the stretch of path it replaces, plus ``slack`` voxels (the path's
    first and last cells count as free)."""
    k = path.shape[0]
    w = words_per_column(nz)
    e0 = (path[0, 0] * ny + path[0, 1]) * nz + path[0, 2]
    e1 = (path[k - 1, 0] * ny + path[k - 1, 1]) * nz + path[k - 1, 2]
    run = np.zeros(k)  # length of path within the band, from its start to each cell, voxels
    for q in range(1, k):
        step = math.sqrt(float(((path[q] - path[q - 1]) ** 2).sum()))
        inb = near.shape[0] > 0 and is_blocked(near, ny, w, path[q, 0], path[q, 1], path[q, 2])
        run[q] = run[q - 1] + (step if inb else 0.0)
    keep = np.empty(k, dtype=np.int64)
    keep[0] = 0
    n = 1
    i = 0
    while i < k - 1:
        j = i + 1
        for q in range(k - 1, i + 1, -1):
            inside = visible(bits, near, nx, ny, nz, path[i], path[q], e0, e1)
            if inside >= 0.0 and inside <= run[q] - run[i] + slack:
                j = q
                break
        keep[n] = j
        n += 1
        i = j
    return keep[:n]
