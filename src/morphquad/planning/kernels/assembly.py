"""Decision vector -> cost and gradient in one compiled call (numba, ``cache=True``).

Chains the unconstraining maps of :mod:`morphquad.planning.kernels.maps` (time map, eq. 11 ball
map, end-arm sigmoid), the MINCO boundary/point assembly,
:func:`~morphquad.planning.kernels.fused.cost_kernel` and the gradient back through the same maps.
The layout of ``x`` is documented in :mod:`morphquad.planning.problem.trajectory_problem`
(:class:`~morphquad.planning.problem.trajectory_problem.VariableLayout`); here it arrives as the
offsets ``o`` (7,) of its blocks ``(tau, q, s, xi, e, y)``.
"""

from __future__ import annotations

import numba
import numpy as np

from morphquad import _numba_cache  # noqa: F401  (registers the kernels' cache locator)
from morphquad.planning.kernels.fused import cost_kernel
from morphquad.planning.kernels.maps import polygon_map, polygon_map_vjp, sigmoid, time_from_tau, time_gradient

ARM = 3  # column of the arm length in the flat output; the yaw, when planned, is column 4


@numba.njit(cache=True)
def crossing_points(q, qoff, sv, kinds, centers, r_min, r_max, radius, verts, nvert, morphing, fixed_arm):
    """Crossing points (n, 3) and arm lengths (n,) from the packed point variables ``q`` and the
    arm variables ``sv``: eq. (11)'s ball map (``l = delta - r``) or the polygon map with a free arm
    (:mod:`morphquad.planning.problem.gates`)."""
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
            ell[i] = radius[i] - r if morphing else fixed_arm
        else:
            pp = polygon_map(qi, verts[i, : nvert[i]])
            for d in range(3):
                p[i, d] = pp[d]
            ell[i] = r_min[i] + (r_max[i] - r_min[i]) * sg if morphing else fixed_arm
    return p, ell


@numba.njit(cache=True)
def crossing_points_vjp(q, qoff, sv, kinds, r_min, r_max, verts, nvert, morphing, g_p, g_ell, g_q, g_s):
    """Gradients of a scalar through :func:`crossing_points`: ``g_p`` (n, 3), ``g_ell`` (n,) in,
    ``g_q`` (packed) and ``g_s`` (n,) out (written)."""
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
            gq = polygon_map_vjp(qi, verts[i, : nvert[i]], g_p[i])
            for k in range(gq.size):
                g_q[qoff[i] + k] = gq[k]
            g_s[i] = g_ell[i] * (r_max[i] - r_min[i]) * sg * (1.0 - sg) if morphing else 0.0


@numba.njit(cache=True, error_model="numpy")
def assemble(
    x,
    o,
    free_dim,
    centers,
    r_min,
    r_max,
    radius,
    morphing,
    fixed_arm,
    arm_lo,
    arm_hi,
    wp_rows,
    free_rows,
    kinds,
    qoff,
    verts,
    nvert,
    tail_template,
):
    """Durations (M,), interior points (M-1, D), tail (s, D), pass points (n, 3), arm lengths (n,)."""
    n = centers.shape[0]
    m_pieces = o[1] - o[0]
    dim = tail_template.shape[1]
    durations = time_from_tau(x[o[0] : o[1]])
    q = x[o[1] : o[2]]
    sv = x[o[2] : o[3]] if morphing else np.zeros(n)
    p, ell = crossing_points(q, qoff, sv, kinds, centers, r_min, r_max, radius, verts, nvert, morphing, fixed_arm)
    points = np.zeros((m_pieces - 1, dim))
    for i in range(n):
        row = wp_rows[i]
        for d in range(3):
            points[row, d] = p[i, d]
        points[row, ARM] = ell[i]
    xi = x[o[3] : o[4]]
    for j in range(free_rows.size):
        row = free_rows[j]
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
        tail[0, ARM] = arm_lo + (arm_hi - arm_lo) * sigmoid(x[o[4]])
    return durations, points, tail, p, ell


@numba.njit(cache=True, error_model="numpy")
def problem_kernel(
    x,
    o,
    free_dim,
    centers,
    r_min,
    r_max,
    radius,
    morphing,
    fixed_arm,
    arm_lo,
    arm_hi,
    wp_rows,
    free_rows,
    kinds,
    qoff,
    verts,
    nvert,
    piece_gate,
    gate_edges,
    frame_margin,
    s,
    head,
    tail_template,
    dtab,
    sub_nodes,
    gamma,
    bases,
    levels,
    table,
    mu,
    lam,
    rho,
    viol,
    consts,
    energy_weight,
    min_n,
    min_opc,
    coeffs,
    grad,
    n_threads,
):
    """Cost of the decision vector ``x`` and its gradient, written into ``grad`` (same size).

    Returns ``(code, bad_sample, total_time, penalty, energy)`` as
    :func:`~morphquad.planning.kernels.fused.cost_kernel` (code 0: ok).  ``coeffs`` (M, 2s, D) receives
    the MINCO coefficients.
    """
    n = centers.shape[0]
    m_pieces = o[1] - o[0]
    dim = tail_template.shape[1]
    durations, points, tail, p, ell = assemble(
        x,
        o,
        free_dim,
        centers,
        r_min,
        r_max,
        radius,
        morphing,
        fixed_arm,
        arm_lo,
        arm_hi,
        wp_rows,
        free_rows,
        kinds,
        qoff,
        verts,
        nvert,
        tail_template,
    )
    g_pts = np.empty((m_pieces - 1, dim))
    g_t = np.empty(m_pieces)
    g_tail = np.empty((s, dim))
    code, bad, total_t, pen, energy = cost_kernel(
        s,
        durations,
        points,
        head,
        tail,
        dtab,
        sub_nodes,
        gamma,
        bases,
        levels,
        table,
        mu,
        lam,
        rho,
        viol,
        consts,
        energy_weight,
        min_n,
        min_opc,
        coeffs,
        g_pts,
        g_t,
        g_tail,
        n_threads,
        piece_gate,
        gate_edges,
        frame_margin,
    )
    if code != 0:
        return code, bad, total_t, pen, energy
    tg = time_gradient(x[o[0] : o[1]])
    for i in range(m_pieces):
        grad[o[0] + i] = g_t[i] * tg[i]
    g_p = np.empty((n, 3))
    g_ell = np.zeros(n)
    for i in range(n):
        row = wp_rows[i]
        for d in range(3):
            g_p[i, d] = g_pts[row, d]
        g_ell[i] = g_pts[row, ARM] if morphing else 0.0
    q = x[o[1] : o[2]]
    sv = x[o[2] : o[3]] if morphing else np.zeros(n)
    g_q = np.zeros(q.size)
    g_s = np.zeros(n)
    crossing_points_vjp(q, qoff, sv, kinds, r_min, r_max, verts, nvert, morphing, g_p, g_ell, g_q, g_s)
    for k in range(q.size):
        grad[o[1] + k] = g_q[k]
    if morphing:
        for i in range(n):
            grad[o[2] + i] = g_s[i]
    for j in range(free_rows.size):
        for d in range(free_dim):
            grad[o[3] + j * free_dim + d] = g_pts[free_rows[j], d]
    if o[5] > o[4]:
        sg = sigmoid(x[o[4]])
        grad[o[4]] = g_tail[0, ARM] * (arm_hi - arm_lo) * sg * (1.0 - sg)
    if o[6] > o[5]:
        for i in range(m_pieces - 1):
            grad[o[5] + i] = g_pts[i, ARM + 1]
        grad[o[6] - 1] = g_tail[0, ARM + 1]
    return code, bad, total_t, pen, energy
