"""Compiled kernels of the corridor (FIRI, Wang et al. 2022; GCOPTER's ``firi.hpp``): the
restrictive step's planes, the inscribed ellipsoid's cost and its L-BFGS solver, and the deepest
point of an intersection of half-spaces (the overlap test of :func:`~morphquad.maps.corridor.shortcut`).

Half-spaces are rows ``(u, d)``, ``u`` a unit outward normal, ``{x : u . x <= d}``, metres.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)


@numba.njit(cache=True)
def firi_halfspaces(pts, bd, centre, fwd, back, a, b, clearance, eps):
    """One FIRI restrictive step, world coordinates: for each obstacle point the plane through
    it tangent to the current ellipsoid ``{centre + back u : |u| <= 1}`` scaled up to it; where
    that plane comes nearer than ``clearance`` to the seed segment [a, b], the plane through the
    point normal to its offset from the segment's nearest point instead (then the whole segment
    is at least the point's distance from it).  Greedily the plane nearest the ellipsoid (in its
    metric; bounding faces ``bd`` included) is kept and every point it excludes dropped.

    pts (N, 3); bd (M, 4) rows ``(u, d)``, unit u; centre (3,); fwd, back (3, 3) with
    ``fwd = back^-1``; a, b (3,).  Returns the kept planes (k, 4) rows ``(u, d)``, unit u,
    ``u . x <= d``."""
    N, M = pts.shape[0], bd.shape[0]
    planes = np.empty((N, 4))
    dist = np.empty(N)
    abx, aby, abz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    ab2 = abx * abx + aby * aby + abz * abz
    for i in range(N):
        qx, qy, qz = pts[i, 0], pts[i, 1], pts[i, 2]
        ex, ey, ez = qx - centre[0], qy - centre[1], qz - centre[2]
        y0 = fwd[0, 0] * ex + fwd[0, 1] * ey + fwd[0, 2] * ez
        y1 = fwd[1, 0] * ex + fwd[1, 1] * ey + fwd[1, 2] * ez
        y2 = fwd[2, 0] * ex + fwd[2, 1] * ey + fwd[2, 2] * ez
        # normal of  y . fwd (x - c) = |y|^2  is fwd^T y
        ux = fwd[0, 0] * y0 + fwd[1, 0] * y1 + fwd[2, 0] * y2
        uy = fwd[0, 1] * y0 + fwd[1, 1] * y1 + fwd[2, 1] * y2
        uz = fwd[0, 2] * y0 + fwd[1, 2] * y1 + fwd[2, 2] * y2
        nu = math.sqrt(ux * ux + uy * uy + uz * uz)
        ux, uy, uz = ux / nu, uy / nu, uz / nu
        d = ux * qx + uy * qy + uz * qz
        da = d - (ux * a[0] + uy * a[1] + uz * a[2])
        db = d - (ux * b[0] + uy * b[1] + uz * b[2])
        if da < clearance or db < clearance:  # too near the seed: face away from it
            t = 0.0
            if ab2 > 0.0:
                t = min(max(((qx - a[0]) * abx + (qy - a[1]) * aby + (qz - a[2]) * abz) / ab2, 0.0), 1.0)
            wx, wy, wz = qx - a[0] - t * abx, qy - a[1] - t * aby, qz - a[2] - t * abz
            lw = math.sqrt(wx * wx + wy * wy + wz * wz)
            if lw > 0.0:
                ux, uy, uz = wx / lw, wy / lw, wz / lw
                d = ux * qx + uy * qy + uz * qz
        planes[i, 0], planes[i, 1], planes[i, 2], planes[i, 3] = ux, uy, uz, d
        bx = back[0, 0] * ux + back[1, 0] * uy + back[2, 0] * uz
        by = back[0, 1] * ux + back[1, 1] * uy + back[2, 1] * uz
        bz = back[0, 2] * ux + back[1, 2] * uy + back[2, 2] * uz
        dist[i] = (d - (ux * centre[0] + uy * centre[1] + uz * centre[2])) / math.sqrt(bx * bx + by * by + bz * bz)
    bdist = np.empty(M)
    for j in range(M):
        bu = back.T @ bd[j, :3]
        bdist[j] = (bd[j, 3] - bd[j, :3] @ centre) / math.sqrt(bu @ bu)
    out = np.empty((N + M, 4))
    bd_on = np.ones(M, dtype=np.bool_)
    pt_on = np.ones(N, dtype=np.bool_)
    k = 0
    while True:
        bi, bbest = -1, np.inf
        for j in range(M):
            if bd_on[j] and bdist[j] < bbest:
                bi, bbest = j, bdist[j]
        pi, pbest = -1, np.inf
        for j in range(N):
            if pt_on[j] and dist[j] < pbest:
                pi, pbest = j, dist[j]
        if bi < 0 and pi < 0:
            break
        if bi >= 0 and bbest < pbest:
            out[k] = bd[bi]
            bd_on[bi] = False
        else:
            out[k] = planes[pi]
            pt_on[pi] = False
        for j in range(N):
            if pt_on[j] and out[k, 0] * pts[j, 0] + out[k, 1] * pts[j, 1] + out[k, 2] * pts[j, 2] - out[k, 3] > -eps:
                pt_on[j] = False
        k += 1
    return out[:k]


@numba.njit(cache=True)
def _smoothed_l1(mu, x):
    """GCOPTER's C2 smoothed hinge: 0 below 0, cubic on [0, mu], ``x - mu/2`` beyond; (f, df)."""
    if x < 0.0:
        return 0.0, 0.0
    if x > mu:
        return x - 0.5 * mu, 1.0
    q = x / mu
    m = mu - 0.5 * x
    return m * q * q * q, q * q * (-0.5 * q + 3.0 * m / mu)


