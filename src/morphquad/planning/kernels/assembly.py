"""Decision vector -> cost and gradient in one compiled call (numba, ``cache=True``).

Chains the unconstraining maps of :mod:`morphquad.planning.kernels.maps` (time map, eq. 11 ball
map, end-arm sigmoid), the MINCO boundary/point assembly and solve, the per-piece cost of
:func:`~morphquad.planning.kernels.fused.piece_costs` over the threads, MINCO's adjoint and the
gradient back through the same maps.  The layout of ``x`` is documented in
:mod:`morphquad.planning.problem.trajectory_problem`
(:class:`~morphquad.planning.problem.trajectory_problem.VariableLayout`); here it arrives as the
offsets ``geo.offsets`` (7,) of its blocks ``(tau, q, s, xi, e, y)``.  The bundles are those of
:mod:`morphquad.planning.kernels.bundles`.
"""

from __future__ import annotations

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.planning.kernels.bundles import PieceOutputs
from morphquad.planning.kernels.fused import piece_costs
from morphquad.planning.kernels.maps import polygon_map, polygon_map_vjp, sigmoid, time_from_tau, time_gradient
from morphquad.planning.kernels.minco import (
    minco_duration_gradient,
    minco_energy,
    minco_factorize,
    minco_solve,
    minco_solve_transposed,
)

ARM = 3  # column of the arm length in the flat output; the yaw, when planned, is column 4


@numba.njit(cache=True)
def crossing_points(q, sv, geo):
    """Crossing points (n, 3) and arm lengths (n,) from the packed point variables ``q`` and the
    arm variables ``sv``: eq. (11)'s ball map (``l = delta - r``) or the polygon map with a free arm
    (:mod:`morphquad.planning.problem.gates`); ``geo`` a
    :data:`~morphquad.planning.kernels.bundles.Geometry`."""
    qoff, kinds, centers, r_min, r_max = geo.qoff, geo.kinds, geo.centers, geo.r_min, geo.r_max
    morphing = geo.morphing
    n = centers.shape[0]
    p = np.empty((n, 3))
    ell = np.empty(n)
    for i in range(n):
        qi = q[qoff[i] : qoff[i + 1]]
        sg = sigmoid(sv[i]) if morphing else 0.5
        if kinds[i] == 0:
            r = r_min[i] + (r_max[i] - r_min[i]) * sg
            k = 2.0 * r / (qi[0] * qi[0] + qi[1] * qi[1] + qi[2] * qi[2] + 1.0)
            for d in range(3):
                p[i, d] = centers[i, d] + k * qi[d]
            ell[i] = geo.radius[i] - r if morphing else geo.fixed_arm
        else:
            pp = polygon_map(qi, geo.verts[i, : geo.nvert[i]])
            for d in range(3):
                p[i, d] = pp[d]
            ell[i] = r_min[i] + (r_max[i] - r_min[i]) * sg if morphing else geo.fixed_arm
    return p, ell


@numba.njit(cache=True)
def crossing_points_vjp(q, sv, geo, g_p, g_ell, g_q, g_s):
    """Gradients of a scalar through :func:`crossing_points`: ``g_p`` (n, 3), ``g_ell`` (n,) in,
    ``g_q`` (packed) and ``g_s`` (n,) out (written)."""
    qoff, kinds, r_min, r_max = geo.qoff, geo.kinds, geo.r_min, geo.r_max
    morphing = geo.morphing
    n = g_p.shape[0]
    for i in range(n):
        qi = q[qoff[i] : qoff[i + 1]]
        sg = sigmoid(sv[i]) if morphing else 0.5
        if kinds[i] == 0:
            r = r_min[i] + (r_max[i] - r_min[i]) * sg
            den = qi[0] ** 2 + qi[1] ** 2 + qi[2] ** 2 + 1.0
            qgu = r * (qi[0] * g_p[i, 0] + qi[1] * g_p[i, 1] + qi[2] * g_p[i, 2])
            ugp = 0.0
            for d in range(3):
                g_q[qoff[i] + d] = 2.0 / den * (r * g_p[i, d] - 2.0 * qgu / den * qi[d])
                ugp += 2.0 * qi[d] / den * g_p[i, d]
            # l = delta - r: dK/dr = ugp - g_ell
            g_s[i] = (ugp - g_ell[i]) * (r_max[i] - r_min[i]) * sg * (1.0 - sg) if morphing else 0.0
        else:
            gq = polygon_map_vjp(qi, geo.verts[i, : geo.nvert[i]], g_p[i])
            for k in range(gq.size):
                g_q[qoff[i] + k] = gq[k]
            g_s[i] = g_ell[i] * (r_max[i] - r_min[i]) * sg * (1.0 - sg) if morphing else 0.0