@numba.njit(cache=True)
def mvie_cost(x, A, mu, weight):
    """Cost and gradient of the inscribed ellipsoid ``{L u + c : |u| <= 1}`` of ``{y : A y <= 1}``
    (coordinates relative to an interior point): ``-log det L + weight sum_i h(|L^T a_i| + a_i . c - 1)``
    with ``h`` the smoothed hinge, ``x = (c (3), sqrt of L's diagonal (3), L10, L21, L20)``.

    Returns (cost, gradient (9,))."""
    l00, l11, l22 = x[3] * x[3] + 1e-15, x[4] * x[4] + 1e-15, x[5] * x[5] + 1e-15
    l10, l21, l20 = x[6], x[7], x[8]
    grad = np.zeros(9)
    cost = 0.0
    g00 = g11 = g22 = g10 = g21 = g20 = 0.0
    for i in range(A.shape[0]):
        a0, a1, a2 = A[i, 0], A[i, 1], A[i, 2]
        v0 = l00 * a0 + l10 * a1 + l20 * a2  # v = L^T a
        v1 = l11 * a1 + l21 * a2
        v2 = l22 * a2
        nv = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        f, df = _smoothed_l1(mu, nv + a0 * x[0] + a1 * x[1] + a2 * x[2] - 1.0)
        if df == 0.0 and f == 0.0:
            continue
        cost += f
        grad[0] += df * a0
        grad[1] += df * a1
        grad[2] += df * a2
        w = df / nv  # d nv / d L[k, j] = a_k v_j / nv
        g00 += w * a0 * v0
        g11 += w * a1 * v1
        g22 += w * a2 * v2
        g10 += w * a1 * v0
        g21 += w * a2 * v1
        g20 += w * a2 * v0
    cost = weight * cost - (math.log(l00) + math.log(l11) + math.log(l22))
    for j in range(3):
        grad[j] *= weight
    grad[3] = (weight * g00 - 1.0 / l00) * 2.0 * x[3]
    grad[4] = (weight * g11 - 1.0 / l11) * 2.0 * x[4]
    grad[5] = (weight * g22 - 1.0 / l22) * 2.0 * x[5]
    grad[6], grad[7], grad[8] = weight * g10, weight * g21, weight * g20
    return cost, grad


@numba.njit(cache=True)
def mvie_solve(x0, A, mu, weight, max_iter, rel_tol):
    """Minimise :func:`mvie_cost` from ``x0`` (9,): L-BFGS (memory 9) with a backtracking Armijo
    line search; stops when the cost has fallen by less than ``rel_tol`` (relative) over three
    iterations (as GCOPTER's ``past = 3``), or after ``max_iter`` iterations.  Returns x (9,)."""
    mem, n = 9, x0.shape[0]
    s_mat = np.zeros((mem, n))
    y_mat = np.zeros((mem, n))
    rho = np.zeros(mem)
    alpha = np.zeros(mem)
    x = x0.copy()
    f, g = mvie_cost(x, A, mu, weight)
    hist = np.full(4, np.inf)
    count, newest = 0, -1
    for it in range(max_iter):
        d = -g
        for k in range(count):
            i = (newest - k) % mem
            alpha[i] = rho[i] * (s_mat[i] @ d)
            d -= alpha[i] * y_mat[i]
        if count > 0:
            i = newest % mem
            d *= (s_mat[i] @ y_mat[i]) / (y_mat[i] @ y_mat[i])
        else:
            d /= max(1.0, math.sqrt(g @ g))
        for k in range(count - 1, -1, -1):
            i = (newest - k) % mem
            d += (alpha[i] - rho[i] * (y_mat[i] @ d)) * s_mat[i]
        slope = g @ d
        if slope >= 0.0:  # not a descent direction: restart from the gradient
            count = 0
            d = -g / max(1.0, math.sqrt(g @ g))
            slope = g @ d
        step = 1.0
        ok = False
        for _ in range(60):
            xn = x + step * d
            fn, gn = mvie_cost(xn, A, mu, weight)
            if math.isfinite(fn) and fn <= f + 1e-4 * step * slope:
                ok = True
                break
            step *= 0.5
        if not ok:
            break
        s, y = xn - x, gn - g
        sy = s @ y
        if sy > 1e-16:
            newest = (newest + 1) % mem
            s_mat[newest], y_mat[newest], rho[newest] = s, y, 1.0 / sy
            count = min(count + 1, mem)
        x, f, g = xn, fn, gn
        hist[it % 4] = f
        if it >= 3 and abs(hist[(it - 3) % 4] - f) <= rel_tol * max(1.0, abs(f)):
            break
    return x


@numba.njit(cache=True)
def _softmin(h, x, tau):
    """``F = -tau log sum exp(-s_i / tau)`` of the slacks ``s_i = d_i - u_i . x`` (a lower bound
    of their minimum, within ``tau log n``), its gradient (3,) and Hessian (3, 3); and ``min s``."""
    n = h.shape[0]
    s = np.empty(n)
    lo = np.inf
    for i in range(n):
        s[i] = h[i, 3] - (h[i, 0] * x[0] + h[i, 1] * x[1] + h[i, 2] * x[2])
        lo = min(lo, s[i])
    w = np.empty(n)
    total = 0.0
    for i in range(n):
        w[i] = math.exp(-(s[i] - lo) / tau)
        total += w[i]
    mean = np.zeros(3)
    second = np.zeros((3, 3))
    for i in range(n):
        wi = w[i] / total
        for r in range(3):
            mean[r] += wi * h[i, r]
            for c in range(3):
                second[r, c] += wi * h[i, r] * h[i, c]
    f = lo - tau * math.log(total)
    grad = -mean
    hess = -(second - np.outer(mean, mean)) / tau
    return f, grad, hess, lo


@numba.njit(cache=True)
def deepest_point(h, x0, tau0, tau_min):
    """A point deep inside ``{x : u_i . x <= d_i}`` (rows ``(u, d)``, unit ``u``, bounded) and its
    depth ``min_i d_i - u_i . x`` (negative: outside every such point tried; the set may be
    empty): the smooth minimum of the slacks maximised by damped Newton steps from ``x0`` (3,),
    its temperature from ``tau0`` down to ``tau_min`` (m) by factors of 4.  The depth is exact at
    the point returned, within ``tau_min log n`` of the deepest (Chebyshev) point's."""
    x = x0.copy()
    tau = tau0
    best_x, best = x.copy(), -np.inf
    while True:
        for _ in range(30):
            f, g, hs, lo = _softmin(h, x, tau)
            if lo > best:
                best, best_x = lo, x.copy()
            step = np.linalg.solve(hs - 1e-9 * np.eye(3), -g)  # hs is negative semi-definite
            slope = g @ step
            if slope <= 1e-14:
                break
            t = 1.0
            moved = False
            for _ls in range(30):
                xn = x + t * step
                fn = _softmin(h, xn, tau)[0]
                if fn >= f + 1e-4 * t * slope:
                    x = xn
                    moved = True
                    break
                t *= 0.5
            if not moved or t * math.sqrt(step @ step) < 1e-7:
                break
        if tau <= tau_min:
            break
        tau = max(tau / 4.0, tau_min)
    lo = _softmin(h, x, tau)[3]
    if lo > best:
        best, best_x = lo, x.copy()
    return best_x, best


@numba.njit(cache=True)
def points_inside(pts, h, eps):
    """The points (N, 3) strictly inside ``{x : u_i . x <= d_i}`` (deeper than ``eps``), (k, 3)."""
    keep = np.zeros(pts.shape[0], dtype=np.bool_)
    for n in range(pts.shape[0]):
        px, py, pz = pts[n, 0], pts[n, 1], pts[n, 2]
        inside = True
        for i in range(h.shape[0]):
            if h[i, 0] * px + h[i, 1] * py + h[i, 2] * pz - h[i, 3] > -eps:
                inside = False
                break
        keep[n] = inside
    return pts[keep]