@numba.njit(cache=True, error_model="numpy")
def assemble(x, geo, tail_template):
    """Durations (M,), interior points (M-1, D), tail (s, D), pass points (n, 3), arm lengths (n,)
    of the decision vector ``x`` (``geo`` a :data:`~morphquad.planning.kernels.bundles.Geometry`;
    ``tail_template`` (s, D) the end's boundary rows)."""
    o, morphing, fixed_arm, free_dim = geo.offsets, geo.morphing, geo.fixed_arm, geo.free_dim
    n = geo.centers.shape[0]
    m_pieces = o[1] - o[0]
    dim = tail_template.shape[1]
    durations = time_from_tau(x[o[0] : o[1]])
    q = x[o[1] : o[2]]
    sv = x[o[2] : o[3]] if morphing else np.zeros(n)
    p, ell = crossing_points(q, sv, geo)
    points = np.zeros((m_pieces - 1, dim))
    for i in range(n):
        row = geo.wp_rows[i]
        for d in range(3):
            points[row, d] = p[i, d]
        points[row, ARM] = ell[i]
    xi = x[o[3] : o[4]]
    for j in range(geo.free_rows.size):
        row = geo.free_rows[j]
        for d in range(free_dim):
            points[row, d] = xi[j * free_dim + d]
        if not morphing:
            points[row, ARM] = fixed_arm
    tail = tail_template.copy()
    if o[6] > o[5]:  # planned yaw: interior points, then the end
        for i in range(m_pieces - 1):
            points[i, ARM + 1] = x[o[5] + i]
        tail[0, ARM + 1] = x[o[6] - 1]
    if o[5] > o[4]:  # free end arm length
        tail[0, ARM] = geo.arm_lo + (geo.arm_hi - geo.arm_lo) * sigmoid(x[o[4]])
    return durations, points, tail, p, ell


@numba.njit(cache=True, error_model="numpy", parallel=True)
def problem_kernel(x, geo, mc, quad, pen, consts, guards, gates, out, n_threads):
    """Cost ``T_sum + rho + w_E E`` of the decision vector ``x`` and its gradient.

    ``geo``, ``mc``, ``quad``, ``pen``, ``gates``: the bundles of
    :mod:`morphquad.planning.kernels.bundles` (Geometry, Minco, Quadrature, Penalty, GateFit);
    ``consts`` the flatness constants (:func:`~morphquad.model.packing.pack_vehicle`) and
    ``guards`` its singularity guards (:func:`~morphquad.flatness.kernels.flat_forward`);
    ``out`` is ``(coeffs (M, 2s, D), grad (x.size,))``, which receive the MINCO coefficients and
    the gradient.  The pieces are shared out over ``n_threads`` threads (numba ``prange``; pass
    ``numba.get_num_threads()``: calling it in here would stop numba caching the kernel), each
    reusing one small scratch set; a piece writes only its own rows, so the result does not
    depend on the thread count.

    Returns
    -------
    (code, bad_sample, total_time, penalty, energy): code 0 ok, 1/2 flatness singularity, 3 MINCO.
    """
    coeffs, grad = out
    durations, points, tail, ab, ok = _coefficients(x, geo, mc, coeffs)
    if not ok:
        return 3, -1, 0.0, 0.0, 0.0
    m_pieces = durations.size
    grad_c, grad_t, piece_pen, codes, bads = _piece_arrays(coeffs)
    # built here, not in a helper: numba's parfor lowering finds a namedtuple's class only where
    # the tuple is constructed by it or passed in
    acc = PieceOutputs(grad_c, grad_t, piece_pen, codes, bads)
    threads = max(1, min(n_threads, m_pieces))
    # one scratch set per thread, reused piece after piece (small enough to stay in cache)
    for t in numba.prange(threads):
        # prange's index is unsigned: one specialisation of piece_costs, not two
        piece_costs(np.int64(t), threads, coeffs, durations, quad, pen, consts, guards, gates, acc)
    return _chain_back(x, geo, mc, coeffs, durations, ab, acc, grad)


@numba.njit(cache=True, error_model="numpy")
def _coefficients(x, geo, mc, coeffs):
    """Assemble ``x`` and solve MINCO into ``coeffs``: (durations, points, tail, the LU factors,
    whether every coefficient is finite)."""
    durations, points, tail, _, _ = assemble(x, geo, mc.tail_template)
    s = mc.s
    n = 2 * s
    m_pieces = durations.size
    size = n * m_pieces
    dim = coeffs.shape[2]  # 4: (x, y, z, l); 5: plus the yaw
    ab = np.empty((size, 4 * s + 1))
    minco_factorize(s, durations, mc.dtab, ab)
    b = np.zeros((size, dim))
    for k in range(s):
        for d in range(dim):
            b[k, d] = mc.head[k, d]
            b[size - s + k, d] = tail[k, d]
    for i in range(m_pieces - 1):
        for d in range(dim):
            b[2 * s - 1 + n * i, d] = points[i, d]
    minco_solve(s, ab, b)
    for i in range(m_pieces):
        for m in range(n):
            for d in range(dim):
                v = b[n * i + m, d]
                if not np.isfinite(v):
                    return durations, points, tail, ab, False
                coeffs[i, m, d] = v
    return durations, points, tail, ab, True


@numba.njit(cache=True, error_model="numpy")
def _piece_arrays(coeffs):
    """The arrays of :data:`~morphquad.planning.kernels.bundles.PieceOutputs` for ``coeffs``'
    pieces (zeroed; the durations' gradient written by every piece)."""
    m_pieces, n, dim = coeffs.shape
    return (
        np.zeros((m_pieces, n, dim)),
        np.empty(m_pieces),
        np.zeros(m_pieces),
        np.zeros(m_pieces, dtype=np.int64),
        np.full(m_pieces, -1, dtype=np.int64),
    )


@numba.njit(cache=True, error_model="numpy")
def _chain_back(x, geo, mc, coeffs, durations, ab, acc, grad):
    """After the pieces: the singularity codes, the penalty and energy sums, MINCO's adjoint and the
    gradient through the maps into ``grad``; returns :func:`problem_kernel`'s tuple."""
    s = mc.s
    n = 2 * s
    m_pieces, _, dim = coeffs.shape
    size = n * m_pieces
    for i in range(m_pieces):
        if acc.codes[i] != 0:
            return acc.codes[i], acc.bads[i], 0.0, 0.0, 0.0
    penalty = 0.0
    for i in range(m_pieces):
        penalty += acc.penalty[i]
    grad_c, g_t = acc.grad_c, acc.grad_t
    energy = 0.0
    if mc.energy_weight > 0.0:
        energy = minco_energy(s, coeffs, durations, mc.dtab, grad_c, g_t, mc.energy_weight)
    lam_c = grad_c.reshape(size, dim)
    minco_solve_transposed(s, ab, lam_c)
    minco_duration_gradient(s, coeffs, durations, mc.dtab, lam_c, g_t)
    total_time = 0.0
    for i in range(m_pieces):
        total_time += durations[i]
    _map_gradient(x, geo, lam_c, s, n, g_t, grad)
    return 0, -1, total_time, penalty, energy


@numba.njit(cache=True, error_model="numpy")
def _map_gradient(x, geo, lam_c, s, n, g_t, grad):
    """The gradient with respect to ``x`` (into ``grad``) from MINCO's adjoint ``lam_c`` (the
    points' and the tail's rows) and the durations' ``g_t``, back through the maps."""
    o, morphing, free_dim = geo.offsets, geo.morphing, geo.free_dim
    nw = geo.centers.shape[0]
    m_pieces = o[1] - o[0]
    size, dim = lam_c.shape
    g_pts = np.empty((m_pieces - 1, dim))
    for i in range(m_pieces - 1):
        for d in range(dim):
            g_pts[i, d] = lam_c[2 * s - 1 + n * i, d]
    g_tail = np.empty((s, dim))
    for k in range(s):
        for d in range(dim):
            g_tail[k, d] = lam_c[size - s + k, d]
    tg = time_gradient(x[o[0] : o[1]])
    for i in range(m_pieces):
        grad[o[0] + i] = g_t[i] * tg[i]
    g_p = np.empty((nw, 3))
    g_ell = np.zeros(nw)
    for i in range(nw):
        row = geo.wp_rows[i]
        for d in range(3):
            g_p[i, d] = g_pts[row, d]
        g_ell[i] = g_pts[row, ARM] if morphing else 0.0
    q = x[o[1] : o[2]]
    sv = x[o[2] : o[3]] if morphing else np.zeros(nw)
    g_q = np.zeros(q.size)
    g_s = np.zeros(nw)
    crossing_points_vjp(q, sv, geo, g_p, g_ell, g_q, g_s)
    for k in range(q.size):
        grad[o[1] + k] = g_q[k]
    if morphing:
        for i in range(nw):
            grad[o[2] + i] = g_s[i]
    for j in range(geo.free_rows.size):
        for d in range(free_dim):
            grad[o[3] + j * free_dim + d] = g_pts[geo.free_rows[j], d]
    if o[5] > o[4]:
        sg = sigmoid(x[o[4]])
        grad[o[4]] = g_tail[0, ARM] * (geo.arm_hi - geo.arm_lo) * sg * (1.0 - sg)
    if o[6] > o[5]:
        for i in range(m_pieces - 1):
            grad[o[5] + i] = g_pts[i, ARM + 1]
        grad[o[6] - 1] = g_tail[0, ARM + 1]
